//! `mmgrasp bench`: the evaluator against the official tool's figures; with `--physics`, the
//! simulation's physics and renderer beside PyBullet on one scene.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

/// The arguments of `mmgrasp bench`.
#[derive(Args)]
pub struct BenchArgs {
    /// Fewer repetitions (for a smoke run).
    #[arg(long)]
    quick: bool,
    /// Benchmark the simulation instead: the same table, 10 objects and grasp in rapier and (with
    /// --pybullet) PyBullet, steps per second and the render time of a 640 x 480 RGB-D frame
    /// (`bash scripts/reference/pybullet_speed.sh` installs PyBullet 3.2.7 and runs both).
    #[arg(long)]
    physics: bool,
    /// With --physics: a Python with `pybullet` installed, to run the peer side.
    #[arg(long, requires = "physics")]
    pybullet: Option<PathBuf>,
}

/// Runs `mmgrasp bench`.
pub fn run(args: BenchArgs) -> Result<()> {
    let BenchArgs {
        quick,
        physics,
        pybullet,
    } = args;
    if physics {
        return physics_bench(quick, pybullet);
    }
    println!("benchmarking the evaluator (peer figures: graspnetAPI 1.2.11 on a 2-core machine)");
    print!(
        "{}",
        crate::app::eval_bench::table(&crate::app::eval_bench::run_eval_bench(quick)?)
    );
    Ok(())
}

/// Repetitions of the physics schedule (the best is kept) and of the render.
const PHYSICS_REPEATS: usize = 5;
const RENDER_REPEATS: usize = 10;

fn physics_bench(quick: bool, pybullet: Option<PathBuf>) -> Result<()> {
    use mmgrasp_sim::speed::{render_mmgrasp_ms, run_rapier, speed_scene, SpeedResult};
    let library = mmgrasp_synth::objects::ObjectLibrary::generate(
        &mmgrasp_synth::objects::LibraryConfig::default(),
        0,
    );
    let scene = speed_scene(&library)?;
    let repeats = if quick { 1 } else { PHYSICS_REPEATS };
    let mut best: Option<SpeedResult> = None;
    for _ in 0..repeats {
        let r = run_rapier(&scene);
        if best.is_none_or(|b| r.steps_per_s > b.steps_per_s) {
            best = Some(r);
        }
    }
    let rapier = best.expect("at least one run");
    let render = render_mmgrasp_ms(&scene, &library, if quick { 2 } else { RENDER_REPEATS })?;
    println!(
        "scene: table, {} objects ({} convex pieces), gripper closing on and lifting a box, {} steps at {:.0} Hz; best of {repeats}",
        scene.objects.len(),
        scene.objects.iter().map(|o| o.parts.len()).sum::<usize>(),
        rapier.steps,
        1.0 / scene.dt_s
    );
    println!("| engine | steps/s | box lifted | render 640x480 (ms) |");
    println!("|---|---|---|---|");
    println!(
        "| mmgrasp (rapier, 4 solver iterations) | {:.0} | {:.3} m ({}) | {:.1} (RGB-D + labels, ray casting) |",
        rapier.steps_per_s,
        rapier.rise_m,
        if rapier.held { "held" } else { "dropped" },
        render
    );
    let Some(python) = pybullet else {
        println!("(PyBullet side not run: pass --pybullet PYTHON, or run scripts/reference/pybullet_speed.sh)");
        return Ok(());
    };
    let dir = tempfile::tempdir()?;
    // MMGRASP_PHYSICS_SCENE keeps the scene file (to rerun the PyBullet side alone).
    let path = std::env::var_os("MMGRASP_PHYSICS_SCENE")
        .map(PathBuf::from)
        .unwrap_or_else(|| dir.path().join("scene.json"));
    std::fs::write(&path, serde_json::to_vec(&scene)?)?;
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scripts/reference/pybullet_speed.py");
    let mut peers = Vec::new();
    // The anchor's setting (PyBullet's default 50 solver iterations), and rapier's 4.
    for iterations in [50, mmgrasp_sim::gripper::SOLVER_ITERATIONS] {
        let out = std::process::Command::new(&python)
            .arg(&script)
            .arg(&path)
            .arg(RENDER_REPEATS.to_string())
            .arg(iterations.to_string())
            .output()
            .with_context(|| format!("running {}", python.display()))?;
        if !out.status.success() {
            anyhow::bail!(
                "the PyBullet side failed: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        let peer: serde_json::Value = serde_json::from_slice(
            out.stdout
                .split(|&b| b == b'\n')
                .rfind(|l| l.starts_with(b"{"))
                .context("no JSON from the PyBullet side")?,
        )?;
        let f = |k: &str| peer[k].as_f64().unwrap_or(f64::NAN);
        println!(
            "| {} (DIRECT, {iterations} solver iterations) | {:.0} | {:.3} m ({}) | {:.1} (TinyRenderer, {} bodies in view) |",
            peer["engine"].as_str().unwrap_or("pybullet"),
            f("steps_per_s"),
            f("rise_m"),
            if peer["held"].as_bool() == Some(true) {
                "held"
            } else {
                "dropped"
            },
            f("render_ms"),
            peer["rendered_bodies"]
        );
        peers.push((f("steps_per_s"), f("render_ms")));
    }
    let (steps, render_peer) = peers[0];
    println!(
        "ratio mmgrasp / PyBullet (50 iterations): physics {:.2}x, render {:.2}x faster",
        rapier.steps_per_s / steps,
        render_peer / render
    );
    Ok(())
}
