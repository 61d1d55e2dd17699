//! The grounding table's baselines, on the object reasoner's own inputs (each box's
//! [`crate::objects`] descriptor and crop appearance), so that they answer the same test
//! instructions over the same boxes as the reasoner:
//! - the **cascaded** baseline's first stage: `<MLP(descriptor ⊕ W_a·appearance), W_t·sentence>`,
//!   as [`crate::cascade`]'s box matcher does with its own box features, the instruction read
//!   as one sentence embedding (the mean of its token features, L2-normalised);
//! - its **text-blind** copy: the same MLP scored against one learned vector instead of the
//!   instruction, i.e. the best a chooser can do from the boxes alone (which objects tend to be
//!   asked for).
//!
//! Both choose a box and never answer "none"; they learn by cross-entropy over the boxes of the
//! training instructions that some box answers, with the reasoner's optimiser and schedule.

use candle_core::{Module, Result, Tensor, D};
use candle_nn::{linear, Linear, VarBuilder, VarMap};
use serde::{Deserialize, Serialize};

use crate::grounding_set::GroundingSet;
use crate::image_encoder::HEAD_CHANNELS;
use crate::objects::OBJECT_FEATURES;
use crate::reasoner::{reasoner_loss, ReasonerInput};
use crate::stage2::{fit, EpochLog, Schedule};
use crate::text::TEXT_CHANNELS;

/// The logit that stands for "none" in the loss and the answers: so far below any box's that it
/// takes no probability (the baselines never refuse).
const NO_NONE_LOGIT: f64 = -1e4;

/// Sizes of the matcher.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ObjectMatcherConfig {
    /// Channels of the shared box-text space.
    pub dim: usize,
    /// Scored against one learned vector instead of the instruction.
    pub text_blind: bool,
}

/// What a box is scored against.
enum Query {
    /// `W_t · sentence`.
    Text(Linear),
    /// One learned vector `[1, D]`.
    Learned(Tensor),
}

/// Checkpoint names: `text` (or `query`), `appearance`, `objects.{0,2}`.
pub struct ObjectMatcher {
    query: Query,
    appearance: Linear,
    objects_a: Linear,
    objects_b: Linear,
    dim: usize,
}

impl ObjectMatcher {
    /// Creates the parameters under `vb`.
    pub fn load(vb: VarBuilder, cfg: &ObjectMatcherConfig) -> Result<Self> {
        let d = cfg.dim;
        let query = if cfg.text_blind {
            Query::Learned(vb.get_with_hints(
                (1, d),
                "query",
                candle_nn::init::DEFAULT_KAIMING_NORMAL,
            )?)
        } else {
            Query::Text(linear(TEXT_CHANNELS, d, vb.pp("text"))?)
        };
        Ok(Self {
            query,
            appearance: linear(HEAD_CHANNELS, d, vb.pp("appearance"))?,
            objects_a: linear(OBJECT_FEATURES + d, d, vb.pp("objects.0"))?,
            // No bias: it would add one constant to every box's score, which the softmax cancels.
            objects_b: candle_nn::linear_no_bias(d, d, vb.pp("objects.2"))?,
            dim: d,
        })
    }

    /// Logits over "none" and the boxes `[1 + N_b]`, "none" at [`NO_NONE_LOGIT`].
    pub fn forward(&self, x: &ReasonerInput) -> Result<Tensor> {
        let q = match &self.query {
            Query::Text(w) => w.forward(&crate::text::sentence_of(x.text)?)?, // [1, D]
            Query::Learned(q) => q.clone(),
        };
        let a = self.appearance.forward(x.appearance)?; // [N_b, D]
        let b = self.objects_b.forward(
            &self
                .objects_a
                .forward(&Tensor::cat(&[x.objects, &a], 1)?)?
                .relu()?,
        )?; // [N_b, D]
        let boxes = (b.matmul(&q.t()?)? / (self.dim as f64).sqrt())?.squeeze(D::Minus1)?;
        let none = Tensor::full(NO_NONE_LOGIT as f32, 1, boxes.device())?;
        Tensor::cat(&[&none, &boxes], 0)
    }
}

/// A fresh matcher with seeded initial weights.
pub fn init(
    cfg: &ObjectMatcherConfig,
    seed: u64,
    device: &candle_core::Device,
) -> crate::Result<(VarMap, ObjectMatcher)> {
    crate::stage2::seeded(seed, device, |vb| ObjectMatcher::load(vb, cfg))
}

/// Trains the matcher (parameters in `map`) on the samples some box answers (absent objects and
/// unreachable ones skipped), cross-entropy over the boxes, epochs `0..`.
pub fn train(
    net: &ObjectMatcher,
    map: &VarMap,
    set: &GroundingSet,
    schedule: Schedule,
    on_epoch: impl FnMut(&EpochLog, &VarMap) -> crate::Result<()>,
) -> crate::Result<Vec<EpochLog>> {
    fit(
        map,
        &set.samples,
        (schedule, 0, None),
        on_epoch,
        |s| Some(set.correct_rows(s)).filter(|r| !r.is_empty() && !s.absent()),
        |s, rows, _| reasoner_loss(&net.forward(&crate::grounding::input(set, s))?, &rows),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};

    fn sample_input(dev: &Device, n: usize) -> (Tensor, Tensor, Tensor) {
        (
            Tensor::randn(0f32, 1.0, (5, TEXT_CHANNELS), dev).unwrap(),
            Tensor::randn(0f32, 1.0, (n, OBJECT_FEATURES), dev).unwrap(),
            Tensor::randn(0f32, 1.0, (n, HEAD_CHANNELS), dev).unwrap(),
        )
    }

    #[test]
    fn every_parameter_learns_and_none_takes_nothing() {
        let dev = Device::Cpu;
        for text_blind in [false, true] {
            let cfg = ObjectMatcherConfig {
                dim: 16,
                text_blind,
            };
            let (map, net) = init(&cfg, 3, &dev).unwrap();
            let (text, objects, appearance) = sample_input(&dev, 4);
            let x = ReasonerInput {
                text: &text,
                objects: &objects,
                appearance: &appearance,
            };
            let logits = net.forward(&x).unwrap();
            assert_eq!(logits.dims(), &[5]);
            let p: Vec<f32> = candle_nn::ops::softmax(&logits, D::Minus1)
                .unwrap()
                .to_vec1()
                .unwrap();
            assert!(p[0] < 1e-6, "{p:?}");
            let grads = reasoner_loss(&logits, &[2]).unwrap().backward().unwrap();
            let vars = map.all_vars();
            assert_eq!(vars.len(), if text_blind { 6 } else { 7 });
            for v in vars {
                let g = grads
                    .get(&v)
                    .expect("a gradient")
                    .to_dtype(DType::F32)
                    .unwrap();
                let norm = g
                    .sqr()
                    .unwrap()
                    .sum_all()
                    .unwrap()
                    .to_scalar::<f32>()
                    .unwrap();
                assert!(norm.is_finite() && norm > 0.0, "{text_blind}: {norm}");
            }
        }
    }

    #[test]
    fn the_text_blind_copy_answers_alike_whatever_is_asked() {
        let dev = Device::Cpu;
        let (a, objects, appearance) = sample_input(&dev, 3);
        let (b, _, _) = sample_input(&dev, 3);
        for text_blind in [true, false] {
            let cfg = ObjectMatcherConfig {
                dim: 16,
                text_blind,
            };
            let (_, net) = init(&cfg, 4, &dev).unwrap();
            let answer = |text: &Tensor| -> Vec<f32> {
                let x = ReasonerInput {
                    text,
                    objects: &objects,
                    appearance: &appearance,
                };
                net.forward(&x).unwrap().to_vec1().unwrap()
            };
            assert_eq!(answer(&a) == answer(&b), text_blind);
        }
    }
}
