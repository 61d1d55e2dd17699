//! The `mmgrasp` command line.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use mmgrasp::data::Camera;
use mmgrasp::eval::boxes::BoxScene;
use mmgrasp::eval::{evaluate_dataset, EvalOptions, EvalRequest, Split};
use mmgrasp::scene_list::parse_scene_list;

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

#[derive(Clone, Copy, ValueEnum)]
enum CameraArg {
    Realsense,
    Kinect,
}

#[derive(Clone, Copy, ValueEnum)]
enum SplitArg {
    Seen,
    Similar,
    Novel,
    All,
}

#[derive(Clone, Copy, ValueEnum)]
enum MethodArg {
    Antipodal,
    Oracle,
    /// A trained network (give --model DIR).
    Net,
}

#[derive(Subcommand)]
enum DataCommand {
    /// Generate the synthetic benchmark in the GraspNet layout (resumable; same seed, same bytes).
    Generate {
        /// Output dataset root.
        #[arg(long)]
        out: PathBuf,
        /// Scenes (default: 0-189, i.e. 100 training + 30 / 30 / 30 test scenes).
        #[arg(long)]
        scenes: Option<String>,
        /// Camera views per scene.
        #[arg(long)]
        views: Option<usize>,
        /// Master seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Do shard i of n (i/n), for spreading over machines.
        #[arg(long, default_value = "0/1")]
        shard: String,
        /// A small benchmark for tests: 8 scenes, 4 views, one object per category, sparse labels.
        #[arg(long)]
        quick: bool,
        /// Add every .obj / .ply / .stl below this folder as an Unknown object
        /// (e.g. the meshes `bash scripts/fetch-random-urdfs.sh` unpacks).
        #[arg(long)]
        extra_unknown: Option<PathBuf>,
    },
    /// Draw a frame: RGB, depth, segmentation and the cloud with the best labelled grasps.
    Show {
        /// Dataset root.
        root: PathBuf,
        /// Scene id.
        #[arg(long)]
        scene: u32,
        /// Frame index.
        #[arg(long, default_value_t = 0)]
        frame: usize,
        /// Output PNG.
        #[arg(long, default_value = "frame.png")]
        out: PathBuf,
    },
}

#[derive(Subcommand)]
enum Command {
    /// Evaluate a graspnetAPI-style dump (dump/scene_%04d/<camera>/%04d.npy) with the official protocol.
    Eval {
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
    },
    /// The synthetic benchmark: generate it, look at it.
    Data {
        #[command(subcommand)]
        command: DataCommand,
    },
    /// Run a classical detector over a dataset and write a graspnetAPI dump.
    Detect {
        /// Dataset root in the GraspNet layout.
        #[arg(long)]
        root: PathBuf,
        /// Dump folder to write.
        #[arg(long)]
        dump: PathBuf,
        /// antipodal (the baseline on the observed cloud) or oracle (the ground-truth labels).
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
        /// With --method net: the training output folder (config.json, model.safetensors).
        #[arg(long)]
        model: Option<PathBuf>,
    },
    /// Predict grasps for a point cloud (PLY, camera frame, metres) with a trained geometric branch.
    Predict {
        /// The cloud: PLY vertices in the camera frame (OpenCV axes), m.
        #[arg(long)]
        cloud: PathBuf,
        /// Training output folder with config.json and model.safetensors.
        #[arg(long, default_value = "models/geometric")]
        model: PathBuf,
        /// Write the ranked grasps here as a GraspNet (N, 17) .npy.
        #[arg(long, default_value = "grasps.npy")]
        out: PathBuf,
        /// Points sampled from the cloud (default: as many as the model was trained with).
        #[arg(long)]
        points: Option<usize>,
    },
    /// Train the geometric branch (Stage 1) on a dataset with labels.
    Train {
        /// Training configuration (JSON, see `mmgrasp train --print-default`).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Print the default configuration and exit.
        #[arg(long)]
        print_default: bool,
        /// Output folder (checkpoints, metrics, config).
        #[arg(long, default_value = "runs/default")]
        out: PathBuf,
        /// Continue from the newest checkpoint in --out.
        #[arg(long)]
        resume: bool,
    },
    /// Measure the evaluator against the official tool's figures and print a table.
    Bench {
        /// Fewer repetitions (for a smoke run).
        #[arg(long)]
        quick: bool,
    },
    /// Run the built-in example end to end (until the network lands: the evaluator on a box scene).
    Demo {
        /// Output folder.
        #[arg(long, default_value = "mmgrasp-demo")]
        out: PathBuf,
        /// Camera views of the example scene.
        #[arg(long, default_value_t = 8)]
        frames: usize,
        /// Seed of every random choice.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
}

fn main() -> Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    if let Some(n) = cli.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .context("setting up worker threads")?;
    }
    match cli.command {
        Command::Eval {
            root,
            dump,
            camera,
            split,
            scenes,
            json,
            cache,
            no_cache,
            deterministic,
        } => {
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
            let cache_dir =
                (!no_cache).then(|| cache.unwrap_or_else(|| dump.join(".mmgrasp-cache")));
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
            };
            run_eval(&req, json.as_deref())
        }
        Command::Data { command } => run_data(command),
        Command::Train {
            config,
            print_default,
            out,
            resume,
        } => run_train(config, print_default, &out, resume),
        Command::Predict {
            cloud,
            model,
            out,
            points,
        } => run_predict(&cloud, &model, &out, points),
        Command::Detect {
            root,
            dump,
            method,
            camera,
            scenes,
            seed,
            model,
        } => {
            let scenes = parse_scene_list(&scenes).map_err(anyhow::Error::msg)?;
            let detector = match method {
                MethodArg::Antipodal => mmgrasp::detect::Detector::Antipodal,
                MethodArg::Oracle => mmgrasp::detect::Detector::Oracle,
                MethodArg::Net => {
                    mmgrasp::detect::Detector::Net(model.context("--method net needs --model DIR")?)
                }
            };
            let start = std::time::Instant::now();
            let n = mmgrasp::detect::run_detector(
                &root,
                &dump,
                camera.into(),
                &scenes,
                detector,
                seed,
            )?;
            println!(
                "wrote {n} frames of predictions to {} in {:.1} s",
                dump.display(),
                start.elapsed().as_secs_f64()
            );
            Ok(())
        }
        Command::Bench { quick } => {
            println!(
                "benchmarking the evaluator (peer figures: graspnetAPI 1.2.11 on a 2-core machine)"
            );
            print!(
                "{}",
                mmgrasp::bench::table(&mmgrasp::bench::run_eval_bench(quick)?)
            );
            Ok(())
        }
        Command::Demo { out, frames, seed } => {
            if frames == 0 {
                bail!("--frames must be at least 1");
            }
            println!(
                "writing the built-in example ({frames} frames, seed {seed}) to {}",
                out.display()
            );
            let ex = BoxScene::demo(frames, seed).write(&out)?;
            let req = EvalRequest {
                root: ex.root.clone(),
                dump: ex.dump.clone(),
                camera: ex.camera,
                scenes: vec![ex.scene],
                options: EvalOptions::default(),
                cache_dir: None,
                progress: true,
            };
            run_eval(&req, Some(&out.join("eval.json")))
        }
    }
}

impl From<CameraArg> for Camera {
    fn from(c: CameraArg) -> Self {
        match c {
            CameraArg::Realsense => Camera::Realsense,
            CameraArg::Kinect => Camera::Kinect,
        }
    }
}

fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let (i, n) = s
        .split_once('/')
        .with_context(|| format!("--shard must look like i/n, found {s:?}"))?;
    let (i, n): (usize, usize) = (i.trim().parse()?, n.trim().parse()?);
    if n == 0 || i >= n {
        bail!("--shard {s}: need 0 <= i < n");
    }
    Ok((i, n))
}

/// Every .obj / .ply / .stl file below `dir`.
fn mesh_files(dir: &std::path::Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).with_context(|| format!("reading {}", d.display()))? {
            let p = e?.path();
            if p.is_dir() {
                stack.push(p);
            } else if matches!(
                p.extension()
                    .and_then(|e| e.to_str())
                    .map(str::to_ascii_lowercase)
                    .as_deref(),
                Some("obj" | "ply" | "stl")
            ) {
                out.push(p);
            }
        }
    }
    out.sort();
    Ok(out)
}

fn run_predict(
    cloud: &std::path::Path,
    model: &std::path::Path,
    out: &std::path::Path,
    points: Option<usize>,
) -> Result<()> {
    use rand::seq::SliceRandom;
    let mut pts = mmgrasp::data::mesh::read_ply(cloud)?.vertices;
    if pts.is_empty() {
        bail!("{}: the cloud has no points", cloud.display());
    }
    if let Some(i) = pts
        .iter()
        .position(|p| !p.coords.iter().all(|c| c.is_finite()))
    {
        bail!("{}: point {i} is not finite", cloud.display());
    }
    let cfg_path = model.join("config.json");
    let cfg: mmgrasp::net::train::TrainConfig = serde_json::from_slice(
        &std::fs::read(&cfg_path).with_context(|| format!("reading {}", cfg_path.display()))?,
    )
    .with_context(|| format!("{}: not a training configuration", cfg_path.display()))?;
    pts.shuffle(&mut <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0));
    pts.truncate(points.unwrap_or(cfg.points));
    let device = candle_core::Device::Cpu;
    let net =
        mmgrasp::net::train::load_model(&model.join("model.safetensors"), &cfg.model, &device)?;
    let start = std::time::Instant::now();
    let mut grasps = mmgrasp::net::train::predict(&net, &pts, &device)?;
    grasps.sort_by_score();
    println!(
        "{} grasps from {} points in {:.0} ms (camera frame, m)",
        grasps.len(),
        pts.len(),
        start.elapsed().as_secs_f64() * 1e3
    );
    for (i, g) in grasps.grasps.iter().take(5).enumerate() {
        let t = g.translation;
        println!("#{i}: score {:.3}  width {:.3} m  depth {:.2} m  at ({:.3}, {:.3}, {:.3})  approach {:?}", g.score, g.width, g.depth, t.x, t.y, t.z, g.approach().as_slice());
    }
    grasps.write_npy(out)?;
    println!("wrote {}", out.display());
    Ok(())
}

fn run_train(
    config: Option<PathBuf>,
    print_default: bool,
    out: &std::path::Path,
    resume: bool,
) -> Result<()> {
    use mmgrasp::net::train::{train, TrainConfig};
    let default = TrainConfig {
        model: mmgrasp::net::model::GeometricConfig::default(),
        loss: mmgrasp::net::loss::LossWeights::default(),
        data: PathBuf::from("bench"),
        scenes: (0..100).collect(),
        epochs: 3,
        lr: 1e-3,
        decay_every: 80,
        points: 4096,
        augment: true,
        seed: 0,
    };
    if print_default {
        println!("{}", serde_json::to_string_pretty(&default)?);
        return Ok(());
    }
    let cfg = match config {
        Some(p) => serde_json::from_slice(
            &std::fs::read(&p).with_context(|| format!("reading {}", p.display()))?,
        )
        .with_context(|| format!("{}: not a training configuration", p.display()))?,
        None => default,
    };
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "epoch {msg} [{bar:40}] {pos}/{len} frames (eta {eta})",
        )?
        .progress_chars("=> "),
    );
    let logs = train(&cfg, out, resume, &|epoch, step, steps| {
        bar.set_length(steps as u64);
        bar.set_message(format!("{epoch}"));
        bar.set_position(step as u64);
    })?;
    bar.finish_and_clear();
    for l in &logs {
        println!(
            "epoch {:3}  lr {:.0e}  loss {:.4}  ({:.0} s)",
            l.epoch, l.lr, l.loss.total, l.seconds
        );
    }
    println!(
        "model written to {}",
        out.join("model.safetensors").display()
    );
    Ok(())
}

fn run_data(command: DataCommand) -> Result<()> {
    use mmgrasp::synth::generate::{generate, GenerateConfig};
    match command {
        DataCommand::Generate {
            out,
            scenes,
            views,
            seed,
            shard,
            quick,
            extra_unknown,
        } => {
            let mut cfg = if quick {
                GenerateConfig::quick(out.clone(), seed)
            } else {
                GenerateConfig::benchmark(out.clone(), seed)
            };
            if let Some(s) = scenes {
                cfg.scenes = parse_scene_list(&s).map_err(anyhow::Error::msg)?;
            }
            if let Some(v) = views {
                if v == 0 {
                    bail!("--views must be at least 1");
                }
                cfg.views = v;
            }
            cfg.shard = parse_shard(&shard)?;
            if let Some(dir) = extra_unknown {
                cfg.extra_meshes = mesh_files(&dir)?;
                println!(
                    "adding {} meshes from {} as Unknown objects",
                    cfg.extra_meshes.len(),
                    dir.display()
                );
            }
            let r = generate(&cfg)?;
            println!(
                "{}: {} objects labelled in {:.1} s ({:.1} s each), {} scenes written in {:.1} s ({:.1} s each), {} already complete",
                out.display(),
                r.objects_labelled,
                r.object_seconds,
                r.object_seconds / r.objects_labelled.max(1) as f64,
                r.scenes_written,
                r.scene_seconds,
                r.scene_seconds / r.scenes_written.max(1) as f64,
                r.scenes_skipped
            );
            Ok(())
        }
        DataCommand::Show {
            root,
            scene,
            frame,
            out,
        } => {
            mmgrasp::show::show_frame(&root, scene, frame, &out)?;
            println!("wrote {}", out.display());
            Ok(())
        }
    }
}

fn run_eval(req: &EvalRequest, json: Option<&std::path::Path>) -> Result<()> {
    let start = std::time::Instant::now();
    let result = evaluate_dataset(req)?;
    println!(
        "camera {}, evaluated in {:.2} s",
        req.camera,
        start.elapsed().as_secs_f64()
    );
    print!("{}", result.table());
    if let Some(path) = json {
        std::fs::write(path, serde_json::to_vec_pretty(&result)?)
            .with_context(|| format!("writing {}", path.display()))?;
        println!("results written to {}", path.display());
    }
    Ok(())
}
