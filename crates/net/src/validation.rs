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
use mmgrasp_geometry::gripper::GripperModel;
use mmgrasp_geometry::group::{NMS_ROTATION_DEG, NMS_TRANSLATION_M};
use mmgrasp_geometry::workspace::Plane;
use mmgrasp_geometry::{Grasp, GraspGroup, Point3};
use serde::{Deserialize, Serialize};

use crate::input::workspace_and_input;
use crate::model::GeometricBranch;
use crate::targets::{FrameObject, SampleReader};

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

/// How [`predict_frame`] turns a cloud into grasps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameOptions {
    /// Points fed to the network (drawn from the workspace).
    pub points: usize,
    /// Seed of the point draw and of the table fit.
    pub seed: u64,
    /// Seeds (grasp centres) the branch chooses per frame (`None`: its configuration's, the
    /// training budget).
    pub seeds: Option<usize>,
    /// Drop grasps whose gripper meets the observed cloud, opening the jaws `width_margin_m`
    /// wider than predicted where the cloud leaves room
    /// ([`crate::collision::widened_collision_filter`]).
    pub collision_filter: bool,
    /// See `collision_filter`, m (0: as predicted).
    pub width_margin_m: f64,
    /// The collision filter checks the whole cloud, not only the workspace crop (which keeps the
    /// table only within [`mmgrasp_geometry::workspace::TABLE_MARGIN_M`] of an object, where open
    /// fingers often reach beyond).
    pub check_whole_cloud: bool,
    /// Each row's (angle, depth) cell is its best whose gripper (the evaluator's model) stays this
    /// far above the table found in the cloud, m; a row with none is dropped (`None`: no check).
    pub table_clearance_m: Option<f64>,
    /// Drop grasps approaching more than this from straight down into the table found in the
    /// cloud, degrees (`None`: no cone).
    pub max_approach_deg: Option<f64>,
    /// Run the collision filter and the cone on every decoded row and NMS after them; else NMS
    /// first. NMS first lets a grasp that the filter then drops suppress its passing neighbours.
    pub filters_before_nms: bool,
}

/// [`FrameOptions::table_clearance_m`] of `detect` and `predict`, m: the fitted plane lies within
/// a few millimetres of the table's points. Chosen on the validation frames (scenes 95-99, the
/// shipped model, 256 seeds): AP 69.99, 70.54, 70.22, 69.72 at 0, 3, 6, 10 mm
/// (docs/geometric-branch.md).
pub const TABLE_CLEARANCE_M: f64 = 0.003;

/// [`FrameOptions::seeds`] of `detect`, chosen on the validation frames (scenes 95-99, the shipped
/// model): AP 70.54 with the training's 256 seeds, 72.47 with 1024 (docs/geometric-branch.md).
pub const DETECT_SEEDS: usize = 1024;

impl FrameOptions {
    /// `detect`'s options: [`DETECT_SEEDS`], the widened collision filter against the whole
    /// cloud, the table clearance, the default cone, filters before NMS.
    pub fn detect(points: usize, seed: u64) -> Self {
        Self {
            seeds: Some(DETECT_SEEDS),
            ..Self::predict(points, seed)
        }
    }

    /// [`Self::detect`] with the branch's own seed count (`predict`, `serve`: a single frame's
    /// latency).
    pub fn predict(points: usize, seed: u64) -> Self {
        Self {
            points,
            seed,
            seeds: None,
            collision_filter: true,
            width_margin_m: crate::collision::WIDTH_MARGIN_M,
            check_whole_cloud: true,
            table_clearance_m: Some(TABLE_CLEARANCE_M),
            max_approach_deg: Some(DEFAULT_MAX_APPROACH_DEG),
            filters_before_nms: true,
        }
    }

    /// What training's validation runs, as before 2026-12-24's twenty-seventh session, so that
    /// every run's curve reads alike: the training's seeds, the jaws as predicted, the filter
    /// against the workspace crop, no table clearance, NMS first.
    pub fn validation(points: usize, seed: u64) -> Self {
        Self {
            width_margin_m: 0.0,
            check_whole_cloud: false,
            table_clearance_m: None,
            filters_before_nms: false,
            ..Self::predict(points, seed)
        }
    }
}

/// The network's ranked grasps for a frame's full cloud (camera frame): its workspace, at most
/// `points` drawn with `seed`, the branch (with `seeds`), each row's cell (with
/// `table_clearance_m`) the best that clears the table, then (with `collision_filter`) the
/// gripper check against the cloud, (with `max_approach_deg`) no grasp approaching from below
/// the table found in the cloud, and NMS (before the filters unless `filters_before_nms`). The
/// one prediction path of `detect`, `predict` and validation.
pub fn predict_frame(
    net: &GeometricBranch,
    cloud: &[Point3<f64>],
    options: &FrameOptions,
    device: &Device,
) -> candle_core::Result<GraspGroup> {
    let frame = workspace_and_input(cloud, options.points, options.seed);
    let resized = options.seeds.map(|m| net.with_seeds(m));
    let net = resized.as_ref().unwrap_or(net);
    let fwd = net.forward(&frame.input, None, device)?;
    let model = GripperModel::default();
    let g = match (options.table_clearance_m, frame.table) {
        (Some(margin), Some(table)) => {
            let clears = |g: &Grasp| model.lowest_height(g, &table) > margin;
            net.decode_rows_clearing(&frame.input, &fwd, &clears)?
        }
        _ => net.decode_rows(&frame.input, &fwd)?,
    };
    Ok(filter_frame_grasps(
        g,
        cloud,
        &frame.workspace,
        frame.table,
        options,
    ))
}

/// The filters of [`predict_frame`] on a frame's grasps (any detector's; camera frame): with
/// `table_clearance_m`, grasps whose evaluator gripper comes closer to `table` are dropped (the
/// network's rows have already taken a cell that clears); then the collision filter against
/// `cloud` (or `workspace`), the approach cone and NMS in `options`' order; best first.
pub fn filter_frame_grasps(
    mut g: GraspGroup,
    cloud: &[Point3<f64>],
    workspace: &[Point3<f64>],
    table: Option<Plane>,
    options: &FrameOptions,
) -> GraspGroup {
    if let (Some(margin), Some(table)) = (options.table_clearance_m, table) {
        let model = GripperModel::default();
        g = GraspGroup::new(
            g.grasps
                .into_iter()
                .filter(|x| model.lowest_height(x, &table) > margin)
                .collect(),
        );
    }
    let nms = |g: GraspGroup| g.nms(NMS_TRANSLATION_M, NMS_ROTATION_DEG.to_radians());
    if !options.filters_before_nms {
        g = nms(g);
    }
    if options.collision_filter {
        let obstacles = if options.check_whole_cloud {
            cloud
        } else {
            workspace
        };
        g = crate::collision::widened_collision_filter(&g, obstacles, options.width_margin_m);
    }
    if let (Some(max), Some(table)) = (options.max_approach_deg, table) {
        g = GraspGroup::new(
            g.grasps
                .into_iter()
                .filter(|x| within_approach_cone(x, &table, max))
                .collect(),
        );
    }
    if options.filters_before_nms {
        g = nms(g);
    }
    g.sort_by_score();
    g
}

struct Frame {
    cloud: Vec<Point3<f64>>,
    scene: FrameScene,
    /// The frame's objects with their labels, for the width metric.
    objects: Vec<FrameObject>,
}

/// The validation frames, loaded once: clouds, the evaluator's scenes and the labels.
pub struct ValidationSet {
    frames: Vec<Frame>,
    options: EvalOptions,
    reader: SampleReader,
}

/// What a validation measures.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ValidationScores {
    /// AP, AP0.8, AP0.4 over the frames, %.
    #[serde(flatten)]
    pub ap: ApSummary,
    /// Width against the matched labels (see [`WidthStats`]).
    #[serde(flatten)]
    pub width: WidthStats,
}

/// Predicted widths of the grasps matched to a good label ([`SampleReader::matched_label`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct WidthStats {
    /// Grasps matched.
    pub width_matched: usize,
    /// Median |predicted − label width|, m.
    pub width_error_median_m: f64,
    /// Pearson correlation of predicted with label width.
    pub width_label_corr: f64,
    /// Pearson correlation of predicted width with predicted score (near 1: width follows the score).
    pub width_score_corr: f64,
}

fn pearson(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    if x.len() < 2 {
        return 0.0;
    }
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    let d = (sxx * syy).sqrt();
    if d > 0.0 {
        sxy / d
    } else {
        0.0
    }
}

impl WidthStats {
    /// From (predicted width, label width, predicted score) triples.
    pub fn of(matched: &[(f64, f64, f64)]) -> Self {
        if matched.is_empty() {
            return Self::default();
        }
        let mut err: Vec<f64> = matched.iter().map(|(p, l, _)| (p - l).abs()).collect();
        err.sort_by(f64::total_cmp);
        let median = if err.len() % 2 == 1 {
            err[err.len() / 2]
        } else {
            0.5 * (err[err.len() / 2 - 1] + err[err.len() / 2])
        };
        let (p, l, s): (Vec<f64>, Vec<f64>, Vec<f64>) = (
            matched.iter().map(|m| m.0).collect(),
            matched.iter().map(|m| m.1).collect(),
            matched.iter().map(|m| m.2).collect(),
        );
        Self {
            width_matched: matched.len(),
            width_error_median_m: median,
            width_label_corr: pearson(&p, &l),
            width_score_corr: pearson(&p, &s),
        }
    }
}

impl ValidationSet {
    /// Loads the frames of `cfg` from the dataset at `root`.
    pub fn load(root: &Path, camera: Camera, cfg: &ValidationConfig) -> Result<Self, String> {
        let ds = GraspNetRoot::new(root);
        let reader = SampleReader::new(root, camera);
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
                // Only the labelled objects are used (the sampled cloud is not).
                let labelled = reader
                    .read(s, f, 1, VALIDATION_SEED)
                    .map_err(|e| format!("validation scene {s} frame {f}: {e}"))?
                    .objects;
                frames.push(Frame {
                    cloud,
                    scene,
                    objects: labelled,
                });
            }
        }
        Ok(Self {
            frames,
            options,
            reader,
        })
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether there is no frame.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// AP of `net` over the frames (input of `points` points, collision filter on as in `detect`
    /// but with the predicted widths), and its widths against the labels.
    pub fn evaluate(
        &self,
        net: &GeometricBranch,
        points: usize,
        device: &Device,
    ) -> candle_core::Result<ValidationScores> {
        let mut precision = Vec::with_capacity(self.frames.len());
        let mut matched = Vec::new();
        for (i, f) in self.frames.iter().enumerate() {
            let options = FrameOptions::validation(points, VALIDATION_SEED ^ i as u64);
            let g = predict_frame(net, &f.cloud, &options, device)?;
            precision.push(evaluate_frame(&g, &f.scene, &self.options).precision);
            for x in &g.grasps {
                if let Some((w, _)) = self.reader.matched_label(&f.objects, x) {
                    matched.push((x.width, f64::from(w), x.score));
                }
            }
        }
        Ok(ValidationScores {
            ap: ApSummary::of_frames(&precision),
            width: WidthStats::of(&matched),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn width_stats_median_and_correlations() {
        // Predicted = label + 1 cm for three, + 3 cm for one: median error 1 cm.
        let m = [
            (0.03, 0.02, 0.9),
            (0.05, 0.04, 0.1),
            (0.07, 0.06, 0.5),
            (0.09, 0.06, 0.7),
        ];
        let w = WidthStats::of(&m);
        assert_eq!(w.width_matched, 4);
        assert!((w.width_error_median_m - 0.01).abs() < 1e-12);
        assert!(w.width_label_corr > 0.9);
        assert!(w.width_score_corr.abs() < 0.5);
        assert_eq!(WidthStats::of(&[]), WidthStats::default());
    }

    #[test]
    fn detect_grasps_keep_the_evaluator_gripper_above_the_table() {
        // A table 0.6 m in front of the camera and a 4 cm block standing on it.
        let mut cloud = Vec::new();
        for i in 0..60 {
            for j in 0..60 {
                let (x, y) = (-0.12 + 0.004 * f64::from(i), -0.12 + 0.004 * f64::from(j));
                cloud.push(Point3::new(x, y, 0.6));
                if x.abs() < 0.02 && y.abs() < 0.02 {
                    cloud.push(Point3::new(x, y, 0.56));
                }
            }
        }
        let dev = Device::Cpu;
        let map = candle_nn::VarMap::new();
        let net = crate::model::tests::tiny_branch(&map, &dev);
        let options = FrameOptions {
            seeds: Some(64),
            collision_filter: false,
            max_approach_deg: None,
            ..FrameOptions::detect(600, 0)
        };
        let g = predict_frame(&net, &cloud, &options, &dev).unwrap();
        let table = workspace_and_input(&cloud, 600, 0).table.expect("a table");
        let model = GripperModel::default();
        assert!(!g.is_empty());
        assert!(g
            .grasps
            .iter()
            .all(|x| model.lowest_height(x, &table) > TABLE_CLEARANCE_M));
        // Best first, NMS-distinct.
        assert!(g.grasps.windows(2).all(|w| w[0].score >= w[1].score));
        assert_eq!(
            g.nms(NMS_TRANSLATION_M, NMS_ROTATION_DEG.to_radians())
                .len(),
            g.len()
        );
        // Without the clearance some rows of this untrained branch reach into the table.
        let loose = FrameOptions {
            table_clearance_m: None,
            ..options
        };
        let h = predict_frame(&net, &cloud, &loose, &dev).unwrap();
        assert!(h
            .grasps
            .iter()
            .any(|x| model.lowest_height(x, &table) <= TABLE_CLEARANCE_M));
    }
}
