//! The semantic branch and the policy (Sec. III-A, eq. 1-5 and 8):
//!
//! - F_t, F_v: frozen token features of the instruction and the image, projected to D channels;
//!   F_b = MLP(B), the object boxes (eq. 1);
//! - F_tv = CrossAttn(F_t, F_v, F_v) (eq. 2); F_vb = CrossAttn(F_v, F_b, F_b) (eq. 3);
//!   F_vl = CrossAttn(F_tv, F_vb, F_vb) (eq. 4);
//! - H = CrossAttn(F_p, F_vl, F_vl) with the geometric branch's K candidates as queries (eq. 5);
//! - ω = softmax_k(π(H)) (eq. 8), trained by cross-entropy against the expert's choice.
//!
//! Image tokens, boxes and candidates share one learned encoding of their image position (u, v), so
//! that attention can relate a word's region to a candidate's.

use candle_core::{Module, Result, Tensor, D};
use candle_nn::{linear, Linear, VarBuilder};
use serde::{Deserialize, Serialize};

use crate::boxes::BOX_FEATURES;
use crate::cross_attention::CrossAttention;
use crate::image_encoder::HEAD_CHANNELS;
use crate::text::TEXT_CHANNELS;

/// Candidate descriptors beside its learned features: image position (u, v in [0, 1]), grasp centre
/// (camera frame, m), the geometric branch's score, width (m); the mean colour of the image patch
/// around its grasp point (RGB in [0, 1]); the features of the object box it lies in and a flag
/// (1 in a box, then zeros when in none). Columns 0-1 must stay (u, v).
pub const CANDIDATE_GEOMETRY: usize = 7 + 3 + BOX_FEATURES + 1;
/// The paper's number of candidates.
pub const DEFAULT_CANDIDATES: usize = 15;

/// Sizes of the semantic branch.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SemanticConfig {
    /// Channels D of every attention.
    pub dim: usize,
    /// Attention heads.
    pub heads: usize,
    /// Candidates K per decision.
    pub candidates: usize,
    /// Width of the geometric branch's candidate features.
    pub candidate_channels: usize,
    /// The text-blind ablation: the instruction is replaced by a learned constant token.
    #[serde(default)]
    pub text_blind: bool,
}

impl SemanticConfig {
    /// Defaults for candidate features `candidate_channels` wide.
    pub fn new(candidate_channels: usize) -> Self {
        Self {
            dim: 64,
            heads: 4,
            candidates: DEFAULT_CANDIDATES,
            candidate_channels,
            text_blind: false,
        }
    }
}

/// One decision's inputs.
#[derive(Debug, Clone)]
pub struct SemanticInput {
    /// Instruction token features F_t `[T, 384]`.
    pub text: Tensor,
    /// Image token features F_v `[h·w, 1280]`, row-major over the map.
    pub image: Tensor,
    /// The image map's (rows, columns).
    pub grid: (usize, usize),
    /// Box features `[N_b, 10]` (N_b may be 0).
    pub boxes: Tensor,
    /// Candidate features `[K, candidate_channels]`.
    pub candidates: Tensor,
    /// Candidate descriptors `[K, CANDIDATE_GEOMETRY]`.
    pub geometry: Tensor,
}

struct Mlp(Linear, Linear);

impl Mlp {
    fn load(vb: VarBuilder, i: usize, h: usize, o: usize) -> Result<Self> {
        Ok(Self(linear(i, h, vb.pp("0"))?, linear(h, o, vb.pp("2"))?))
    }
}

impl Module for Mlp {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.1.forward(&self.0.forward(x)?.relu()?)
    }
}

/// Checkpoint names: `text`, `image`, `boxes.{0,2}`, `no_box`, `blind`, `candidate.{0,2}`,
/// `position.{0,2}`, `text_image`, `image_box`, `language_vision`, `fusion`, `policy.{0,2}`.
pub struct SemanticBranch {
    cfg: SemanticConfig,
    text: Linear,
    image: Linear,
    boxes: Mlp,
    no_box: Tensor,
    blind: Option<Tensor>,
    candidate: Mlp,
    position: Mlp,
    text_image: CrossAttention,
    image_box: CrossAttention,
    language_vision: CrossAttention,
    fusion: CrossAttention,
    policy: Mlp,
}

impl SemanticBranch {
    /// Creates the parameters under `vb`.
    pub fn load(vb: VarBuilder, cfg: &SemanticConfig) -> Result<Self> {
        let d = cfg.dim;
        let init = candle_nn::Init::Randn {
            mean: 0.0,
            stdev: 0.1,
        };
        Ok(Self {
            cfg: cfg.clone(),
            text: linear(TEXT_CHANNELS, d, vb.pp("text"))?,
            image: linear(HEAD_CHANNELS, d, vb.pp("image"))?,
            boxes: Mlp::load(vb.pp("boxes"), BOX_FEATURES, d, d)?,
            no_box: vb.get_with_hints((1, d), "no_box", init)?,
            blind: if cfg.text_blind {
                Some(vb.get_with_hints((1, d), "blind", init)?)
            } else {
                None
            },
            candidate: Mlp::load(
                vb.pp("candidate"),
                cfg.candidate_channels + CANDIDATE_GEOMETRY,
                d,
                d,
            )?,
            position: Mlp::load(vb.pp("position"), 2, d, d)?,
            text_image: CrossAttention::load(vb.pp("text_image"), d, cfg.heads)?,
            image_box: CrossAttention::load(vb.pp("image_box"), d, cfg.heads)?,
            language_vision: CrossAttention::load(vb.pp("language_vision"), d, cfg.heads)?,
            fusion: CrossAttention::load(vb.pp("fusion"), d, cfg.heads)?,
            // No bias on the last layer: a constant over the candidates cancels in eq. 8's softmax.
            policy: Mlp(
                linear(d, d, vb.pp("policy.0"))?,
                candle_nn::linear_no_bias(d, 1, vb.pp("policy.2"))?,
            ),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &SemanticConfig {
        &self.cfg
    }

    /// Policy logits over the K candidates, `[K]` (eq. 8 before the softmax).
    pub fn forward(&self, x: &SemanticInput) -> Result<Tensor> {
        let dev = x.image.device();
        let (rows, cols) = x.grid;
        if x.image.dim(0)? != rows * cols {
            candle_core::bail!("image tokens {:?} for a {rows}x{cols} map", x.image.dims());
        }
        let cells: Vec<f32> = (0..rows * cols)
            .flat_map(|i| {
                [
                    ((i % cols) as f32 + 0.5) / cols as f32,
                    ((i / cols) as f32 + 0.5) / rows as f32,
                ]
            })
            .collect();
        let cells = Tensor::from_vec(cells, (rows * cols, 2), dev)?;
        let f_v = (self.image.forward(&x.image)? + self.position.forward(&cells)?)?;
        let f_t = match &self.blind {
            Some(b) => b.clone(),
            None => self.text.forward(&x.text)?,
        };
        // eq. 1: F_b = MLP(B), positioned at the boxes' centres, after a learned "no object" token
        // (a key that is always there, also when the cloud gave no box).
        let f_b = if x.boxes.dim(0)? == 0 {
            self.no_box.clone()
        } else {
            let uv = ((x.boxes.narrow(1, 0, 2)? + x.boxes.narrow(1, 2, 2)?)? * 0.5)?;
            let b = (self.boxes.forward(&x.boxes)? + self.position.forward(&uv)?)?;
            Tensor::cat(&[&self.no_box, &b], 0)?
        };
        let f_tv = self.text_image.forward(&f_t, &f_v, &f_v)?; // eq. 2
        let f_vb = self.image_box.forward(&f_v, &f_b, &f_b)?; // eq. 3
        let f_vl = self.language_vision.forward(&f_tv, &f_vb, &f_vb)?; // eq. 4
                                                                       // Each candidate's query: its features and geometry, its image position, and the image token
                                                                       // under it (the pixel-aligned fusion of point and image features).
        let under = self.token_under(&f_v, &x.geometry, (rows, cols))?;
        let f_p = ((self
            .candidate
            .forward(&Tensor::cat(&[&x.candidates, &x.geometry], 1)?)?
            + self.position.forward(&x.geometry.narrow(1, 0, 2)?)?)?
            + under)?;
        let h = self.fusion.forward(&f_p, &f_vl, &f_vl)?; // eq. 5
        self.policy.forward(&h)?.squeeze(D::Minus1) // eq. 8
    }
}

impl SemanticBranch {
    /// Rows of the image tokens `[h·w, D]` at the candidates' image positions (geometry columns 0-1).
    fn token_under(
        &self,
        tokens: &Tensor,
        geometry: &Tensor,
        (rows, cols): (usize, usize),
    ) -> Result<Tensor> {
        let uv: Vec<Vec<f32>> = geometry.narrow(1, 0, 2)?.to_vec2()?;
        let idx: Vec<u32> = uv
            .iter()
            .map(|p| {
                let c = ((p[0] * cols as f32).floor().max(0.0) as usize).min(cols - 1);
                let r = ((p[1] * rows as f32).floor().max(0.0) as usize).min(rows - 1);
                (r * cols + c) as u32
            })
            .collect();
        let n = idx.len();
        tokens.index_select(&Tensor::from_vec(idx, n, tokens.device())?, 0)
    }
}

/// Eq. 8's loss: `−Σ_k y_k log ω_k` with y the expert's one-hot choice, ω = softmax(logits).
pub fn policy_loss(logits: &Tensor, expert: usize) -> Result<Tensor> {
    let logp = candle_nn::ops::log_softmax(logits, D::Minus1)?;
    logp.get(expert)?.neg()
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};
    use candle_nn::VarMap;

    fn input(dev: &Device, boxes: usize) -> SemanticInput {
        let r = |s: (usize, usize)| Tensor::randn(0f32, 1.0, s, dev).unwrap();
        SemanticInput {
            text: r((6, TEXT_CHANNELS)),
            image: r((12, HEAD_CHANNELS)),
            grid: (3, 4),
            boxes: Tensor::rand(0f32, 1.0, (boxes, BOX_FEATURES), dev).unwrap(),
            candidates: r((5, 20)),
            geometry: Tensor::rand(0f32, 1.0, (5, CANDIDATE_GEOMETRY), dev).unwrap(),
        }
    }

    #[test]
    fn every_parameter_learns_and_the_text_matters() {
        let dev = Device::Cpu;
        let map = VarMap::new();
        let vb = VarBuilder::from_varmap(&map, DType::F32, &dev);
        let net = SemanticBranch::load(vb, &SemanticConfig::new(20)).unwrap();
        let x = input(&dev, 3);
        let logits = net.forward(&x).unwrap();
        assert_eq!(logits.dims(), &[5]);
        let loss = policy_loss(&logits, 2).unwrap();
        let grads = loss.backward().unwrap();
        mmgrasp_net::grad_check::assert_every_parameter_learns(&map, &grads, |_| false);
        let other = SemanticInput {
            text: Tensor::randn(0f32, 1.0, (4, TEXT_CHANNELS), &dev).unwrap(),
            ..x.clone()
        };
        let diff = mmgrasp_net::grad_check::max_abs_diff(&net.forward(&other).unwrap(), &logits);
        assert!(diff > 1e-4, "the instruction changes the choice");
        assert_eq!(
            net.forward(&input(&dev, 0)).unwrap().dims(),
            &[5],
            "no boxes"
        );
    }

    #[test]
    fn text_blind_ignores_the_instruction() {
        let dev = Device::Cpu;
        let map = VarMap::new();
        let mut cfg = SemanticConfig::new(20);
        cfg.text_blind = true;
        let net =
            SemanticBranch::load(VarBuilder::from_varmap(&map, DType::F32, &dev), &cfg).unwrap();
        let x = input(&dev, 2);
        let other = SemanticInput {
            text: Tensor::zeros((3, TEXT_CHANNELS), DType::F32, &dev).unwrap(),
            ..x.clone()
        };
        let d = mmgrasp_net::grad_check::max_abs_diff(
            &net.forward(&x).unwrap(),
            &net.forward(&other).unwrap(),
        );
        assert_eq!(d, 0.0);
    }
}
