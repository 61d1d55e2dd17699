//! A fixed validation set scored during training with the official protocol: frames of training-split
//! scenes that the run never trains on, predicted exactly as `mmgrasp detect --method net` does
//! ([`predict_frame`]) and evaluated in memory by `mmgrasp-eval` (no dump files).

use std::path::Path;

use candle_core::Device;
use mmgrasp_data::camera::{depth_to_cloud, GRASPNET_FACTOR_DEPTH};
use mmgrasp_data::image::read_depth;
use mmgrasp_data::{Camera, GraspNetRoot};
use mmgrasp_eval::{evaluate_frame, ApSummary, EvalOptions, FrameScene, ModelCache};
use mmgrasp_geometry::approach_cone::{within_approach_cone, DEFAULT_MAX_APPROACH_DEG};
use mmgrasp_geometry::workspace::fit_table_plane;
use mmgrasp_geometry::{GraspGroup, Point3};
use serde::{Deserialize, Serialize};

use crate::input::workspace_and_input;
use crate::model::GeometricBranch;

/// Which frames are validated, and how often.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ValidationConfig {
    /// Scenes (never among the training scenes).
    pub scenes: Vec<u32>,
    /// Every this many frames of each scene (1 = all).
    pub frame_stride: usize,
    /// Validate every this many training steps (and at the end of every epoch).
    pub every: usize,
}

/// Seed of the validation frames' point draws: fixed, so every validation sees the same input.
const VALIDATION_SEED: u64 = 0x5EED_0FA1;

/// The network's ranked grasps for a frame's full cloud (camera frame): its workspace, at most
/// `points` drawn with `seed`, the branch, then (with `collision_filter`) the gripper check against
/// the workspace cloud, and no grasp approaching more than [`DEFAULT_MAX_APPROACH_DEG`] from
/// straight down into the table found in the cloud. The one prediction path of `detect`, `demo`
/// and validation.
pub fn predict_frame(
    net: &GeometricBranch,
    cloud: &[Point3<f64>],
    points: usize,
    seed: u64,
    collision_filter: bool,
    device: &Device,
) -> candle_core::Result<GraspGroup> {
    let (workspace, input) = workspace_and_input(cloud, points, seed);
    let mut g = crate::train::predict(net, &input, device)?;
    if collision_filter {
        g = crate::collision::collision_filter(&g, &workspace);
    }
    // The same plane the workspace crop found (same points, same seed).
    if let Some(table) = fit_table_plane(cloud, seed) {
        g = GraspGroup::new(
            g.grasps
                .into_iter()
                .filter(|x| within_approach_cone(x, &table, DEFAULT_MAX_APPROACH_DEG))
                .collect(),
        );
    }
    g.sort_by_score();
    Ok(g)
}

struct Frame {
    cloud: Vec<Point3<f64>>,
    scene: FrameScene,
}

/// The validation frames, loaded once: clouds and the evaluator's scenes.
pub struct ValidationSet {
    frames: Vec<Frame>,
    options: EvalOptions,
}

impl ValidationSet {
    /// Loads the frames of `cfg` from the dataset at `root`.
    pub fn load(root: &Path, camera: Camera, cfg: &ValidationConfig) -> Result<Self, String> {
        let ds = GraspNetRoot::new(root);
        let options = EvalOptions::default();
        let models = ModelCache::default();
        let mut frames = Vec::new();
        for &s in &cfg.scenes {
            let objects = mmgrasp_eval::scene_objects(&ds, camera, s, &models, &options)
                .map_err(|e| format!("validation scene {s}: {e}"))?;
            let n = ds
                .frame_count(s, camera)
                .map_err(|e| format!("validation scene {s}: {e}"))?;
            let k = ds
                .intrinsics(s, camera)
                .map_err(|e| format!("validation scene {s}: {e}"))?;
            for f in (0..n).step_by(cfg.frame_stride.max(1)) {
                let depth = read_depth(&ds.frame_file(s, camera, "depth", f, "png"))
                    .map_err(|e| format!("validation scene {s} frame {f}: {e}"))?;
                let cloud = depth_to_cloud(&depth, &k, GRASPNET_FACTOR_DEPTH)
                    .into_iter()
                    .map(|(_, p)| p)
                    .collect();
                let scene = mmgrasp_eval::frame_scene(&ds, camera, s, f, &objects)
                    .map_err(|e| format!("validation scene {s} frame {f}: {e}"))?;
                frames.push(Frame { cloud, scene });
            }
        }
        Ok(Self { frames, options })
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether there is no frame.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// AP of `net` over the frames (input of `points` points, collision filter on, as `detect`).
    pub fn evaluate(
        &self,
        net: &GeometricBranch,
        points: usize,
        device: &Device,
    ) -> candle_core::Result<ApSummary> {
        let mut precision = Vec::with_capacity(self.frames.len());
        for (i, f) in self.frames.iter().enumerate() {
            let g = predict_frame(
                net,
                &f.cloud,
                points,
                VALIDATION_SEED ^ i as u64,
                true,
                device,
            )?;
            precision.push(evaluate_frame(&g, &f.scene, &self.options).precision);
        }
        Ok(ApSummary::of_frames(&precision))
    }
}
