//! The trained geometric branch the commands run: a training output folder (`config.json`,
//! `best.safetensors` or `model.safetensors`) or, by default, the model shipped in `models/default/` and built into the
//! binary, so `mmgrasp demo` and `mmgrasp predict` work from any directory.

use std::path::Path;

use anyhow::{Context, Result};
use mmgrasp_geometry::{GraspGroup, Point3};
use mmgrasp_net::model::GeometricBranch;
use mmgrasp_net::train::{compute_device, load_model, load_model_from_bytes, TrainConfig};
use mmgrasp_net::validation::{predict_frame, FrameOptions};

/// The shipped model's training configuration.
const DEFAULT_CONFIG: &[u8] = include_bytes!("../../../models/default/config.json");
/// The shipped model's weights.
const DEFAULT_WEIGHTS: &[u8] = include_bytes!("../../../models/default/model.safetensors");

/// A geometric branch with the point budget it was trained at.
pub struct TrainedModel {
    /// The network.
    pub net: GeometricBranch,
    /// Points per input cloud (as in training).
    pub points: usize,
    /// Where it came from, for messages.
    pub source: String,
}

impl TrainedModel {
    /// Loads `dir` (a `mmgrasp train` output folder: its `best.safetensors`, the best validated
    /// parameters, or else `model.safetensors`), or the built-in model for `None`.
    pub fn load(dir: Option<&Path>) -> Result<Self> {
        let device = compute_device();
        match dir {
            None => {
                let cfg: TrainConfig = serde_json::from_slice(DEFAULT_CONFIG)
                    .context("the built-in model's configuration")?;
                Ok(Self {
                    net: load_model_from_bytes(DEFAULT_WEIGHTS, &cfg.model, &device)?,
                    points: cfg.points,
                    source: "the built-in model (models/default)".into(),
                })
            }
            Some(dir) => {
                let cfg_path = dir.join("config.json");
                let cfg: TrainConfig = serde_json::from_slice(
                    &std::fs::read(&cfg_path)
                        .with_context(|| format!("reading {}", cfg_path.display()))?,
                )
                .with_context(|| format!("{}: not a training configuration", cfg_path.display()))?;
                // A training folder's best validated parameters, if it has them.
                let best = dir.join("best.safetensors");
                let weights = if best.exists() {
                    best
                } else {
                    dir.join("model.safetensors")
                };
                let net = load_model(&weights, &cfg.model, &device).with_context(|| {
                    format!("{}: not weights of this configuration", weights.display())
                })?;
                Ok(Self {
                    net,
                    points: cfg.points,
                    source: dir.display().to_string(),
                })
            }
        }
    }

    /// `predict`'s [`FrameOptions::predict`] for this model: at most `points` (default: the
    /// training budget) drawn with `seed`.
    pub fn options(&self, points: Option<usize>, seed: u64) -> FrameOptions {
        FrameOptions::predict(points.unwrap_or(self.points), seed)
    }

    /// Ranked grasps (camera frame) for a full cloud, as `options` say ([`predict_frame`]).
    pub fn predict(&self, cloud: &[Point3<f64>], options: &FrameOptions) -> Result<GraspGroup> {
        Ok(predict_frame(&self.net, cloud, options, &compute_device())?)
    }
}
