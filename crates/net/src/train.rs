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

use crate::loss::{stage1_loss, LossTerms, LossWeights};
use crate::model::{GeometricBranch, GeometricConfig};
use crate::targets::{Sample, SampleReader};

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

impl TrainConfig {
    /// The learning rate of an epoch.
    pub fn lr_at(&self, epoch: usize) -> f64 {
        self.lr * 0.1f64.powi((epoch / self.decay_every.max(1)) as i32)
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

/// Teacher forcing: each seed is grouped along the approach of its best label view, or along the line
/// of sight when it has none.
pub fn teacher_approaches(
    reader: &SampleReader,
    sample: &Sample,
    seeds: &[usize],
) -> Vec<Vector3<f64>> {
    seeds
        .iter()
        .map(|&s| match reader.best_view(sample, s) {
            Some(v) => -reader.grid().views()[v],
            None => sample.points[s].coords.normalize(),
        })
        .collect()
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
    let approaches = |seeds: &[usize]| teacher_approaches(reader, sample, seeds);
    let fwd = net.forward(&sample.points, Some(&approaches), device)?;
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
    let device = Device::Cpu;
    std::fs::create_dir_all(out).map_err(candle_core::Error::wrap)?;
    std::fs::write(
        out.join("config.json"),
        serde_json::to_vec_pretty(cfg).map_err(candle_core::Error::wrap)?,
    )
    .map_err(candle_core::Error::wrap)?;
    let mut map = VarMap::new();
    let net = GeometricBranch::load(
        VarBuilder::from_varmap(&map, DType::F32, &device),
        &cfg.model,
    )?;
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
    for epoch in start..cfg.epochs {
        let t = Instant::now();
        opt.set_learning_rate(cfg.lr_at(epoch));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(
            cfg.seed ^ (epoch as u64).wrapping_mul(0x9E37_79B9),
        );
        let mut order = frames.clone();
        order.shuffle(&mut rng);
        let mut terms = Vec::with_capacity(order.len());
        for (i, &(s, f)) in order.iter().enumerate() {
            let mut sample = reader
                .read(s, f, cfg.points, rng.random())
                .map_err(candle_core::Error::wrap)?;
            if cfg.augment {
                augment(&mut sample, &mut rng);
            }
            terms.push(train_step(
                &net, &mut opt, &sample, &reader, &cfg.loss, &device,
            )?);
            on_step(epoch, i + 1, order.len());
        }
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

/// Predicts grasps for a cloud with a trained branch.
pub fn predict(
    net: &GeometricBranch,
    points: &[Point3<f64>],
    device: &Device,
) -> Result<mmgrasp_geometry::GraspGroup> {
    let fwd = net.forward(points, None, device)?;
    net.decode(points, &fwd)
}
