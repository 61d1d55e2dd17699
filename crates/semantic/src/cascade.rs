//! The cascaded baseline the seed paper argues against (Sec. I): ground the instruction to one
//! object first, then grasp that object alone. Stage one scores each object box against the
//! sentence embedding (`<MLP(box ⊕ RoI image feature), W·sentence>`), trained by cross-entropy over
//! the boxes with the same data, optimiser and epochs as the semantic branch; stage two is the
//! geometric branch run on the chosen box's region (built with the features,
//! [`crate::samples::BoxGrasp`]).

use candle_core::{Module, Result, Tensor, D};
use candle_nn::{linear, Linear, VarBuilder};
use serde::{Deserialize, Serialize};

use crate::boxes::BOX_FEATURES;
use crate::image_encoder::HEAD_CHANNELS;
use crate::text::TEXT_CHANNELS;

/// Sizes of the box matcher.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct MatcherConfig {
    /// Channels of the shared box-text space.
    pub dim: usize,
}

impl Default for MatcherConfig {
    fn default() -> Self {
        Self { dim: 64 }
    }
}

/// One decision's inputs.
#[derive(Debug, Clone)]
pub struct MatcherInput {
    /// Instruction token features `[T, 384]` (mean-pooled here into the sentence embedding).
    pub text: Tensor,
    /// Image token features `[h·w, 1280]` and the map's (rows, columns).
    pub image: Tensor,
    pub grid: (usize, usize),
    /// Box features `[N_b, BOX_FEATURES]`, N_b ≥ 1.
    pub boxes: Tensor,
}

/// Checkpoint names: `text`, `image`, `boxes.{0,2}`.
pub struct BoxMatcher {
    text: Linear,
    image: Linear,
    boxes_a: Linear,
    boxes_b: Linear,
    dim: usize,
}

impl BoxMatcher {
    /// Creates the parameters under `vb`.
    pub fn load(vb: VarBuilder, cfg: &MatcherConfig) -> Result<Self> {
        let d = cfg.dim;
        Ok(Self {
            text: linear(TEXT_CHANNELS, d, vb.pp("text"))?,
            image: linear(HEAD_CHANNELS, d, vb.pp("image"))?,
            boxes_a: linear(BOX_FEATURES + d, d, vb.pp("boxes.0"))?,
            // No bias: it would add one constant to every box's score, which the softmax cancels.
            boxes_b: candle_nn::linear_no_bias(d, d, vb.pp("boxes.2"))?,
            dim: d,
        })
    }

    /// Scores of the boxes `[N_b]` (logits of a softmax over the boxes).
    pub fn forward(&self, x: &MatcherInput) -> Result<Tensor> {
        // [1, 384]: the mask is all ones for one sentence.
        let t = self.text.forward(&crate::text::sentence_of(&x.text)?)?; // [1, D]
        let roi = self.image.forward(&roi_pool(&x.image, x.grid, &x.boxes)?)?; // [N_b, D]
        let b = self.boxes_b.forward(
            &self
                .boxes_a
                .forward(&Tensor::cat(&[&x.boxes, &roi], 1)?)?
                .relu()?,
        )?;
        (b.matmul(&t.t()?)? / (self.dim as f64).sqrt())?.squeeze(D::Minus1)
    }
}

/// Mean of the image tokens `[h·w, C]` whose cells overlap each image rectangle (the first four
/// columns of `boxes`: u0, v0, u1, v1 normalised to [0, 1]), `[N, C]`; a rectangle inside one cell
/// takes that cell.
pub fn roi_pool(tokens: &Tensor, (rows, cols): (usize, usize), boxes: &Tensor) -> Result<Tensor> {
    let rects: Vec<Vec<f32>> = boxes.narrow(1, 0, 4)?.to_vec2()?;
    let cell = |x: f32, n: usize| ((x * n as f32).floor().max(0.0) as usize).min(n - 1);
    let mut pooled = Vec::with_capacity(rects.len());
    for r in &rects {
        // Ordered, so that a degenerate rectangle still covers a cell.
        let (c0, c1) = (cell(r[0].min(r[2]), cols), cell(r[0].max(r[2]), cols));
        let (r0, r1) = (cell(r[1].min(r[3]), rows), cell(r[1].max(r[3]), rows));
        let idx: Vec<u32> = (r0..=r1)
            .flat_map(|i| (c0..=c1).map(move |j| (i * cols + j) as u32))
            .collect();
        let n = idx.len();
        pooled.push(
            tokens
                .index_select(&Tensor::from_vec(idx, n, tokens.device())?, 0)?
                .mean_keepdim(0)?,
        );
    }
    Tensor::cat(&pooled, 0)
}

/// Cross-entropy of the box scores against the target box.
pub fn matcher_loss(scores: &Tensor, target: usize) -> Result<Tensor> {
    crate::branch::policy_loss(scores, target)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};
    use candle_nn::VarMap;

    #[test]
    fn every_parameter_learns_and_rois_pool_their_cells() {
        let dev = Device::Cpu;
        let map = VarMap::new();
        let m = BoxMatcher::load(
            VarBuilder::from_varmap(&map, DType::F32, &dev),
            &MatcherConfig::default(),
        )
        .unwrap();
        let mut boxes = vec![0f32; 2 * BOX_FEATURES];
        boxes[..4].copy_from_slice(&[0.0, 0.0, 0.3, 0.3]);
        boxes[BOX_FEATURES..BOX_FEATURES + 4].copy_from_slice(&[0.6, 0.6, 0.9, 0.9]);
        let x = MatcherInput {
            text: Tensor::randn(0f32, 1.0, (5, TEXT_CHANNELS), &dev).unwrap(),
            image: Tensor::randn(0f32, 1.0, (12, HEAD_CHANNELS), &dev).unwrap(),
            grid: (3, 4),
            boxes: Tensor::from_vec(boxes, (2, BOX_FEATURES), &dev).unwrap(),
        };
        let s = m.forward(&x).unwrap();
        assert_eq!(s.dims(), &[2]);
        let grads = matcher_loss(&s, 1).unwrap().backward().unwrap();
        mmgrasp_net::grad_check::assert_every_parameter_learns(&map, &grads, |_| false);
        // The first box covers cells (0, 0) and (0, 1): rows 0-0 (0.3·3 < 1), columns 0-1.
        let pooled = roi_pool(&x.image, x.grid, &x.boxes).unwrap();
        let want = x.image.narrow(0, 0, 2).unwrap().mean_keepdim(0).unwrap();
        let got = pooled.narrow(0, 0, 1).unwrap();
        assert!(mmgrasp_net::grad_check::max_abs_diff(&got, &want) < 1e-6);
    }
}
