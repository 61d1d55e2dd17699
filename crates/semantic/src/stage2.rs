//! Stage 2 (Sec. III-A): the semantic branch and the policy trained by eq. 8's cross-entropy against
//! the expert's choice, the geometric branch and both encoders frozen (their features are built once
//! by [`crate::samples`]); and the grounding evaluation.

use candle_core::{DType, Device, Tensor, D};
use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarBuilder, VarMap};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use crate::branch::{stage2_loss, SemanticBranch, SemanticConfig, SemanticInput};
use crate::cascade::{matcher_loss, BoxMatcher, MatcherConfig, MatcherInput};
use crate::error::Result;
use crate::samples::{Sample, Stage2Data};
use mmgrasp_synth::instructions::Phrasing;

/// Training settings (the paper's Adam, lr 1e-3, × 0.1 every `decay_every` epochs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stage2Config {
    pub model: SemanticConfig,
    pub epochs: usize,
    pub lr: f64,
    pub decay_every: usize,
    /// Samples per optimiser step.
    pub batch: usize,
    pub seed: u64,
}

impl Stage2Config {
    /// Defaults for candidate features `candidate_channels` wide.
    pub fn new(candidate_channels: usize) -> Self {
        Self {
            model: SemanticConfig::new(candidate_channels),
            epochs: 12,
            lr: 1e-3,
            decay_every: 8,
            batch: 16,
            seed: 0,
        }
    }
}

impl Stage2Config {
    /// The optimiser's schedule.
    pub fn schedule(&self) -> Schedule {
        Schedule {
            epochs: self.epochs,
            lr: self.lr,
            decay_every: self.decay_every,
            batch: self.batch,
            seed: self.seed,
        }
    }
}

/// Adam's schedule: `epochs` epochs, lr × 0.1 every `decay_every`, `batch` samples per step, the
/// shuffling seed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Schedule {
    pub epochs: usize,
    pub lr: f64,
    pub decay_every: usize,
    pub batch: usize,
    pub seed: u64,
}

/// Mixes the epoch into the shuffling seed (the golden-ratio constant, as in Stage 1).
const EPOCH_SEED_STRIDE: u64 = 0x9E37_79B9;

/// The augmentation seed of sample `i` in the epoch of `epoch_seed` (SplitMix64's finaliser, so
/// that neighbouring samples' seeds share no bits).
fn sample_seed(epoch_seed: u64, i: usize) -> u64 {
    let mut z = epoch_seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// One finished epoch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochLog {
    pub epoch: usize,
    pub lr: f64,
    /// Mean eq. 8 loss over the epoch's samples.
    pub loss: f64,
    pub seconds: f64,
}

fn input(data: &Stage2Data, s: &Sample) -> SemanticInput {
    let f = &data.frames[s.frame];
    SemanticInput {
        text: s.text.clone(),
        image: f.image.clone(),
        grid: f.grid,
        boxes: f.boxes.clone(),
        objects: f.descriptors.clone(),
        appearance: f.appearance.clone(),
        candidates: f.candidates.clone(),
        geometry: f.geometry.clone(),
        candidate_boxes: f.candidate_boxes.clone(),
    }
}

/// Parameters made by `load` under a seeded var builder.
pub(crate) fn seeded<T>(
    seed: u64,
    device: &Device,
    load: impl FnOnce(VarBuilder) -> candle_core::Result<T>,
) -> Result<(VarMap, T)> {
    let map = VarMap::new();
    let t = load(mmgrasp_net::seeded::seeded_var_builder(&map, seed, device))?;
    Ok((map, t))
}

/// A fresh box matcher (the cascaded baseline) with seeded initial weights.
pub fn init_matcher(
    cfg: &MatcherConfig,
    seed: u64,
    device: &Device,
) -> Result<(VarMap, BoxMatcher)> {
    seeded(seed, device, |vb| BoxMatcher::load(vb, cfg))
}

/// A fresh semantic branch with seeded initial weights.
pub fn init(cfg: &SemanticConfig, seed: u64, device: &Device) -> Result<(VarMap, SemanticBranch)> {
    seeded(seed, device, |vb| SemanticBranch::load(vb, cfg))
}

/// Trains `net` (parameters in `map`) on the samples with an expert choice, epochs `start..`
/// (a resumed run loads its checkpoint into `map` first); `on_epoch` gets each log (for progress,
/// metrics and checkpoints).
pub fn train(
    net: &SemanticBranch,
    map: &VarMap,
    data: &Stage2Data,
    cfg: &Stage2Config,
    start: usize,
    on_epoch: impl FnMut(&EpochLog, &VarMap) -> Result<()>,
) -> Result<Vec<EpochLog>> {
    // A pretrained reasoner stays as it is: the policy learns to use it.
    let frozen = cfg
        .model
        .reasoner
        .as_ref()
        .map(|_| crate::branch::REASONER_PATH);
    fit(
        map,
        &data.samples,
        (cfg.schedule(), start, frozen),
        on_epoch,
        |s| s.expert,
        // A frozen reasoner's box logits are detached: its cross-entropy would only add a constant.
        |s, e, _| {
            let target = frozen.is_none().then(|| target_box(data, s)).flatten();
            stage2_loss(&net.forward_all(&input(data, s))?, e, target)
        },
    )
}

/// The box whose object is a correct target of the sample (the largest such), the cascaded
/// baseline's training target.
pub fn target_box(data: &Stage2Data, s: &Sample) -> Option<usize> {
    data.frames[s.frame]
        .box_objects
        .iter()
        .position(|o| o.is_some_and(|o| s.instruction.satisfied_by.contains(&o)))
}

fn matcher_input(data: &Stage2Data, s: &Sample) -> MatcherInput {
    let f = &data.frames[s.frame];
    MatcherInput {
        text: s.text.clone(),
        image: f.image.clone(),
        grid: f.grid,
        boxes: f.boxes.clone(),
    }
}

/// Trains the cascaded baseline's box matcher with the same samples, optimiser and schedule, epochs
/// `start..`.
pub fn train_matcher(
    matcher: &BoxMatcher,
    map: &VarMap,
    data: &Stage2Data,
    cfg: &Stage2Config,
    start: usize,
    on_epoch: impl FnMut(&EpochLog, &VarMap) -> Result<()>,
) -> Result<Vec<EpochLog>> {
    fit(
        map,
        &data.samples,
        (cfg.schedule(), start, None),
        on_epoch,
        |s| target_box(data, s),
        |s, b, _| matcher_loss(&matcher.forward(&matcher_input(data, s))?, b),
    )
}

/// Adam (the paper's lr and step decay) over shuffled mini-batches of the samples with a `target`
/// (the others are skipped), minimising `loss(sample, target, seed)`, epochs `start..`, where
/// `seed` is the sample's own in this epoch (for augmentation); parameters whose names start with
/// `frozen` are not changed. Each epoch's order
/// comes from its own seed, so a resumed run sees the orders an uninterrupted one would (Adam's
/// moments restart, as in Stage 1).
pub(crate) fn fit<S, T>(
    map: &VarMap,
    samples: &[S],
    (cfg, start, frozen): (Schedule, usize, Option<&str>),
    mut on_epoch: impl FnMut(&EpochLog, &VarMap) -> Result<()>,
    target: impl Fn(&S) -> Option<T>,
    loss: impl Fn(&S, T, u64) -> candle_core::Result<Tensor>,
) -> Result<Vec<EpochLog>> {
    let vars = {
        let data = map.data().lock().expect("var map lock");
        data.iter()
            .filter(|(n, _)| frozen.is_none_or(|f| !n.starts_with(f)))
            .map(|(_, v)| v.clone())
            .collect()
    };
    let mut opt = AdamW::new(
        vars,
        ParamsAdamW {
            lr: cfg.lr,
            weight_decay: 0.0,
            ..ParamsAdamW::default()
        },
    )?;
    let targeted: Vec<usize> = (0..samples.len())
        .filter(|&i| target(&samples[i]).is_some())
        .collect();
    let mut logs = Vec::new();
    for epoch in start..cfg.epochs {
        let t0 = std::time::Instant::now();
        let lr = cfg.lr * 0.1f64.powi((epoch / cfg.decay_every.max(1)) as i32);
        opt.set_learning_rate(lr);
        let epoch_seed = cfg.seed ^ (epoch as u64).wrapping_mul(EPOCH_SEED_STRIDE);
        let mut order = targeted.clone();
        order.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(epoch_seed));
        let mut total = 0.0;
        for batch in order.chunks(cfg.batch.max(1)) {
            let mut sum: Option<Tensor> = None;
            for &i in batch {
                let s = &samples[i];
                let l = loss(
                    s,
                    target(s).expect("filtered to samples with a target"),
                    sample_seed(epoch_seed, i),
                )?;
                sum = Some(match sum {
                    Some(a) => (a + l)?,
                    None => l,
                });
            }
            let mean = (sum.expect("non-empty batch") / batch.len() as f64)?;
            total += f64::from(mean.to_scalar::<f32>()?) * batch.len() as f64;
            opt.backward_step(&mean)?;
        }
        let log = EpochLog {
            epoch,
            lr,
            loss: total / order.len().max(1) as f64,
            seconds: t0.elapsed().as_secs_f64(),
        };
        on_epoch(&log, map)?;
        logs.push(log);
    }
    Ok(logs)
}

/// How a grasp is chosen.
pub enum Chooser<'a> {
    /// The policy of a semantic branch (eq. 8's argmax over the K candidates).
    Policy(&'a SemanticBranch),
    /// The geometric branch's best-scored candidate, blind to the instruction.
    GeometricScore,
    /// The cascaded baseline: the matcher's box, then the geometric branch on it alone.
    Cascade(&'a BoxMatcher),
    /// The same semantic branch, its candidates offered box first
    /// ([`crate::ranking::box_first`]): the policy's best on the grounding head's object.
    BoxFirst(&'a SemanticBranch),
}

/// A chosen grasp: the object under it and its label quality (when judged).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Choice {
    pub object: Option<u32>,
    pub quality: Option<f64>,
}

impl Chooser<'_> {
    /// The chosen grasp of a sample, None when there is nothing to choose from.
    pub fn choose(&self, data: &Stage2Data, s: &Sample) -> Result<Option<Choice>> {
        let f = &data.frames[s.frame];
        let candidate = |k: usize| Choice {
            object: f.candidate_objects[k],
            quality: f.candidate_quality.get(k).copied(),
        };
        if f.candidate_objects.is_empty() && !matches!(self, Chooser::Cascade(_)) {
            return Ok(None);
        }
        Ok(match self {
            Chooser::Policy(net) => {
                let logits = net.forward(&input(data, s))?;
                Some(candidate(
                    logits.argmax(D::Minus1)?.to_scalar::<u32>()? as usize
                ))
            }
            Chooser::BoxFirst(net) => {
                let out = net.forward_all(&input(data, s))?;
                let policy: Vec<f32> =
                    candle_nn::ops::softmax(&out.logits, D::Minus1)?.to_vec1()?;
                let boxes: Option<Vec<f32>> = out
                    .boxes
                    .as_ref()
                    .map(|b| candle_nn::ops::softmax(b, D::Minus1)?.to_vec1())
                    .transpose()?;
                let order = crate::ranking::box_first_or_policy(
                    &policy,
                    boxes.as_deref(),
                    &f.candidate_boxes,
                    &[],
                );
                order.first().map(|&k| candidate(k))
            }
            Chooser::GeometricScore => Some(candidate(0)),
            Chooser::Cascade(m) => {
                if f.box_objects.is_empty() {
                    return Ok(None);
                }
                let b = m
                    .forward(&matcher_input(data, s))?
                    .argmax(D::Minus1)?
                    .to_scalar::<u32>()? as usize;
                f.box_grasps.get(b).cloned().flatten().map(|g| Choice {
                    object: g.object,
                    quality: Some(g.quality),
                })
            }
        })
    }
}

/// Grounding figures of one set of samples.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Grounding {
    /// Instructions evaluated.
    pub samples: usize,
    /// Of those, with at least one candidate on a correct target.
    pub reachable: usize,
    /// The chosen candidate lies on a correct target, over all samples.
    pub accuracy: f64,
    /// The same over the reachable samples (the policy's own share).
    pub accuracy_reachable: f64,
    /// Expected accuracy of a uniformly random candidate, over all samples.
    pub random: f64,
    /// The chosen grasp lies on a correct target and succeeds by the labels (force closure at
    /// μ = [`SUCCESS_FRICTION`], collision-free), over all samples; None without candidate qualities.
    #[serde(default)]
    pub success: Option<f64>,
}

/// The friction coefficient at which a chosen grasp must hold to count as a success.
pub const SUCCESS_FRICTION: f64 = 0.8;

/// Whether a label quality (smallest holding friction coefficient, -1 on failure) is a success.
pub fn succeeds(quality: f64) -> bool {
    quality > 0.0 && quality <= SUCCESS_FRICTION + 1e-9
}

/// Grounding accuracy of `chooser` on the samples of `phrasing`.
pub fn evaluate(chooser: &Chooser, data: &Stage2Data, phrasing: Phrasing) -> Result<Grounding> {
    let mut g = Grounding::default();
    let (mut hit, mut random, mut success) = (0usize, 0.0, 0usize);
    let mut judged = true;
    for s in data
        .samples
        .iter()
        .filter(|s| s.instruction.phrasing == phrasing)
    {
        let f = &data.frames[s.frame];
        let correct = |o: Option<u32>| o.is_some_and(|o| s.instruction.satisfied_by.contains(&o));
        let k = f.candidate_objects.len().max(1);
        random += f.candidate_objects.iter().filter(|&&o| correct(o)).count() as f64 / k as f64;
        g.samples += 1;
        if s.expert.is_some() {
            g.reachable += 1;
        }
        let Some(c) = chooser.choose(data, s)? else {
            continue;
        };
        if correct(c.object) {
            hit += 1;
            match c.quality {
                Some(q) => success += usize::from(succeeds(q)),
                None => judged = false,
            }
        }
    }
    let n = g.samples.max(1) as f64;
    g.accuracy = hit as f64 / n;
    g.accuracy_reachable = hit as f64 / g.reachable.max(1) as f64;
    g.random = random / n;
    g.success = judged.then_some(success as f64 / n);
    Ok(g)
}

/// Sets the parameters of `map` named `prefix` + a name in the safetensors file `path` (a
/// pretrained part, e.g. the object reasoner inside the semantic branch); every tensor of the file
/// must have its parameter, of the same shape.
pub fn load_prefixed(map: &VarMap, path: &std::path::Path, prefix: &str) -> Result<()> {
    let tensors = candle_core::safetensors::load(path, &Device::Cpu)?;
    let data = map.data().lock().expect("var map lock");
    for (name, t) in tensors {
        let full = format!("{prefix}{name}");
        let var = data.get(&full).ok_or_else(|| {
            crate::Error::Dataset(format!(
                "{}: {name} has no parameter {full}",
                path.display()
            ))
        })?;
        var.set(&t.to_device(var.device())?)?;
    }
    Ok(())
}

/// Loads a semantic branch from a safetensors file.
pub fn load(
    path: &std::path::Path,
    cfg: &SemanticConfig,
    device: &Device,
) -> Result<SemanticBranch> {
    // SAFETY of the memory map: the file is only read, and not expected to change while loaded.
    let vb = unsafe { VarBuilder::from_mmaped_safetensors(&[path], DType::F32, device) }?;
    Ok(SemanticBranch::load(vb, cfg)?)
}
