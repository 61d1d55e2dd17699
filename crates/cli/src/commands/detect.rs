//! `mmgrasp detect`: a detector over a dataset's frames, written as a graspnetAPI dump.

use std::path::PathBuf;

use crate::app::scene_list::parse_scene_list;
use anyhow::Result;
use clap::{Args, ValueEnum};

use super::CameraArg;

#[derive(Clone, Copy, ValueEnum)]
enum MethodArg {
    Antipodal,
    Oracle,
    /// The geometric branch (--model DIR; default: the built-in one).
    Net,
}

/// The arguments of `mmgrasp detect`.
#[derive(Args)]
pub struct DetectArgs {
    /// Dataset root in the GraspNet layout.
    #[arg(long)]
    root: PathBuf,
    /// Dump folder to write.
    #[arg(long)]
    dump: PathBuf,
    /// net (the geometric branch), antipodal (the baseline on the observed cloud) or oracle
    /// (the ground-truth labels).
    #[arg(long, value_enum)]
    method: MethodArg,
    /// Camera.
    #[arg(long, value_enum, default_value = "realsense")]
    camera: CameraArg,
    /// Scenes, e.g. 100-189.
    #[arg(long, default_value = "100-189")]
    scenes: String,
    /// Seed of the sampler.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// With --method net: a training output folder (config.json, best.safetensors or
    /// model.safetensors); default: the built-in model.
    #[arg(long)]
    model: Option<PathBuf>,
    /// With --method net: keep grasps that collide with the observed cloud.
    #[arg(long)]
    no_collision_filter: bool,
    /// With --method net: open the jaws this much wider than predicted where the observed cloud
    /// leaves room, mm (0: as predicted; the default was chosen on the validation frames,
    /// docs/geometric-branch.md).
    #[arg(long, default_value_t = mmgrasp::net::collision::WIDTH_MARGIN_M * 1e3)]
    width_margin_mm: f64,
    /// With --method net: grasp centres (seeds) per frame; more than the training's 256 find more
    /// grasps that pass the filters (the default was chosen on the validation frames,
    /// docs/geometric-branch.md). 0: the model's own.
    #[arg(long, default_value_t = mmgrasp::net::validation::DETECT_SEEDS)]
    seeds: usize,
    /// With --method net: filter as training's validation does (NMS first, the collision check
    /// against the workspace crop only, no table clearance), to reproduce figures measured before
    /// these filters (docs/model-history.md).
    #[arg(long)]
    validation_filters: bool,
    /// With --method antipodal: pass its grasps through the network's filters (the evaluator
    /// gripper clear of the table, the collision filter against the whole cloud with the jaws
    /// widened by --width-margin-mm, the approach cone), so that both detectors compare on the
    /// same post-processing.
    #[arg(long)]
    net_filters: bool,
}

/// Runs `mmgrasp detect`.
pub fn run(args: DetectArgs) -> Result<()> {
    let DetectArgs {
        root,
        dump,
        method,
        camera,
        scenes,
        seed,
        model,
        no_collision_filter,
        width_margin_mm,
        seeds,
        validation_filters,
        net_filters,
    } = args;
    if !(width_margin_mm.is_finite() && (0.0..=100.0).contains(&width_margin_mm)) {
        anyhow::bail!("--width-margin-mm is 0-100 mm, not {width_margin_mm}");
    }
    let scenes = parse_scene_list(&scenes).map_err(anyhow::Error::msg)?;
    let detector = match method {
        MethodArg::Antipodal => mmgrasp::detect::Detector::Antipodal {
            net_filters: net_filters.then_some(width_margin_mm * 1e-3),
        },
        MethodArg::Oracle => mmgrasp::detect::Detector::Oracle,
        MethodArg::Net => mmgrasp::detect::Detector::Net {
            model,
            collision_filter: !no_collision_filter,
            width_margin_m: width_margin_mm * 1e-3,
            seeds: (seeds > 0).then_some(seeds),
            validation_filters,
        },
    };
    let start = std::time::Instant::now();
    let n = mmgrasp::detect::run_detector(&root, &dump, camera.into(), &scenes, detector, seed)?;
    println!(
        "wrote {n} frames of predictions to {} in {:.1} s",
        dump.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
