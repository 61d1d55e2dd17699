//! Stage-1 training: Adam (lr 1e-3, × 0.1 every `decay_every` epochs), augmentation by a random
//! rotation about the optical axis and point jitter, per-step and validation logs, and a checkpoint
//! (parameters, Adam's moments, the position in the epoch) every few steps, so a run stopped at any
//! moment resumes bit for bit ([`crate::checkpoint`]).

use std::path::{Path, PathBuf};
use std::time::Instant;

use candle_core::{DType, Device, Result, Tensor};
use candle_nn::{VarBuilder, VarMap};
use mmgrasp_data::Camera;
use mmgrasp_geometry::{Point3, Rotation3, Vector3};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::adam::Adam;
use crate::checkpoint::{Checkpoint, TrainState};
use crate::ema::{effective_decay, ParamAverage};
use crate::generation::utility_seeds;
use crate::loss::{stage1_loss, LossTerms, LossWeights, Supervision, OWN_VIEW_SHARE};
use crate::model::{GeometricBranch, GeometricConfig, Teacher};
use crate::seeded::seeded_var_builder;
use crate::targets::{Sample, SampleReader};
pub use crate::train_log::{read_step_log, read_validation_log, EpochLog, StepLog, ValidationLog};
use crate::train_log::{MetricsLine, RunLogs};
use crate::validation::{ValidationConfig, ValidationSet};

/// Frames read ahead of the optimiser.
const PREFETCH_FRAMES: usize = 2;
/// Mixed into a frame's seed for its augmentation stream.
const AUGMENT_STREAM: u64 = 0xA11C_E5ED;
/// Mixed into a frame's seed for the teacher's choice of seeds grouped along their own view.
const TEACHER_STREAM: u64 = 0x7EAC_4E55;
/// Steps between checkpoints by default (~25 s on 2 CPU cores).
pub const DEFAULT_CHECKPOINT_EVERY: usize = 25;

fn default_checkpoint_every() -> usize {
    DEFAULT_CHECKPOINT_EVERY
}

/// Point jitter σ, m, and its clip.
const JITTER_M: (f64, f64) = (0.001, 0.003);

/// A training run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// The model.
    pub model: GeometricConfig,
    /// Loss weights.
    pub loss: LossWeights,
    /// Dataset root (GraspNet layout with labels).
    pub data: PathBuf,
    /// Training scenes.
    pub scenes: Vec<u32>,
    /// Epochs.
    pub epochs: usize,
    /// Initial learning rate.
    pub lr: f64,
    /// The learning rate is multiplied by 0.1 every this many epochs.
    pub decay_every: usize,
    /// Points sampled per frame.
    pub points: usize,
    /// Random rotation about the optical axis and jitter.
    pub augment: bool,
    /// Seed of every random choice.
    pub seed: u64,
    /// How labels become head targets (configurations written before it existed: the first design).
    #[serde(default)]
    pub supervision: Supervision,
    /// Validation frames scored during training (none: no validation).
    #[serde(default)]
    pub validation: Option<ValidationConfig>,
    /// Steps between checkpoints.
    #[serde(default = "default_checkpoint_every")]
    pub checkpoint_every: usize,
    /// Decay of the parameter average that is validated and kept as `best.safetensors`
    /// ([`crate::ema`]; none: the raw parameters). It may change when a run resumes: training
    /// itself does not depend on it.
    #[serde(default)]
    pub average_decay: Option<f64>,
    /// Other dataset roots whose scenes join the training frames (e.g. a root of other objects and
    /// meshes for shape variety, `mmgrasp data generate --training-meshes`). Validation stays on
    /// `data`. Configurations written before it existed: none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub extra_data: Vec<ExtraData>,
    /// Parameters a fresh run starts from instead of the seed's initialisation (e.g. the shipped
    /// model, to continue it on more data with a fresh optimiser); a resumed run takes its
    /// checkpoint's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init: Option<PathBuf>,
    /// Only the parameters whose names start with one of these train (empty: all); the others keep
    /// their (e.g. `init`'s) values, so that a new head learns on a frozen branch.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub trainable: Vec<String>,
}

/// Sets every parameter of `map` that `path` holds (of the same shape: else an error) and returns
/// the names of those it does not hold, which keep their initialisation.
pub fn load_init(map: &VarMap, path: &Path, device: &Device) -> Result<Vec<String>> {
    let tensors = candle_core::safetensors::load(path, device)?;
    let mut fresh = Vec::new();
    let data = map.data().lock().expect("var map poisoned");
    let mut names: Vec<&String> = data.keys().collect();
    names.sort();
    for name in names {
        match tensors.get(name) {
            Some(t) => data[name]
                .set(t)
                .map_err(|e| candle_core::Error::Msg(format!("{name}: {e}")))?,
            None => fresh.push(name.clone()),
        }
    }
    Ok(fresh)
}

/// Checkpoint prefix of the width head ([`crate::grasp_head::GraspHeadConfig::width_head`]).
const WIDTH_HEAD: &str = "heads.width.";

/// Sets the width head of `map` to the operation head's hidden layer and width outputs, so that a
/// model given its own width head starts from the widths it had.
fn width_head_from_operation(map: &VarMap) -> Result<()> {
    let data = map.data().lock().expect("var map poisoned");
    let var = |n: &str| {
        data.get(n)
            .ok_or_else(|| candle_core::Error::Msg(format!("no parameter {n}")))
    };
    let d = mmgrasp_geometry::views::DEPTHS_M.len();
    // The operation head's outputs per angle: the rotation logit, D scores, D widths.
    let widths = |t: &Tensor| t.narrow(0, 1 + d, d)?.contiguous();
    for part in ["weight", "bias"] {
        let (from, to) = (
            format!("heads.operation.0.{part}"),
            format!("{WIDTH_HEAD}0.{part}"),
        );
        var(&to)?.set(var(&from)?.as_tensor())?;
        let (from, to) = (
            format!("heads.operation.2.{part}"),
            format!("{WIDTH_HEAD}2.{part}"),
        );
        var(&to)?.set(&widths(var(&from)?.as_tensor())?)?;
    }
    Ok(())
}

/// A dataset root whose scenes join a run's training frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExtraData {
    /// Dataset root (GraspNet layout with labels).
    pub root: PathBuf,
    /// Its training scenes.
    pub scenes: Vec<u32>,
}

/// Training-split scenes of the default benchmark held out for validation.
pub const VALIDATION_SCENES: std::ops::Range<u32> = 95..100;

/// The device training and inference run on: the first CUDA GPU when built with the `cuda` feature
/// and one is present, else the CPU.
pub fn compute_device() -> Device {
    #[cfg(feature = "cuda")]
    if let Ok(d) = Device::new_cuda(0) {
        return d;
    }
    Device::Cpu
}

impl TrainConfig {
    /// The default configuration over the default synthetic benchmark at `data`: training scenes
    /// 0-94 (760 frames, ~12 min an epoch on 2 CPU cores), scenes 95-99 held out for validation
    /// (all 40 frames, every 200 steps), the first design's supervision (it validated better than
    /// the graspness one at 240 and 400 steps, docs/supervision.md), 12 epochs with the learning
    /// rate × 0.1 after 8. A long run: resumable at any step, the best validated model kept.
    pub fn default_cpu(data: PathBuf) -> Self {
        Self {
            model: GeometricConfig::default(),
            loss: LossWeights::default(),
            data,
            scenes: (0..VALIDATION_SCENES.start).collect(),
            epochs: 12,
            lr: 1e-3,
            decay_every: 8,
            points: 4096,
            augment: true,
            seed: 0,
            supervision: Supervision::Quality,
            validation: Some(ValidationConfig {
                scenes: VALIDATION_SCENES.collect(),
                frame_stride: 1,
                every: 200,
            }),
            checkpoint_every: DEFAULT_CHECKPOINT_EVERY,
            average_decay: Some(crate::ema::DEFAULT_EMA_DECAY),
            extra_data: Vec::new(),
            init: None,
            trainable: Vec::new(),
        }
    }

    /// The seed paper's sizes for a GPU (`--features cuda`): 20,000 points, 1024 seeds, a wider
    /// four-level encoder and heads, the paper's schedule (lr × 0.1 every 80 epochs).
    pub fn paper(data: PathBuf) -> Self {
        use crate::encoder::EncoderConfig;
        use crate::generation::GenerationConfig;
        use crate::grasp_head::GraspHeadConfig;
        Self {
            model: GeometricConfig {
                encoder: EncoderConfig {
                    in_channels: 3,
                    channels: vec![64, 128, 256, 512],
                    k: 16,
                    strides: vec![4, 4, 4],
                    shared_dim: 32,
                },
                generation: GenerationConfig {
                    channels: 64,
                    seeds: 1024,
                    primitive_radius: 0.01,
                    scene_aware: true,
                },
                heads: GraspHeadConfig {
                    channels: 64,
                    group_channels: 128,
                    samples: 64,
                    manifold_dim: 32,
                    ..GraspHeadConfig::default()
                },
                ..GeometricConfig::default()
            },
            epochs: 200,
            decay_every: 80,
            points: 20_000,
            ..Self::default_cpu(data)
        }
    }

    /// The learning rate of an epoch.
    pub fn lr_at(&self, epoch: usize) -> f64 {
        self.lr * 0.1f64.powi((epoch / self.decay_every.max(1)) as i32)
    }
}

/// The variants of the seed paper's ablations (Fig. 4, Table I), applied to a configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Ablation {
    /// Without φ_share (eq. 9 without the shared bias).
    NoSharedAttention,
    /// Plain FPS and deep features only (no eq. 10, no eq. 11-13 primitives).
    NoSceneAware,
    /// λ_hyp = λ_sph = 0 (no eq. 17 term).
    NoManifold,
    /// Table I: the given λ_hyp and λ_sph.
    Lambdas(f64, f64),
}

impl std::str::FromStr for Ablation {
    type Err = String;

    /// `no-shared-attention`, `no-scene-aware`, `no-manifold` or `lambda=HYP,SPH`.
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "no-shared-attention" => Ok(Self::NoSharedAttention),
            "no-scene-aware" => Ok(Self::NoSceneAware),
            "no-manifold" => Ok(Self::NoManifold),
            _ => {
                let bad = || {
                    format!(
                        "unknown ablation {s:?}: no-shared-attention, no-scene-aware, no-manifold or lambda=HYP,SPH"
                    )
                };
                let (h, sph) = s
                    .strip_prefix("lambda=")
                    .and_then(|v| v.split_once(','))
                    .ok_or_else(bad)?;
                Ok(Self::Lambdas(
                    h.trim().parse().map_err(|_| bad())?,
                    sph.trim().parse().map_err(|_| bad())?,
                ))
            }
        }
    }
}

impl Ablation {
    /// The configuration with this part removed or changed.
    pub fn apply(self, cfg: &mut TrainConfig) {
        match self {
            Self::NoSharedAttention => cfg.model.encoder.shared_dim = 0,
            Self::NoSceneAware => cfg.model.generation.scene_aware = false,
            Self::NoManifold => (cfg.loss.hyperbolic, cfg.loss.spherical) = (0.0, 0.0),
            Self::Lambdas(h, s) => (cfg.loss.hyperbolic, cfg.loss.spherical) = (h, s),
        }
    }
}

/// Rotates a sample about the camera's optical axis and jitters its points.
pub fn augment(sample: &mut Sample, rng: &mut impl Rng) {
    let q = Rotation3::from_axis_angle(
        &Vector3::z_axis(),
        rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
    );
    for p in &mut sample.points {
        let j = Vector3::from_fn(|_, _| {
            (rng.random_range(-1.0..1.0) * JITTER_M.0 * 1.7).clamp(-JITTER_M.1, JITTER_M.1)
        });
        *p = Point3::from(q * p.coords + j);
    }
    for o in &mut sample.objects {
        o.rotation = q.matrix() * o.rotation;
        for p in &mut o.points_cam {
            *p = Point3::from(q * p.coords);
        }
    }
}

/// Teacher forcing: seeds by eq. 10 with the ground truth (σ_o = 1, σ_g = the graspness target) among
/// the object points that have labels (under [`Supervision::Graspness`], a label point within
/// [`crate::loss::GRASPNESS_SEED_MATCH_M`]), each grouped along the approach of its best label view
/// (the line of sight when it has none); under [`Supervision::Graspness`] a share
/// [`OWN_VIEW_SHARE`] of them, drawn with `seed`, along the branch's own best view instead.
pub fn teacher(
    reader: &SampleReader,
    sample: &Sample,
    m: usize,
    supervision: Supervision,
    seed: u64,
) -> Teacher {
    let utility: Vec<f64> = sample
        .graspness
        .iter()
        .map(|&g| 1.0 + f64::from(g))
        .collect();
    let near = match supervision {
        Supervision::Quality => f32::INFINITY,
        Supervision::Graspness => crate::loss::GRASPNESS_SEED_MATCH_M,
    };
    let labelled: Vec<bool> = sample
        .owner
        .iter()
        .zip(&sample.graspness)
        .zip(&sample.label_distance)
        .map(|((o, &g), &d)| o.is_some() && g > 0.0 && d < near)
        .collect();
    let seeds = utility_seeds(&sample.points, &utility, &labelled, m);
    let by_fraction = supervision.views_by_fraction();
    let approaches = seeds
        .iter()
        .map(|&s| match reader.best_view(sample, s, by_fraction) {
            Some(v) => -reader.grid().views()[v],
            None => sample.points[s].coords.normalize(),
        })
        .collect();
    let own_view = match supervision {
        Supervision::Quality => Vec::new(),
        Supervision::Graspness => {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ TEACHER_STREAM);
            seeds
                .iter()
                .map(|_| rng.random_bool(OWN_VIEW_SHARE))
                .collect()
        }
    };
    Teacher {
        seeds,
        approaches,
        own_view,
    }
}

/// One optimisation step on a sample (`seed`: the frame's, for the teacher's draws); returns the
/// loss terms.
#[allow(clippy::too_many_arguments)]
pub fn train_step(
    net: &GeometricBranch,
    opt: &mut Adam,
    sample: &Sample,
    reader: &SampleReader,
    w: &LossWeights,
    supervision: Supervision,
    seed: u64,
    device: &Device,
) -> Result<LossTerms> {
    let t = teacher(reader, sample, net.cfg.generation.seeds, supervision, seed);
    let fwd = net.forward(&sample.points, Some(&t), device)?;
    let (loss, terms) = stage1_loss(net, &fwd, sample, reader, w, supervision, device)?;
    opt.backward_step(&loss)?;
    Ok(terms)
}

/// What a call of [`train`] did.
#[derive(Debug, Clone, Default)]
pub struct TrainReport {
    /// Epochs finished in this call.
    pub epochs: Vec<EpochLog>,
    /// Validations run in this call.
    pub validations: Vec<ValidationLog>,
    /// Whether every epoch of the configuration is done (false: stopped by the caller).
    pub finished: bool,
}

/// Where a step leaves the run, for progress displays.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    /// Epoch in progress.
    pub epoch: usize,
    /// Frames of it done.
    pub step: usize,
    /// Frames per epoch.
    pub steps: usize,
    /// Training wall time so far, over every session of the run, s.
    pub seconds: f64,
    /// The newest validation AP, %, if any.
    pub validation_ap: Option<f64>,
}

/// How the caller follows and stops a run.
pub struct TrainHooks<'a> {
    /// Called after every step.
    pub on_step: &'a dyn Fn(&Progress),
    /// Checked after every step: `true` writes a checkpoint and returns (resume later).
    pub should_stop: &'a dyn Fn() -> bool,
}

impl TrainHooks<'_> {
    /// No display, never stops early.
    pub fn silent() -> TrainHooks<'static> {
        TrainHooks {
            on_step: &|_| {},
            should_stop: &|| false,
        }
    }
}

/// A training frame: (which root of the run, 0 being `data`; scene; frame).
type FrameRef = (usize, u32, usize);

/// The run's dataset roots with their training scenes: `data` first, then `extra_data`.
fn training_roots(cfg: &TrainConfig) -> Vec<(&Path, &[u32])> {
    std::iter::once((cfg.data.as_path(), cfg.scenes.as_slice()))
        .chain(
            cfg.extra_data
                .iter()
                .map(|e| (e.root.as_path(), e.scenes.as_slice())),
        )
        .collect()
}

/// The frames of every root's scenes, in order.
fn scene_frames(roots: &[(&Path, &[u32])]) -> Result<Vec<FrameRef>> {
    let mut frames = Vec::new();
    for (r, &(root, scenes)) in roots.iter().enumerate() {
        let root = mmgrasp_data::GraspNetRoot::new(root);
        for &s in scenes {
            let n = root
                .frame_count(s, Camera::Realsense)
                .map_err(|e| candle_core::Error::Msg(format!("{}: {e}", root.root().display())))?;
            frames.extend((0..n).map(|f| (r, s, f)));
        }
    }
    Ok(frames)
}

/// An epoch's frame order and per-frame seeds: a function of (run seed, epoch) alone, so a resumed
/// run replays it.
fn epoch_plan(cfg: &TrainConfig, frames: &[FrameRef], epoch: usize) -> Vec<(FrameRef, u64)> {
    let mut rng =
        rand_chacha::ChaCha8Rng::seed_from_u64(cfg.seed ^ (epoch as u64).wrapping_mul(0x9E37_79B9));
    let mut order = frames.to_vec();
    order.shuffle(&mut rng);
    let seeds: Vec<u64> = order.iter().map(|_| rng.random()).collect();
    order.into_iter().zip(seeds).collect()
}

/// Trains into `out`: `config.json`, `steps.jsonl` (every step's loss terms), `metrics.jsonl` (epoch
/// means and validations), `checkpoint/` (resumable state, every `checkpoint_every` steps and when
/// stopped), `model.safetensors` (the newest parameters), `best.safetensors` (the best validated
/// ones), `epoch_%03d.safetensors`. With `resume`, continues from `out`'s checkpoint exactly where
/// it stopped; a resumed run's files equal those of a run never stopped.
pub fn train(
    cfg: &TrainConfig,
    out: &Path,
    resume: bool,
    hooks: &TrainHooks,
) -> Result<TrainReport> {
    let device = compute_device();
    std::fs::create_dir_all(out).map_err(candle_core::Error::wrap)?;
    let map = VarMap::new();
    let net = GeometricBranch::load(seeded_var_builder(&map, cfg.seed, &device), &cfg.model)?;
    if let Some(init) = &cfg.init {
        // A checkpoint below overwrites these when the run resumes.
        let fresh = load_init(&map, init, &device).map_err(|e| {
            candle_core::Error::Msg(format!("init parameters {}: {e}", init.display()))
        })?;
        // Only a width head the file's model did not have may be missing: it starts from the
        // widths that model gave. Anything else missing is the wrong file.
        if fresh.iter().any(|n| !n.starts_with(WIDTH_HEAD)) {
            return Err(candle_core::Error::Msg(format!(
                "init parameters {}: it lacks {fresh:?}",
                init.display()
            )));
        }
        if !fresh.is_empty() {
            width_head_from_operation(&map)?;
            eprintln!(
                "init {}: the width head copied from the operation head's hidden layer and width outputs",
                init.display()
            );
        }
    }
    let trains = |name: &str| {
        cfg.trainable.is_empty() || cfg.trainable.iter().any(|p| name.starts_with(p.as_str()))
    };
    let mut opt = Adam::new_filtered(&map, cfg.lr, trains)?;
    let checkpoint = Checkpoint::new(out);
    let mut state = match resume
        .then(|| checkpoint.load(&map, &mut opt, &device))
        .transpose()?
    {
        Some(Some(state)) => state,
        _ => TrainState::default(),
    };
    let fresh = state == TrainState::default();
    let config_json = serde_json::to_vec_pretty(cfg).map_err(candle_core::Error::wrap)?;
    if !fresh {
        // The dataset may have moved (it is regenerated bit for bit from its seed); all else must match.
        let written: Option<TrainConfig> = std::fs::read(out.join("config.json"))
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok());
        let same = written.is_some_and(|w| {
            TrainConfig {
                data: cfg.data.clone(),
                average_decay: cfg.average_decay,
                ..w
            } == *cfg
        });
        if !same {
            candle_core::bail!(
                "{}: the checkpoint belongs to another configuration (config.json differs); \
                 resume with the same configuration or train into a new folder",
                out.display()
            );
        }
    }
    // The parameter average: from the checkpoint, or (fresh, or switched on now) the parameters.
    let average = match cfg.average_decay {
        Some(_) => {
            let mut a = ParamAverage::new(&cfg.model, &map, &device)?;
            match checkpoint.average().filter(|_| !fresh) {
                Some(path) => a.load(&path)?,
                None => state.average_updates = 0,
            }
            Some(a)
        }
        None => None,
    };
    std::fs::write(out.join("config.json"), &config_json).map_err(candle_core::Error::wrap)?;
    let mut logs = RunLogs::open(out, &state)?;
    let roots = training_roots(cfg);
    let readers: Vec<SampleReader> = roots
        .iter()
        .map(|&(root, _)| SampleReader::new(root, Camera::Realsense))
        .collect();
    let frames = scene_frames(&roots)?;
    if frames.is_empty() {
        candle_core::bail!(
            "no training frames in scenes {:?} of {}",
            cfg.scenes,
            cfg.data.display()
        );
    }
    let validation = match &cfg.validation {
        Some(v) => {
            if let Some(s) = v.scenes.iter().find(|s| cfg.scenes.contains(s)) {
                candle_core::bail!("validation scene {s} is also a training scene");
            }
            Some(
                ValidationSet::load(&cfg.data, Camera::Realsense, v).map_err(|e| {
                    candle_core::Error::Msg(format!(
                        "{e} (choose other validation scenes, or train without validation: \
                         `mmgrasp train --validation-scenes ...` / `--no-validation`)"
                    ))
                })?,
            )
        }
        None => None,
    };
    let mut report = TrainReport::default();
    let session = Instant::now();
    let base_seconds = state.seconds;
    let elapsed = || base_seconds + session.elapsed().as_secs_f64();
    let validate =
        |state: &mut TrainState, logs: &mut RunLogs, report: &mut TrainReport| -> Result<()> {
            let Some(set) = &validation else {
                return Ok(());
            };
            let (judged, judged_map) = match &average {
                Some(a) => (a.net(), a.map()),
                None => (&net, &map),
            };
            let scores = set.evaluate(judged, cfg.points, &device)?;
            let best = state.best_validation_ap.is_none_or(|b| scores.ap.ap > b);
            if best {
                state.best_validation_ap = Some(scores.ap.ap);
                crate::checkpoint::save_atomic(judged_map, &out.join("best.safetensors"))?;
            }
            let log = ValidationLog {
                epoch: state.epoch,
                step: state.step,
                optimizer_steps: state.optimizer_steps,
                seconds: elapsed(),
                frames: set.len(),
                scores,
                best,
                averaged: average.is_some(),
            };
            logs.metrics(&MetricsLine::Validation(log.clone()))?;
            report.validations.push(log);
            Ok(())
        };
    if fresh && cfg.epochs > 0 {
        validate(&mut state, &mut logs, &mut report)?;
    }
    let mut last_validation = state.best_validation_ap;
    let average_map = average.as_ref().map(ParamAverage::map);
    while state.epoch < cfg.epochs {
        let epoch = state.epoch;
        opt.set_learning_rate(cfg.lr_at(epoch));
        let plan = epoch_plan(cfg, &frames, epoch);
        let todo = &plan[state.step..];
        let mut stopped = false;
        // Reading a frame's targets (~0.3 s, single-threaded) overlaps the previous frame's step.
        std::thread::scope(|scope| -> Result<()> {
            let (tx, rx) = std::sync::mpsc::sync_channel(PREFETCH_FRAMES);
            let readers = &readers;
            scope.spawn(move || {
                for &((r, s, f), seed) in todo {
                    let sample = readers[r].read(s, f, cfg.points, seed).map(|mut sample| {
                        if cfg.augment {
                            let mut rng =
                                rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ AUGMENT_STREAM);
                            augment(&mut sample, &mut rng);
                        }
                        sample
                    });
                    if tx.send(sample).is_err() {
                        break;
                    }
                }
            });
            for &((r, _, _), seed) in todo {
                let sample = rx
                    .recv()
                    .map_err(candle_core::Error::wrap)?
                    .map_err(candle_core::Error::wrap)?;
                let loss = train_step(
                    &net,
                    &mut opt,
                    &sample,
                    &readers[r],
                    &cfg.loss,
                    cfg.supervision,
                    seed,
                    &device,
                )?;
                state.step += 1;
                state.optimizer_steps = opt.steps();
                if let (Some(a), Some(decay)) = (&average, cfg.average_decay) {
                    a.blend(&map, effective_decay(decay, state.average_updates))?;
                    state.average_updates += 1;
                }
                logs.step(&StepLog {
                    epoch,
                    step: state.step - 1,
                    loss,
                    seconds: elapsed(),
                })?;
                let global = state.optimizer_steps;
                if let Some(v) = &cfg.validation {
                    if v.every > 0 && global % v.every == 0 && state.step < plan.len() {
                        validate(&mut state, &mut logs, &mut report)?;
                        last_validation = report.validations.last().map(|l| l.scores.ap.ap);
                    }
                }
                (hooks.on_step)(&Progress {
                    epoch,
                    step: state.step,
                    steps: plan.len(),
                    seconds: elapsed(),
                    validation_ap: last_validation,
                });
                let stop = (hooks.should_stop)();
                if stop || (cfg.checkpoint_every > 0 && state.step % cfg.checkpoint_every == 0) {
                    state.seconds = elapsed();
                    checkpoint.save(&map, &opt, average_map, &mut state, &mut logs)?;
                }
                if stop && state.step < plan.len() {
                    stopped = true;
                    break;
                }
            }
            Ok(())
        })?;
        if stopped {
            crate::checkpoint::save_atomic(&map, &out.join("model.safetensors"))?;
            return Ok(report);
        }
        validate(&mut state, &mut logs, &mut report)?;
        last_validation = report
            .validations
            .last()
            .map(|l| l.scores.ap.ap)
            .or(last_validation);
        let log = EpochLog {
            epoch,
            lr: cfg.lr_at(epoch),
            loss: logs.epoch_mean(epoch)?,
            seconds: elapsed(),
        };
        logs.metrics(&MetricsLine::Epoch(log.clone()))?;
        crate::checkpoint::save_atomic(&map, &out.join(format!("epoch_{epoch:03}.safetensors")))?;
        report.epochs.push(log);
        state.epoch += 1;
        state.step = 0;
        state.seconds = elapsed();
        checkpoint.save(&map, &opt, average_map, &mut state, &mut logs)?;
        if (hooks.should_stop)() && state.epoch < cfg.epochs {
            crate::checkpoint::save_atomic(&map, &out.join("model.safetensors"))?;
            return Ok(report);
        }
    }
    crate::checkpoint::save_atomic(&map, &out.join("model.safetensors"))?;
    report.finished = true;
    Ok(report)
}

/// Loads a trained branch from a checkpoint and its configuration.
pub fn load_model(
    checkpoint: &Path,
    cfg: &GeometricConfig,
    device: &Device,
) -> Result<GeometricBranch> {
    let vb = unsafe { VarBuilder::from_mmaped_safetensors(&[checkpoint], DType::F32, device)? };
    GeometricBranch::load(vb, cfg)
}

/// Loads a trained branch from checkpoint bytes (e.g. weights built into the binary).
pub fn load_model_from_bytes(
    checkpoint: &[u8],
    cfg: &GeometricConfig,
    device: &Device,
) -> Result<GeometricBranch> {
    let vb = VarBuilder::from_buffered_safetensors(checkpoint.to_vec(), DType::F32, device)?;
    GeometricBranch::load(vb, cfg)
}

/// Predicts grasps for a cloud with a trained branch.
pub fn predict(
    net: &GeometricBranch,
    points: &[Point3<f64>],
    device: &Device,
) -> Result<mmgrasp_geometry::GraspGroup> {
    let fwd = net.forward(points, None, device)?;
    net.decode(points, &fwd)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parameters(cfg: &TrainConfig) -> usize {
        let map = VarMap::new();
        GeometricBranch::load(seeded_var_builder(&map, 0, &Device::Cpu), &cfg.model).unwrap();
        map.all_vars().iter().map(|v| v.elem_count()).sum()
    }

    #[test]
    fn both_configurations_build_and_the_paper_one_is_larger() {
        let (cpu, paper) = (
            TrainConfig::default_cpu("bench".into()),
            TrainConfig::paper("bench".into()),
        );
        let (n_cpu, n_paper) = (parameters(&cpu), parameters(&paper));
        // The shipped checkpoint must stay far below the 20 MB budget (f32).
        assert!(n_cpu * 4 < 20 << 20, "{n_cpu} parameters");
        assert!(n_paper > 4 * n_cpu, "{n_paper} vs {n_cpu}");
        assert_eq!(paper.points, 20_000);
        assert_eq!((paper.decay_every, paper.lr), (80, 1e-3));
    }

    #[test]
    fn ablations_parse_and_change_one_thing() {
        let base = TrainConfig::default_cpu("bench".into());
        for (name, check) in [
            (
                "no-shared-attention",
                (|c: &TrainConfig| c.model.encoder.shared_dim == 0) as fn(&TrainConfig) -> bool,
            ),
            ("no-scene-aware", |c| !c.model.generation.scene_aware),
            ("no-manifold", |c| {
                c.loss.hyperbolic == 0.0 && c.loss.spherical == 0.0
            }),
            ("lambda=0.1,0", |c| {
                c.loss.hyperbolic == 0.1 && c.loss.spherical == 0.0
            }),
        ] {
            let mut cfg = base.clone();
            name.parse::<Ablation>().unwrap().apply(&mut cfg);
            assert!(check(&cfg) && cfg != base, "{name}");
        }
        assert!("lambda=a,b".parse::<Ablation>().is_err());
        assert!("no-heads"
            .parse::<Ablation>()
            .unwrap_err()
            .contains("unknown ablation"));
    }
}
