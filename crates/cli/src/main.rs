//! The `mmgrasp` command line: a dispatcher over `commands/` (one module per command).

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

mod app;
mod commands;

use commands::{bench, data, demo, detect, eval, serve, sim, train};

#[derive(Parser)]
#[command(
    name = "mmgrasp",
    version,
    about = "Instruction-conditioned 6-DoF grasping, and the GraspNet-1Billion evaluator"
)]
struct Cli {
    /// Worker threads (default: all cores).
    #[arg(long, global = true)]
    threads: Option<usize>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Evaluate a graspnetAPI-style dump (dump/scene_%04d/<camera>/%04d.npy) with the official protocol.
    Eval(eval::EvalArgs),
    /// The synthetic benchmark: generate it, look at it.
    Data {
        #[command(subcommand)]
        command: data::DataCommand,
    },
    /// Run a detector (the network, the antipodal baseline or the label oracle) over a dataset's
    /// frames and write a graspnetAPI dump for `mmgrasp eval`.
    Detect(detect::DetectArgs),
    /// Predict grasps for a point cloud (PLY / PCD / NPY) or an RGB-D frame, optionally for an
    /// instruction: a GraspNet .npy, a JSON report (4x4 poses, quaternions, camera or base frame)
    /// and a picture.
    Predict(Box<mmgrasp::predict::PredictArgs>),
    /// Serve grasps over HTTP: POST /v1/grasps (a cloud or RGB-D + instruction), GET /health,
    /// GET /openapi.json, and the 3-D viewer at /.
    Serve(serve::ServeArgs),
    /// Instruction-driven grasping in the physics simulation (the seed paper's Table III): UR5,
    /// parallel-jaw gripper, 5-10 objects, three cameras; success = the target lifted and held 2 s
    /// without moving the others more than 2 cm.
    Sim(sim::SimArgs),
    /// Train on a dataset with labels: Stage 1 the geometric branch (default), Stage 2 (`--stage
    /// 2`) the semantic branch and its policy on the geometric branch's candidates.
    Train(Box<train::TrainArgs>),
    /// Measure the evaluator against the official tool's figures and print a table.
    Bench(bench::BenchArgs),
    /// Run the built-in example end to end: a synthetic table scene, the built-in model's grasps on
    /// every view, their AP by the official protocol, the best grasp printed and drawn to a PNG.
    Demo(demo::DemoArgs),
}

fn main() -> Result<()> {
    mmgrasp::allocator::keep_freed_memory();
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let ops = match &cli.command {
        Command::Train(a) if a.is_stage2() => mmgrasp::threads::TensorThreads::OnePerOp,
        _ => mmgrasp::threads::TensorThreads::PerOp,
    };
    mmgrasp::threads::pin_thread_counts(cli.threads, ops).context("setting up worker threads")?;
    match cli.command {
        Command::Eval(a) => eval::run(a),
        Command::Data { command } => data::run(command),
        Command::Detect(a) => detect::run(a),
        Command::Predict(a) => mmgrasp::predict::run(&a),
        Command::Serve(a) => serve::run(a),
        Command::Sim(a) => sim::run(a),
        Command::Train(a) => train::run(*a),
        Command::Bench(a) => bench::run(a),
        Command::Demo(a) => demo::run(a),
    }
}
