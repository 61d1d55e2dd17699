//! The object reasoner: which object box an instruction means, or none of them.
//!
//! The instruction's token features and one token per object box (its [`crate::objects`]
//! descriptor and crop appearance), with a learned "none" token among the objects, go through
//! `layers` self-attention blocks (the [`CrossAttention`] of eq. 2-5 with queries, keys and values
//! from the one joint sequence); each object token's output is scored. Self-attention between the
//! object tokens is what relations need: for "the cup left of the red box" a cup's token can gather
//! the anchor's place (its token matches "red box") and compare it with its own.
//!
//! Our addition to the seed (whose eq. 1-4 relate words, image tokens and boxes but no box to another
//! box): the semantic branch's grounding head is this reasoner when configured (see
//! [`crate::branch`]).

use candle_core::{Module, Result, Tensor, D};
use candle_nn::{linear, Linear, VarBuilder};
use serde::{Deserialize, Serialize};

use crate::branch::Mlp;
use crate::cross_attention::CrossAttention;
use crate::image_encoder::HEAD_CHANNELS;
use crate::objects::OBJECT_FEATURES;
use crate::relations::{pair_features, PairRelations};
use crate::text::TEXT_CHANNELS;
use mmgrasp_net::norm::LayerNorm;

/// Sizes of the reasoner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReasonerConfig {
    /// Channels of every token.
    pub dim: usize,
    /// Attention heads.
    pub heads: usize,
    /// Self-attention blocks.
    pub layers: usize,
    /// Whether the objects' crop appearance is used (the ablation without it: descriptors only).
    #[serde(default = "yes")]
    pub appearance: bool,
    /// The boxes it sees: touching objects split where neighbouring pixel colours differ by more
    /// than this RGB distance ([`crate::boxes::object_boxes_split`]); None: distance alone. The
    /// pipeline builds its boxes the same way, so a policy sees the boxes it was trained on.
    #[serde(default)]
    pub colour_split: Option<f64>,
    /// Whether object-to-object attention sees where each object stands from the other
    /// ([`crate::relations`]); configurations saved before it existed have none.
    #[serde(default)]
    pub relations: bool,
    /// Whether the instruction's sentence embedding (the mean of its token features, as
    /// all-MiniLM-L6-v2 was trained to pool them, L2-normalised) is one more token: sentences that
    /// say the same with other words lie close in it, while each token's features depend on its
    /// own word ("pen" for "marker"). Saved configurations without it have none. Measured
    /// 2026-12-22 over two seeds: no gain (held-out phrasings 69.1 / 67.6 % against 66.1 / 72.0).
    #[serde(default)]
    pub sentence: bool,
}

fn yes() -> bool {
    true
}

impl Default for ReasonerConfig {
    fn default() -> Self {
        Self {
            dim: 96,
            heads: 4,
            layers: 3,
            appearance: true,
            colour_split: None,
            // Neither showed a gain beyond the spread between seeds (docs/semantic-branch.md,
            // 2026-12-22), so the default stays the measured design.
            relations: false,
            sentence: false,
        }
    }
}

/// One decision's inputs.
#[derive(Debug, Clone)]
pub struct ReasonerInput<'a> {
    /// Instruction token features `[T, 384]`.
    pub text: &'a Tensor,
    /// Object descriptors `[N, OBJECT_FEATURES]` (N may be 0).
    pub objects: &'a Tensor,
    /// Crop appearance `[N, 1280]`.
    pub appearance: &'a Tensor,
}

/// Checkpoint names: `text`, `object.{0,2}`, `appearance`, `appearance_norm`, `kind`, `none`,
/// `layers.{i}.*`, `relations.{i}.*` (with relations), `sentence` (with the sentence token),
/// `score`.
pub struct ObjectReasoner {
    cfg: ReasonerConfig,
    text: Linear,
    sentence: Option<Linear>,
    object: Mlp,
    appearance: Option<(Linear, LayerNorm)>,
    /// Learned type embeddings `[2, D]`: row 0 for words, row 1 for objects.
    kind: Tensor,
    none: Tensor,
    layers: Vec<CrossAttention>,
    /// One per layer with relations, else none.
    relations: Vec<PairRelations>,
    score: Linear,
}

impl ObjectReasoner {
    /// Creates the parameters under `vb`.
    pub fn load(vb: VarBuilder, cfg: &ReasonerConfig) -> Result<Self> {
        let d = cfg.dim;
        let init = candle_nn::Init::Randn {
            mean: 0.0,
            stdev: 0.1,
        };
        Ok(Self {
            cfg: cfg.clone(),
            text: linear(TEXT_CHANNELS, d, vb.pp("text"))?,
            sentence: if cfg.sentence {
                Some(linear(TEXT_CHANNELS, d, vb.pp("sentence"))?)
            } else {
                None
            },
            object: Mlp::load(vb.pp("object"), OBJECT_FEATURES, d, d)?,
            appearance: if cfg.appearance {
                Some((
                    linear(HEAD_CHANNELS, d, vb.pp("appearance"))?,
                    LayerNorm::load(vb.pp("appearance_norm"), d)?,
                ))
            } else {
                None
            },
            kind: vb.get_with_hints((2, d), "kind", init)?,
            none: vb.get_with_hints((1, d), "none", init)?,
            layers: (0..cfg.layers)
                .map(|i| CrossAttention::load(vb.pp(format!("layers.{i}")), d, cfg.heads))
                .collect::<Result<_>>()?,
            relations: (0..if cfg.relations { cfg.layers } else { 0 })
                .map(|i| PairRelations::load(vb.pp(format!("relations.{i}")), d, cfg.heads))
                .collect::<Result<_>>()?,
            // No bias: a constant over the rows cancels in their softmax.
            score: candle_nn::linear_no_bias(d, 1, vb.pp("score"))?,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ReasonerConfig {
        &self.cfg
    }

    /// Logits over "none" (row 0) and the objects, `[1 + N]`.
    pub fn forward(&self, x: &ReasonerInput) -> Result<Tensor> {
        let n = x.objects.dim(0)?;
        let mut words = self.text.forward(x.text)?;
        if let Some(sentence) = &self.sentence {
            let unit = crate::text::sentence_of(x.text)?; // [1, 384]
            words = Tensor::cat(&[words, sentence.forward(&unit)?], 0)?;
        }
        let t = words.dim(0)?; // the instruction's tokens
        let words = words.broadcast_add(&self.kind.narrow(0, 0, 1)?)?;
        let mut tokens = vec![words, self.none.clone()];
        if n > 0 {
            let mut o = self.object.forward(x.objects)?;
            if let Some((a, norm)) = &self.appearance {
                // Normalised: the pooled crop features (ReLU6 outputs, 1280 of them) would
                // otherwise outweigh the descriptor, and the reasoner did not learn (loss flat
                // on a 2-frame set, falling without them).
                o = (o + norm.forward(&a.forward(x.appearance)?)?)?;
            }
            tokens.push(o.broadcast_add(&self.kind.narrow(0, 1, 1)?)?);
        }
        let mut h = Tensor::cat(&tokens, 0)?; // [T + 1 + N, D]
        let pairs = match (self.relations.is_empty(), n) {
            (false, 1..) => Some(pair_features(x.objects, t + 1)?), // [L, L, R]
            _ => None,
        };
        for (i, layer) in self.layers.iter().enumerate() {
            let terms = match &pairs {
                Some(p) => Some(self.relations[i].terms(p)?),
                None => None,
            };
            h = layer.forward_with(&h, &h, &h, terms.as_ref())?;
        }
        self.score
            .forward(&h.narrow(0, t, 1 + n)?)?
            .squeeze(D::Minus1)
    }
}

/// Cross-entropy of the reasoner's logits `[1 + N]` against a set of correct rows (row 0 = none):
/// `−log Σ_{i ∈ correct} softmax(logits)_i`, so any correct object may take the probability.
pub fn reasoner_loss(logits: &Tensor, correct: &[usize]) -> Result<Tensor> {
    if correct.is_empty() {
        candle_core::bail!("reasoner loss without a correct row");
    }
    let logp = candle_nn::ops::log_softmax(logits, D::Minus1)?;
    let idx = Tensor::from_vec(
        correct.iter().map(|&c| c as u32).collect::<Vec<_>>(),
        correct.len(),
        logits.device(),
    )?;
    let picked = logp.index_select(&idx, 0)?;
    // log Σ exp, stable: max + log Σ exp(x − max).
    let m = picked.max_keepdim(0)?.detach();
    (picked.broadcast_sub(&m)?.exp()?.sum_keepdim(0)?.log()? + m)?
        .neg()?
        .squeeze(0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};
    use candle_nn::VarMap;

    #[test]
    fn every_parameter_learns_and_the_loss_counts_every_correct_row() {
        let dev = Device::Cpu;
        let map = VarMap::new();
        let cfg = ReasonerConfig {
            relations: true,
            sentence: true,
            ..Default::default()
        };
        let net =
            ObjectReasoner::load(VarBuilder::from_varmap(&map, DType::F32, &dev), &cfg).unwrap();
        let r = |s: (usize, usize)| Tensor::randn(0f32, 1.0, s, &dev).unwrap();
        let (text, objects, appearance) = (
            r((5, TEXT_CHANNELS)),
            r((3, OBJECT_FEATURES)),
            r((3, HEAD_CHANNELS)),
        );
        let x = ReasonerInput {
            text: &text,
            objects: &objects,
            appearance: &appearance,
        };
        let logits = net.forward(&x).unwrap();
        assert_eq!(logits.dims(), &[4], "none + 3 objects");
        let loss = reasoner_loss(&logits, &[1, 3]).unwrap();
        let grads = loss.backward().unwrap();
        mmgrasp_net::grad_check::assert_every_parameter_learns(&map, &grads, |_| false);
        // Two correct rows: the loss is −log(p1 + p3).
        let p: Vec<f32> = candle_nn::ops::softmax(&logits, 0)
            .unwrap()
            .to_vec1()
            .unwrap();
        let want = -(p[1] + p[3]).ln();
        assert!((loss.to_scalar::<f32>().unwrap() - want).abs() < 1e-5);
        // No objects: only "none".
        let none = Tensor::zeros((0, OBJECT_FEATURES), DType::F32, &dev).unwrap();
        let none_a = Tensor::zeros((0, HEAD_CHANNELS), DType::F32, &dev).unwrap();
        let y = net
            .forward(&ReasonerInput {
                text: &text,
                objects: &none,
                appearance: &none_a,
            })
            .unwrap();
        assert_eq!(y.dims(), &[1]);
        // Another instruction changes the answer.
        let other = r((4, TEXT_CHANNELS));
        let z = net.forward(&ReasonerInput { text: &other, ..x }).unwrap();
        assert!(mmgrasp_net::grad_check::max_abs_diff(&z, &logits) > 1e-4);
    }
}
