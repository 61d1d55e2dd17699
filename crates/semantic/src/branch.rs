//! The semantic branch and the policy (Sec. III-A, eq. 1-5 and 8):
//!
//! - F_t, F_v: frozen token features of the instruction and the image, projected to D channels;
//!   F_b = MLP(B), the object boxes (eq. 1);
//! - F_tv = CrossAttn(F_t, F_v, F_v) (eq. 2); F_vb = CrossAttn(F_v, F_b, F_b) (eq. 3);
//!   F_vl = CrossAttn(F_tv, F_vb, F_vb) (eq. 4);
//! - H = CrossAttn(F_p, F_vl, F_vl) with the geometric branch's K candidates as queries (eq. 5);
//! - ω = softmax_k(π(H)) (eq. 8), trained by cross-entropy against the expert's choice.
//!
//! The policy π scores each candidate's fused feature h_k twice: a prior `w·a_k` and its agreement
//! with the grounded instruction, `<a_k, W_g·mean_t(F_vl)>/√D`, with `a_k = MLP(h_k)`. The
//! agreement term is our reading of π: a plain MLP on h_k (tried first) had to discover the
//! text-candidate product through ReLUs and learned nothing beyond the text-blind prior in an epoch
//! (loss 2.59 for both, ln 15 = 2.71).
//!
//! Image tokens, boxes and candidates share one learned encoding of their image position (u, v), so
//! that attention can relate a word's region to a candidate's.

use candle_core::{Module, Result, Tensor, D};
use candle_nn::{linear, Linear, VarBuilder};
use mmgrasp_synth::objects::Category;
use serde::{Deserialize, Serialize};

use crate::boxes::BOX_FEATURES;
use crate::cascade::roi_pool;
use crate::cross_attention::CrossAttention;
use crate::ensemble::{member_path, ReasonerEnsemble};
use crate::image_encoder::HEAD_CHANNELS;
use crate::reasoner::{ReasonerConfig, ReasonerInput};
use crate::text::TEXT_CHANNELS;

/// Candidate descriptors beside its learned features: image position (u, v in [0, 1]), grasp centre
/// (camera frame, m), the geometric branch's score, width (m); the mean colour of the image patch
/// around its grasp point (RGB in [0, 1]); the features of the object box it lies in and a flag
/// (1 in a box, then zeros when in none). Columns 0-1 must stay (u, v).
pub const CANDIDATE_GEOMETRY: usize = 7 + 3 + BOX_FEATURES + 1;
/// Column of the candidate descriptors where its box's features start (image rectangle first).
const BOX_COLUMN: usize = 7 + 3;
/// Column of the in-a-box flag.
const IN_BOX_COLUMN: usize = BOX_COLUMN + BOX_FEATURES;
/// The paper's number of candidates.
pub const DEFAULT_CANDIDATES: usize = 15;

/// Sizes of the semantic branch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
    /// The grounding head: the instruction's object among the boxes, trained with its own
    /// cross-entropy beside eq. 8 and added to the policy's logits (our addition, see the module).
    #[serde(default)]
    pub grounding_head: bool,
    /// The grounding head as the object reasoner ([`crate::reasoner`], pretrained on every
    /// training frame and frozen in Stage 2); None: the bilinear head over boxes of the first
    /// design. Needs `grounding_head` and not `text_blind`.
    #[serde(default)]
    pub reasoner: Option<ReasonerConfig>,
    /// With the reasoner: how many of it, trained alike from seeds `seed..seed + n`, their box
    /// probabilities averaged ([`ReasonerEnsemble`]).
    #[serde(default = "one")]
    pub reasoners: usize,
    /// With the reasoner: "not found" when its probability of "none" is at least this (chosen on
    /// validation scenes).
    #[serde(default)]
    pub not_found_threshold: Option<f64>,
    /// With the reasoner: whether its members also read the Unknown split's category names
    /// (trained with a root that holds instances of them, `data generate
    /// --seen-unknown-per-category`), so that the answer-time rules take "hammer" for a name they
    /// know ([`Self::named_categories`]).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub unknown_names: bool,
}

fn one() -> usize {
    1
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
            grounding_head: true,
            reasoner: None,
            reasoners: 1,
            not_found_threshold: None,
            unknown_names: false,
        }
    }

    /// The categories whose names the reasoner read in training ([`named_categories`] of
    /// [`Self::unknown_names`]).
    pub fn named_categories(&self) -> &'static [Category] {
        named_categories(self.unknown_names)
    }
}

/// The categories whose names a reasoner read in training: the training categories, and the
/// Unknown split's too when it was trained with `unknown_names` (a root of `data generate
/// --seen-unknown-per-category`).
pub fn named_categories(unknown_names: bool) -> &'static [Category] {
    if unknown_names {
        &Category::ALL_NAMED
    } else {
        &Category::TRAINING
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
    /// Box features `[N_b, BOX_FEATURES]` (N_b may be 0).
    pub boxes: Tensor,
    /// The boxes' descriptors `[N_b, OBJECT_FEATURES]` and crop appearance `[N_b, 1280]` (the
    /// object reasoner's inputs).
    pub objects: Tensor,
    pub appearance: Tensor,
    /// Candidate features `[K, candidate_channels]`.
    pub candidates: Tensor,
    /// Candidate descriptors `[K, CANDIDATE_GEOMETRY]`.
    pub geometry: Tensor,
    /// The box (row of `boxes`) each candidate lies in.
    pub candidate_boxes: Vec<Option<usize>>,
}

/// What the branch computes for one decision.
#[derive(Debug, Clone)]
pub struct SemanticOutput {
    /// Policy logits over the K candidates `[K]` (eq. 8 before the softmax).
    pub logits: Tensor,
    /// With the grounding head: logits over "no object" and the boxes `[1 + N_b]`.
    pub boxes: Option<Tensor>,
}

/// The grounding head's parameters: the bilinear head of the first design, or the reasoner.
struct GroundingHead {
    scorer: BoxScorer,
    weight: Tensor,
}

enum BoxScorer {
    Bilinear { boxes: Linear, instruction: Linear },
    Reasoner(ReasonerEnsemble),
}

/// Two linear layers with a ReLU between (checkpoint names `0`, `2`, as PyTorch's `Sequential`).
pub(crate) struct Mlp(pub(crate) Linear, pub(crate) Linear);

impl Mlp {
    pub(crate) fn load(vb: VarBuilder, i: usize, h: usize, o: usize) -> Result<Self> {
        Ok(Self(linear(i, h, vb.pp("0"))?, linear(h, o, vb.pp("2"))?))
    }
}

impl Module for Mlp {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.1.forward(&self.0.forward(x)?.relu()?)
    }
}

/// Checkpoint names: `text`, `image`, `boxes.{0,2}`, `no_box`, `blind`, `candidate.{0,2}`,
/// `position.{0,2}`, `text_image`, `image_box`, `language_vision`, `fusion`, `policy.{0,2}`,
/// `policy.prior`, `policy.instruction`.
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
    prior: Linear,
    instruction: Linear,
    grounding: Option<GroundingHead>,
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
            policy: Mlp::load(vb.pp("policy"), d, d, d)?,
            // No bias: a constant over the candidates cancels in eq. 8's softmax.
            prior: candle_nn::linear_no_bias(d, 1, vb.pp("policy.prior"))?,
            instruction: linear(d, d, vb.pp("policy.instruction"))?,
            grounding: if cfg.grounding_head {
                Some(GroundingHead {
                    scorer: match &cfg.reasoner {
                        Some(r) => {
                            if cfg.text_blind {
                                candle_core::bail!("the object reasoner reads the instruction: not with text_blind");
                            }
                            BoxScorer::Reasoner(ReasonerEnsemble::load(
                                vb.clone(),
                                REASONER_PATH,
                                r,
                                cfg.reasoners,
                            )?)
                        }
                        None => BoxScorer::Bilinear {
                            // No bias: a constant over the boxes cancels in their softmax.
                            boxes: candle_nn::linear_no_bias(d, d, vb.pp("grounding.boxes"))?,
                            instruction: linear(d, d, vb.pp("grounding.instruction"))?,
                        },
                    },
                    weight: vb.get_with_hints(
                        1,
                        "grounding.weight",
                        candle_nn::Init::Const(1.0),
                    )?,
                })
            } else {
                None
            },
        })
    }

    /// The configuration.
    pub fn config(&self) -> &SemanticConfig {
        &self.cfg
    }

    /// With the object reasoner as grounding head: its logits over "none" and the boxes
    /// `[1 + N_b]` for another instruction's tokens `text` `[T, 384]` on the same boxes (the rest
    /// of the branch is not run); None without the reasoner.
    pub fn reasoner_logits(
        &self,
        text: &Tensor,
        objects: &Tensor,
        appearance: &Tensor,
    ) -> Result<Option<Tensor>> {
        match self.grounding.as_ref().map(|h| &h.scorer) {
            Some(BoxScorer::Reasoner(r)) => r
                .forward(&ReasonerInput {
                    text,
                    objects,
                    appearance,
                })
                .map(Some),
            _ => Ok(None),
        }
    }

    /// Policy logits over the K candidates, `[K]` (eq. 8 before the softmax).
    pub fn forward(&self, x: &SemanticInput) -> Result<Tensor> {
        Ok(self.forward_all(x)?.logits)
    }

    /// The policy's logits and, with the grounding head, the box logits.
    pub fn forward_all(&self, x: &SemanticInput) -> Result<SemanticOutput> {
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
        let n_boxes = x.boxes.dim(0)?;
        let f_b = if n_boxes == 0 {
            self.no_box.clone()
        } else {
            let uv = ((x.boxes.narrow(1, 0, 2)? + x.boxes.narrow(1, 2, 2)?)? * 0.5)?;
            let b = (self.boxes.forward(&x.boxes)? + self.position.forward(&uv)?)?;
            Tensor::cat(&[&self.no_box, &b], 0)?
        };
        if x.candidate_boxes.len() != x.geometry.dim(0)?
            || x.candidate_boxes.iter().flatten().any(|&b| b >= n_boxes)
        {
            candle_core::bail!(
                "candidate boxes {:?} for {} candidates and {n_boxes} boxes",
                x.candidate_boxes,
                x.geometry.dim(0)?
            );
        }
        let f_tv = self.text_image.forward(&f_t, &f_v, &f_v)?; // eq. 2
        let f_vb = self.image_box.forward(&f_v, &f_b, &f_b)?; // eq. 3
        let f_vl = self.language_vision.forward(&f_tv, &f_vb, &f_vb)?; // eq. 4
                                                                       // Each candidate's query: its features and geometry, its image position, and the image token
                                                                       // under it (the pixel-aligned fusion of point and image features).
        let under = self.token_under(&f_v, &x.geometry, (rows, cols))?;
        // And the image features of its object: the tokens over its box (RoI pooling).
        let object = self.image.forward(&roi_pool(
            &x.image,
            (rows, cols),
            &candidate_rects(&x.geometry)?,
        )?)?;
        let f_p = (((self
            .candidate
            .forward(&Tensor::cat(&[&x.candidates, &x.geometry], 1)?)?
            + self.position.forward(&x.geometry.narrow(1, 0, 2)?)?)?
            + under)?
            + object)?;
        let h = self.fusion.forward(&f_p, &f_vl, &f_vl)?; // eq. 5
                                                          // eq. 8's π: a prior and the agreement with the grounded instruction.
        let a = self.policy.forward(&h)?; // [K, D]
        let g = self.instruction.forward(&f_vl.mean_keepdim(0)?)?; // [1, D]
        let agreement = (a.matmul(&g.t()?)? / (self.cfg.dim as f64).sqrt())?; // [K, 1]
        let logits = (self.prior.forward(&a)? + agreement)?.squeeze(D::Minus1)?;
        let Some(head) = &self.grounding else {
            return Ok(SemanticOutput {
                logits,
                boxes: None,
            });
        };
        // The grounding head: logits over "no object" and the boxes; each candidate adds the
        // log-probability of its box (row 0 for a candidate on no box).
        let box_logits = match &head.scorer {
            // Pretrained on its own and frozen here: detached, so Stage 2's backward pass skips it.
            BoxScorer::Reasoner(r) => r
                .forward(&ReasonerInput {
                    text: &x.text,
                    objects: &x.objects,
                    appearance: &x.appearance,
                })?
                .detach(),
            BoxScorer::Bilinear { boxes, instruction } => {
                // Each box (its embedding and the image over it) against the grounded instruction.
                let objects = if n_boxes == 0 {
                    f_b.clone()
                } else {
                    let roi = self
                        .image
                        .forward(&roi_pool(&x.image, (rows, cols), &x.boxes)?)?;
                    Tensor::cat(&[&self.no_box, &(f_b.narrow(0, 1, n_boxes)? + roi)?], 0)?
                };
                let instruction = instruction.forward(&f_vl.mean_keepdim(0)?)?; // [1, D]
                (boxes.forward(&objects)?.matmul(&instruction.t()?)?
                    / (self.cfg.dim as f64).sqrt())?
                .squeeze(D::Minus1)? // [1 + N_b]
            }
        };
        let logp = candle_nn::ops::log_softmax(&box_logits, D::Minus1)?;
        let rows_of: Vec<u32> = x
            .candidate_boxes
            .iter()
            .map(|b| b.map_or(0, |b| b as u32 + 1))
            .collect();
        let k = rows_of.len();
        let own = logp.index_select(&Tensor::from_vec(rows_of, k, dev)?, 0)?;
        Ok(SemanticOutput {
            logits: (logits + own.broadcast_mul(&head.weight)?)?,
            boxes: Some(box_logits),
        })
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

/// Each candidate's image rectangle `[K, 4]` (normalised): its box's, or the point (u, v) itself
/// when it lies in no box.
fn candidate_rects(geometry: &Tensor) -> Result<Tensor> {
    let in_box = geometry.narrow(1, IN_BOX_COLUMN, 1)?; // 1 or 0
    let uv = geometry.narrow(1, 0, 2)?;
    let point = Tensor::cat(&[&uv, &uv], 1)?;
    let rect = geometry.narrow(1, BOX_COLUMN, 4)?;
    rect.broadcast_mul(&in_box)? + point.broadcast_mul(&(1.0 - in_box)?)?
}

/// Where the object reasoner's parameters live in the semantic branch's checkpoint (the first
/// member's; every member's names start with [`REASONER_PATH`]).
pub const REASONER_PREFIX: &str = "grounding.reasoner.";
/// The reasoners' path: member i at [`reasoner_prefix`]`(i)`.
pub const REASONER_PATH: &str = "grounding.reasoner";

/// Where member `i` of the reasoner ensemble lives in the checkpoint (0: [`REASONER_PREFIX`]).
pub fn reasoner_prefix(i: usize) -> String {
    format!("{}.", member_path(REASONER_PATH, i))
}

/// Weight of the grounding head's cross-entropy beside eq. 8's.
pub const GROUNDING_LOSS_WEIGHT: f64 = 1.0;

/// Eq. 8's loss plus, with the grounding head and a target box (row of the boxes), the head's
/// cross-entropy weighted by [`GROUNDING_LOSS_WEIGHT`].
pub fn stage2_loss(
    out: &SemanticOutput,
    expert: usize,
    target_box: Option<usize>,
) -> Result<Tensor> {
    let policy = policy_loss(&out.logits, expert)?;
    match (&out.boxes, target_box) {
        (Some(b), Some(t)) => policy + (policy_loss(b, t + 1)? * GROUNDING_LOSS_WEIGHT)?,
        _ => Ok(policy),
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
            objects: r((boxes, crate::objects::OBJECT_FEATURES)),
            appearance: r((boxes, HEAD_CHANNELS)),
            candidates: r((5, 20)),
            geometry: Tensor::rand(0f32, 1.0, (5, CANDIDATE_GEOMETRY), dev).unwrap(),
            candidate_boxes: (0..5)
                .map(|k| (boxes > 0 && k % 2 == 0).then_some(k % boxes.max(1)))
                .collect(),
        }
    }

    #[test]
    fn configs_before_unknown_names_read_the_training_categories_only() {
        let mut cfg = SemanticConfig::new(20);
        let json = serde_json::to_string(&cfg).unwrap();
        assert!(!json.contains("unknown_names"), "{json}");
        let read: SemanticConfig = serde_json::from_str(&json).unwrap();
        assert_eq!(read.named_categories(), &Category::TRAINING[..]);
        cfg.unknown_names = true;
        let read: SemanticConfig =
            serde_json::from_str(&serde_json::to_string(&cfg).unwrap()).unwrap();
        assert_eq!(read.named_categories(), &Category::ALL_NAMED[..]);
        assert!(read.named_categories().contains(&Category::Hammer));
    }

    #[test]
    fn every_parameter_learns_and_the_text_matters() {
        let dev = Device::Cpu;
        let map = VarMap::new();
        let vb = VarBuilder::from_varmap(&map, DType::F32, &dev);
        let net = SemanticBranch::load(vb, &SemanticConfig::new(20)).unwrap();
        let x = input(&dev, 3);
        let out = net.forward_all(&x).unwrap();
        let logits = out.logits.clone();
        assert_eq!(logits.dims(), &[5]);
        assert_eq!(
            out.boxes.as_ref().unwrap().dims(),
            &[4],
            "no object + 3 boxes"
        );
        let loss = stage2_loss(&out, 2, Some(1)).unwrap();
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
    fn with_the_reasoner_its_box_logits_join_the_policy() {
        let dev = Device::Cpu;
        for reasoners in [1, 2] {
            let map = VarMap::new();
            let mut cfg = SemanticConfig::new(20);
            cfg.reasoner = Some(ReasonerConfig::default());
            cfg.reasoners = reasoners;
            let net = SemanticBranch::load(VarBuilder::from_varmap(&map, DType::F32, &dev), &cfg)
                .unwrap();
            let x = input(&dev, 3);
            let out = net.forward_all(&x).unwrap();
            assert_eq!(out.boxes.as_ref().unwrap().dims(), &[4]);
            let grads = stage2_loss(&out, 1, Some(2)).unwrap().backward().unwrap();
            mmgrasp_net::grad_check::assert_every_parameter_learns(&map, &grads, |n| {
                // The frozen reasoners get no gradient (they learn in `grounding`); the rest all do.
                n.starts_with(REASONER_PATH)
            });
            let data = map.data().lock().unwrap();
            let reasoner_grads = data
                .iter()
                .filter(|(k, v)| k.starts_with(REASONER_PATH) && grads.get(v.as_tensor()).is_some())
                .count();
            assert_eq!(reasoner_grads, 0, "the reasoners are frozen in Stage 2");
            for i in 0..reasoners {
                assert!(
                    data.keys().any(|k| k.starts_with(&reasoner_prefix(i))),
                    "member {i} of {reasoners}"
                );
            }
            assert!(!data
                .keys()
                .any(|k| k.starts_with(&reasoner_prefix(reasoners))));
        }
        let mut blind = SemanticConfig::new(20);
        blind.reasoner = Some(ReasonerConfig::default());
        blind.text_blind = true;
        assert!(SemanticBranch::load(
            VarBuilder::from_varmap(&VarMap::new(), DType::F32, &dev),
            &blind
        )
        .is_err());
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
