//! `mmgrasp eval`: a graspnetAPI dump scored with the official protocol.

use std::path::PathBuf;

use crate::app::scene_list::parse_scene_list;
use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use mmgrasp::eval::{evaluate_dataset, EvalOptions, EvalRequest, GraspLog, Judged, Split};

use super::CameraArg;

#[derive(Clone, Copy, ValueEnum)]
enum SplitArg {
    Seen,
    Similar,
    Novel,
    All,
}

/// The arguments of `mmgrasp eval`.
#[derive(Args)]
pub struct EvalArgs {
    /// Dataset root in the GraspNet-1Billion layout (scenes/, models/).
    #[arg(long)]
    root: PathBuf,
    /// Prediction dump folder.
    #[arg(long)]
    dump: PathBuf,
    /// Camera whose frames are evaluated.
    #[arg(long, value_enum, default_value = "realsense")]
    camera: CameraArg,
    /// Test split: seen (100-129), similar (130-159), novel (160-189) or all.
    #[arg(long, value_enum, default_value = "all")]
    split: SplitArg,
    /// Scenes to evaluate instead of the split's, e.g. 100,101,120-125.
    #[arg(long)]
    scenes: Option<String>,
    /// Write the results as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Cache folder for finished scenes (default: DUMP/.mmgrasp-cache).
    #[arg(long)]
    cache: Option<PathBuf>,
    /// Do not read or write the cache.
    #[arg(long)]
    no_cache: bool,
    /// Exact, deterministic alternatives to the official quirks (out-of-grid SDF lookups over all
    /// surface voxels; linear zero crossings on planar SDFs). Default: official behaviour.
    #[arg(long)]
    deterministic: bool,
    /// Write every grasp the protocol judged (after NMS and top-K) to this JSON-lines file: scene,
    /// frame, object id, the 17 columns as judged, score (smallest friction coefficient that
    /// holds, -1 for none), collision, empty.
    #[arg(long, value_name = "FILE")]
    grasps: Option<PathBuf>,
    /// With --grasps: judge every grasp of the dump on its own (no NMS, no top-K) and log them
    /// all with their row in the file; no AP is computed.
    #[arg(long, requires = "grasps")]
    each_grasp: bool,
}

/// Runs `mmgrasp eval`.
pub fn run(args: EvalArgs) -> Result<()> {
    let EvalArgs {
        root,
        dump,
        camera,
        split,
        scenes,
        json,
        cache,
        no_cache,
        deterministic,
        grasps,
        each_grasp,
    } = args;
    let scenes = match scenes {
        Some(s) => parse_scene_list(&s).map_err(anyhow::Error::msg)?,
        None => match split {
            SplitArg::Seen => Split::Seen.scenes().collect(),
            SplitArg::Similar => Split::Similar.scenes().collect(),
            SplitArg::Novel => Split::Novel.scenes().collect(),
            SplitArg::All => (100..190).collect(),
        },
    };
    if !root.join("scenes").is_dir() {
        bail!(
            "{}: not a GraspNet root (no scenes/ folder)",
            root.display()
        );
    }
    let camera = camera.into();
    let cache_dir = (!no_cache).then(|| cache.unwrap_or_else(|| dump.join(".mmgrasp-cache")));
    let options = if deterministic {
        EvalOptions::deterministic()
    } else {
        EvalOptions::default()
    };
    let req = EvalRequest {
        root,
        dump,
        camera,
        scenes,
        options,
        cache_dir,
        progress: true,
        grasp_log: grasps.map(|path| GraspLog {
            path,
            judged: if each_grasp {
                Judged::EachGrasp
            } else {
                Judged::Protocol
            },
        }),
    };
    run_eval(&req, json.as_deref())
}

/// Evaluates, prints the table (and the grasp log's size), writes the JSON when asked.
pub fn run_eval(req: &EvalRequest, json: Option<&std::path::Path>) -> Result<()> {
    let start = std::time::Instant::now();
    let result = evaluate_dataset(req)?;
    println!(
        "camera {}, evaluated in {:.2} s",
        req.camera,
        start.elapsed().as_secs_f64()
    );
    if let Some(log) = &req.grasp_log {
        let n: usize = result.scenes.iter().map(|s| s.grasps.len()).sum();
        println!("{n} judged grasps written to {}", log.path.display());
        if log.judged == Judged::EachGrasp {
            return Ok(());
        }
    }
    print!("{}", result.table());
    if let Some(path) = json {
        std::fs::write(path, serde_json::to_vec_pretty(&result)?)
            .with_context(|| format!("writing {}", path.display()))?;
        println!("results written to {}", path.display());
    }
    Ok(())
}
