//! `mmgrasp detect`: run a classical detector over a dataset and write a graspnetAPI dump.

use std::path::Path;

use indicatif::{ProgressBar, ProgressStyle};
use mmgrasp_baseline::antipodal::{antipodal_grasps, AntipodalConfig};
use mmgrasp_baseline::cloud::Cloud;
use mmgrasp_baseline::oracle::oracle_grasps;
use mmgrasp_data::image::read_depth;
use mmgrasp_data::layout::dump_path;
use mmgrasp_data::{Camera, DataError, GraspNetRoot, Intrinsics};
use mmgrasp_geometry::workspace::workspace_and_table;
use mmgrasp_geometry::Point3;
use mmgrasp_net::validation::{filter_frame_grasps, FrameOptions};

/// Voxel size of the observed cloud the antipodal sampler works on, m.
pub const CLOUD_VOXEL_M: f64 = 0.004;
/// Label grasps the oracle emits per object.
pub const ORACLE_PER_OBJECT: usize = 10;

/// Which detector.
#[derive(Debug, Clone, PartialEq)]
pub enum Detector {
    /// The antipodal sampler on the frame's depth image; with `net_filters` (a width margin), its
    /// grasps then pass the network's filters of `detect` ([`filter_frame_grasps`] with
    /// [`FrameOptions::detect`]: the evaluator gripper clear of the table, the widened collision
    /// filter against the whole cloud, the approach cone), so that the two compare on the same
    /// post-processing.
    Antipodal {
        /// Apply the network's filters, with this width margin, m.
        net_filters: Option<f64>,
    },
    /// The ground-truth labels.
    Oracle,
    /// A trained geometric branch.
    Net {
        /// A `mmgrasp train` output folder; `None`: the built-in model.
        model: Option<std::path::PathBuf>,
        /// Drop grasps that collide with the observed cloud or close on nothing.
        collision_filter: bool,
        /// With the filter: open the jaws this much wider than predicted where the cloud
        /// leaves room, m.
        width_margin_m: f64,
        /// Seeds per frame ([`FrameOptions::seeds`]; `None`: the model's own).
        seeds: Option<usize>,
        /// The filters as training's validation runs them ([`FrameOptions::validation`]: NMS
        /// first, the workspace crop only, no table clearance), to reproduce figures measured
        /// before 2026-12-24's later session.
        validation_filters: bool,
    },
}

/// Every valid pixel of a depth image as a point (camera frame, m).
fn frame_points(depth: &mmgrasp_data::image::DepthImage, k: &Intrinsics) -> Vec<Point3<f64>> {
    mmgrasp_data::camera::depth_to_cloud(depth, k, mmgrasp_data::camera::GRASPNET_FACTOR_DEPTH)
        .into_iter()
        .map(|(_, p)| p)
        .collect()
}

/// A frame's depth image and its camera's intrinsics.
fn frame_depth(
    ds: &GraspNetRoot,
    scene: u32,
    camera: Camera,
    frame: usize,
) -> Result<(mmgrasp_data::image::DepthImage, Intrinsics), DataError> {
    let k = ds.intrinsics(scene, camera)?;
    let depth = read_depth(&ds.frame_file(scene, camera, "depth", frame, "png"))?;
    Ok((depth, k))
}

/// Writes `dump/scene_%04d/<camera>/%04d.npy` for every frame of `scenes`; returns frames written.
pub fn run_detector(
    root: &Path,
    dump: &Path,
    camera: Camera,
    scenes: &[u32],
    detector: Detector,
    seed: u64,
) -> Result<usize, DataError> {
    let ds = GraspNetRoot::new(root);
    let mut jobs = Vec::new();
    for &s in scenes {
        for f in 0..ds.frame_count(s, camera)? {
            jobs.push((s, f));
        }
    }
    let bar = ProgressBar::new(jobs.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} frames (eta {eta})")
            .expect("static template")
            .progress_chars("=> "),
    );
    let net = match &detector {
        Detector::Net { model: dir, .. } => Some(
            crate::model::TrainedModel::load(dir.as_deref()).map_err(|e| {
                DataError::format(dir.clone().unwrap_or_default(), format!("{e:#}"))
            })?,
        ),
        _ => None,
    };
    for &(s, f) in &jobs {
        let grasps = match &detector {
            Detector::Net {
                model: dir,
                collision_filter,
                width_margin_m,
                seeds,
                validation_filters,
            } => {
                let (depth, k) = frame_depth(&ds, s, camera, f)?;
                let pts = frame_points(&depth, &k);
                let model = net.as_ref().expect("loaded above");
                let frame_seed = seed ^ (u64::from(s) << 16) ^ f as u64;
                let base = if *validation_filters {
                    FrameOptions::validation(model.points, frame_seed)
                } else {
                    FrameOptions::detect(model.points, frame_seed)
                };
                let options = FrameOptions {
                    collision_filter: *collision_filter,
                    width_margin_m: *width_margin_m,
                    seeds: *seeds,
                    ..base
                };
                model.predict(&pts, &options).map_err(|e| {
                    DataError::format(dir.clone().unwrap_or_default(), format!("{e:#}"))
                })?
            }
            Detector::Oracle => oracle_grasps(&ds, s, camera, f, ORACLE_PER_OBJECT)?,
            Detector::Antipodal { net_filters } => {
                let (depth, k) = frame_depth(&ds, s, camera, f)?;
                let frame_seed = seed ^ (u64::from(s) << 16) ^ f as u64;
                let cloud = Cloud::from_depth(&depth, &k, CLOUD_VOXEL_M, frame_seed);
                let g = antipodal_grasps(
                    &cloud,
                    &AntipodalConfig {
                        seed: frame_seed,
                        ..AntipodalConfig::default()
                    },
                );
                if let Some(margin) = net_filters {
                    let pts = frame_points(&depth, &k);
                    let (ws, table) = workspace_and_table(&pts, frame_seed);
                    let workspace: Vec<_> = ws.iter().map(|&i| pts[i]).collect();
                    let options = FrameOptions {
                        width_margin_m: *margin,
                        ..FrameOptions::detect(0, frame_seed)
                    };
                    filter_frame_grasps(g, &pts, &workspace, table, &options)
                } else {
                    g
                }
            }
        };
        let p = dump_path(dump, s, camera, f);
        let dir = p.parent().expect("dump path has a parent");
        std::fs::create_dir_all(dir).map_err(|e| DataError::io(dir, e))?;
        grasps.write_npy(&p)?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(jobs.len())
}
