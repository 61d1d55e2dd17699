//! Stage-1 training: Adam (lr 1e-3, × 0.1 every `decay_every` epochs), augmentation by a random
//! rotation about the optical axis and point jitter, a metrics log, and atomic safetensors
//! checkpoints every epoch with resume.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use candle_core::{DType, Device, Result};
use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarBuilder, VarMap};
use mmgrasp_data::Camera;
use mmgrasp_geometry::{Point3, Rotation3, Vector3};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::generation::utility_seeds;
use crate::loss::{stage1_loss, LossTerms, LossWeights};
use crate::model::{GeometricBranch, GeometricConfig, Teacher};
use crate::seeded::seeded_var_builder;
use crate::targets::{Sample, SampleReader};

/// Frames read ahead of the optimiser.
const PREFETCH_FRAMES: usize = 2;
/// Mixed into a frame's seed for its augmentation stream.
const AUGMENT_STREAM: u64 = 0xA11C_E5ED;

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
}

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
    /// The default configuration: one epoch (~14 min on 2 CPU cores) over the 800 training frames of
    /// the default synthetic benchmark at `data`. Measured: later epochs lower the loss but also the AP,
    /// on training scenes as on test scenes (the objective does not yet track AP), so the default stops
    /// at the best one.
    pub fn default_cpu(data: PathBuf) -> Self {
        Self {
            model: GeometricConfig::default(),
            loss: LossWeights::default(),
            data,
            scenes: (0..100).collect(),
            epochs: 1,
            lr: 1e-3,
            decay_every: 4,
            points: 4096,
            augment: true,
            seed: 0,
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

/// One epoch's log line.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EpochLog {
    /// Epoch index.
    pub epoch: usize,
    /// Learning rate used.
    pub lr: f64,
    /// Mean loss terms.
    pub loss: LossTerms,
    /// Wall time, s.
    pub seconds: f64,
}

/// One training step's log line (`steps.jsonl`, written per finished epoch so a resumed run's file
/// holds every step exactly once).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StepLog {
    /// Epoch index.
    pub epoch: usize,
    /// Step within the epoch.
    pub step: usize,
    /// Loss terms of the step.
    pub loss: LossTerms,
}

/// Per-step log file of a training output folder.
pub const STEP_LOG: &str = "steps.jsonl";

/// Reads a training folder's per-step log (empty when there is none).
pub fn read_step_log(out: &Path) -> std::io::Result<Vec<StepLog>> {
    let path = out.join(STEP_LOG);
    if !path.exists() {
        return Ok(Vec::new());
    }
    std::fs::read_to_string(&path)?
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            serde_json::from_str(l).map_err(|e| {
                std::io::Error::new(
                    std::io::ErrorKind::InvalidData,
                    format!("{}: {e}", path.display()),
                )
            })
        })
        .collect()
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
/// the object points that have labels, each grouped along the approach of its best label view (the
/// line of sight when it has none).
pub fn teacher(reader: &SampleReader, sample: &Sample, m: usize) -> Teacher {
    let utility: Vec<f64> = sample
        .graspness
        .iter()
        .map(|&g| 1.0 + f64::from(g))
        .collect();
    let labelled: Vec<bool> = sample
        .owner
        .iter()
        .zip(&sample.graspness)
        .map(|(o, &g)| o.is_some() && g > 0.0)
        .collect();
    let seeds = utility_seeds(&sample.points, &utility, &labelled, m);
    let approaches = seeds
        .iter()
        .map(|&s| match reader.best_view(sample, s) {
            Some(v) => -reader.grid().views()[v],
            None => sample.points[s].coords.normalize(),
        })
        .collect();
    Teacher { seeds, approaches }
}

/// One optimisation step on a sample; returns the loss terms.
pub fn train_step(
    net: &GeometricBranch,
    opt: &mut AdamW,
    sample: &Sample,
    reader: &SampleReader,
    w: &LossWeights,
    device: &Device,
) -> Result<LossTerms> {
    let t = teacher(reader, sample, net.cfg.generation.seeds);
    let fwd = net.forward(&sample.points, Some(&t), device)?;
    let (loss, terms) = stage1_loss(net, &fwd, sample, reader, w, device)?;
    opt.backward_step(&loss)?;
    Ok(terms)
}

fn mean_terms(all: &[LossTerms]) -> LossTerms {
    let n = all.len().max(1) as f32;
    let mut m = LossTerms::default();
    for t in all {
        m.total += t.total / n;
        m.objectness += t.objectness / n;
        m.graspness += t.graspness / n;
        m.view += t.view / n;
        m.rotation += t.rotation / n;
        m.depth += t.depth / n;
        m.width += t.width / n;
        m.score += t.score / n;
        m.tolerance += t.tolerance / n;
        m.manifold += t.manifold / n;
    }
    m
}

/// Writes the parameters to `path` atomically.
pub fn save_checkpoint(map: &VarMap, path: &Path) -> Result<()> {
    let tmp = path.with_extension("safetensors.tmp");
    map.save(&tmp)?;
    std::fs::rename(&tmp, path).map_err(candle_core::Error::wrap)
}

/// Trains into `out` (`config.json`, `metrics.jsonl`, `epoch_%03d.safetensors`, `model.safetensors`),
/// resuming from the newest epoch checkpoint there if `resume`. `on_step` sees (epoch, step, steps).
pub fn train(
    cfg: &TrainConfig,
    out: &Path,
    resume: bool,
    on_step: &dyn Fn(usize, usize, usize),
) -> Result<Vec<EpochLog>> {
    let device = compute_device();
    std::fs::create_dir_all(out).map_err(candle_core::Error::wrap)?;
    std::fs::write(
        out.join("config.json"),
        serde_json::to_vec_pretty(cfg).map_err(candle_core::Error::wrap)?,
    )
    .map_err(candle_core::Error::wrap)?;
    let mut map = VarMap::new();
    let net = GeometricBranch::load(seeded_var_builder(&map, cfg.seed, &device), &cfg.model)?;
    let mut start = 0;
    if resume {
        let last = (0..cfg.epochs)
            .rev()
            .find(|e| out.join(format!("epoch_{e:03}.safetensors")).exists());
        if let Some(e) = last {
            map.load(out.join(format!("epoch_{e:03}.safetensors")))?;
            start = e + 1;
        }
    }
    let reader = SampleReader::new(&cfg.data, Camera::Realsense);
    let root = mmgrasp_data::GraspNetRoot::new(&cfg.data);
    let mut frames = Vec::new();
    for &s in &cfg.scenes {
        for f in 0..root
            .frame_count(s, Camera::Realsense)
            .map_err(candle_core::Error::wrap)?
        {
            frames.push((s, f));
        }
    }
    let mut opt = AdamW::new(
        map.all_vars(),
        ParamsAdamW {
            lr: cfg.lr_at(start),
            weight_decay: 0.0,
            ..Default::default()
        },
    )?;
    let mut logs = Vec::new();
    let mut log_file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(out.join("metrics.jsonl"))
        .map_err(candle_core::Error::wrap)?;
    let mut step_file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(out.join(STEP_LOG))
        .map_err(candle_core::Error::wrap)?;
    for epoch in start..cfg.epochs {
        let t = Instant::now();
        opt.set_learning_rate(cfg.lr_at(epoch));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(
            cfg.seed ^ (epoch as u64).wrapping_mul(0x9E37_79B9),
        );
        let mut order = frames.clone();
        order.shuffle(&mut rng);
        let seeds: Vec<u64> = order.iter().map(|_| rng.random()).collect();
        let mut terms = Vec::with_capacity(order.len());
        // Reading a frame's targets (~0.3 s, single-threaded) overlaps the previous frame's step.
        std::thread::scope(|scope| -> Result<()> {
            let (tx, rx) = std::sync::mpsc::sync_channel(PREFETCH_FRAMES);
            let reader = &reader;
            let (order, seeds) = (&order, &seeds);
            scope.spawn(move || {
                for (&(s, f), &seed) in order.iter().zip(seeds) {
                    let sample = reader.read(s, f, cfg.points, seed).map(|mut sample| {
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
            for i in 0..order.len() {
                let sample = rx
                    .recv()
                    .map_err(candle_core::Error::wrap)?
                    .map_err(candle_core::Error::wrap)?;
                terms.push(train_step(
                    &net, &mut opt, &sample, reader, &cfg.loss, &device,
                )?);
                on_step(epoch, i + 1, order.len());
            }
            Ok(())
        })?;
        let log = EpochLog {
            epoch,
            lr: cfg.lr_at(epoch),
            loss: mean_terms(&terms),
            seconds: t.elapsed().as_secs_f64(),
        };
        writeln!(
            log_file,
            "{}",
            serde_json::to_string(&log).map_err(candle_core::Error::wrap)?
        )
        .map_err(candle_core::Error::wrap)?;
        let mut lines = String::new();
        for (i, loss) in terms.iter().enumerate() {
            let l = StepLog {
                epoch,
                step: i,
                loss: *loss,
            };
            lines += &serde_json::to_string(&l).map_err(candle_core::Error::wrap)?;
            lines.push('\n');
        }
        step_file
            .write_all(lines.as_bytes())
            .map_err(candle_core::Error::wrap)?;
        save_checkpoint(&map, &out.join(format!("epoch_{epoch:03}.safetensors")))?;
        logs.push(log);
    }
    save_checkpoint(&map, &out.join("model.safetensors"))?;
    Ok(logs)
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
