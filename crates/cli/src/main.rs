//! The `mmgrasp` command line.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use mmgrasp::data::Camera;
use mmgrasp::eval::{evaluate_dataset, EvalOptions, EvalRequest, GraspLog, Judged, Split};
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
    /// The geometric branch (--model DIR; default: the built-in one).
    Net,
}

/// `mmgrasp sim --protocol`.
#[derive(Clone, Copy, ValueEnum)]
enum ProtocolArg {
    /// Up to 8 attempts, each wrong object lifted is removed (the seed paper's).
    Seed,
    /// One attempt, nothing removed.
    Strict,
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
        /// Reuse object labels made before from this folder (and keep new ones there): labelling
        /// is most of the time; `data/label-cache` in the repository holds the default
        /// benchmark's.
        #[arg(long)]
        label_cache: Option<PathBuf>,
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
        /// Write every grasp the protocol judged (after NMS and top-K) to this JSON-lines file: scene,
        /// frame, object id, the 17 columns as judged, score (smallest friction coefficient that
        /// holds, -1 for none), collision, empty.
        #[arg(long, value_name = "FILE")]
        grasps: Option<PathBuf>,
        /// With --grasps: judge every grasp of the dump on its own (no NMS, no top-K) and log them
        /// all with their row in the file; no AP is computed.
        #[arg(long, requires = "grasps")]
        each_grasp: bool,
    },
    /// The synthetic benchmark: generate it, look at it.
    Data {
        #[command(subcommand)]
        command: DataCommand,
    },
    /// Run a detector (the network, the antipodal baseline or the label oracle) over a dataset's
    /// frames and write a graspnetAPI dump for `mmgrasp eval`.
    Detect {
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
    },
    /// Predict grasps for a point cloud (PLY / PCD / NPY) or an RGB-D frame, optionally for an
    /// instruction: a GraspNet .npy, a JSON report (4x4 poses, quaternions, camera or base frame)
    /// and a picture.
    Predict(Box<mmgrasp::predict::PredictArgs>),
    /// Serve grasps over HTTP: POST /v1/grasps (a cloud or RGB-D + instruction), GET /health,
    /// GET /openapi.json, and the 3-D viewer at /.
    Serve {
        /// Address to listen on (0.0.0.0:8080 to accept other machines).
        #[arg(long, default_value = "127.0.0.1:8080")]
        addr: std::net::SocketAddr,
        /// Largest request body, MiB.
        #[arg(long, default_value_t = 64)]
        max_body_mib: usize,
        /// Inferences at once.
        #[arg(long, default_value_t = 2)]
        max_concurrent: usize,
        /// Longest wait for a free inference slot before 503, s.
        #[arg(long, default_value_t = 30.0)]
        queue_timeout_s: f64,
        /// A training output folder (default: the built-in model).
        #[arg(long)]
        model: Option<PathBuf>,
        /// A `mmgrasp train --stage 2` output folder for instructions (default: the built-in one).
        #[arg(long, alias = "policy")]
        semantic: Option<PathBuf>,
    },
    /// Instruction-driven grasping in the physics simulation (the seed paper's Table III): UR5,
    /// parallel-jaw gripper, 5-10 objects, three cameras; success = the target lifted and held 2 s
    /// without moving the others more than 2 cm.
    Sim {
        /// Trials (seeds SEED .. SEED + TRIALS).
        #[arg(long, default_value_t = 100)]
        trials: u64,
        /// First trial's seed (scene, instruction, sensor noise).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// mmgrasp (the whole pipeline), classical (antipodal detector + keyword target pick),
        /// random (antipodal, instruction-blind) or oracle (ground-truth target and labels).
        #[arg(long, value_enum, default_value = "mmgrasp")]
        policy: mmgrasp::simulate::PolicyKind,
        /// Per-trial JSON and summary.json go here.
        #[arg(long, default_value = "runs/sim")]
        out: PathBuf,
        /// Write PNG frames (front camera, the tried grasp drawn) of the first --record-trials
        /// trials here.
        #[arg(long)]
        record: Option<PathBuf>,
        #[arg(long, default_value_t = 5)]
        record_trials: u64,
        /// With --policy oracle: write the network's K candidates and the expert's choice per
        /// decision (demonstrations.jsonl and the frames) here.
        #[arg(long)]
        demonstrations: Option<PathBuf>,
        /// Geometric branch (training output folder; default built in).
        #[arg(long)]
        model: Option<PathBuf>,
        /// A `mmgrasp train --stage 2` output folder (default: the built-in one).
        #[arg(long)]
        semantic: Option<PathBuf>,
        /// seed: the paper's (up to 8 attempts, wrong objects removed; its first actions give the
        /// strict figures too); strict: one attempt, nothing removed.
        #[arg(long, value_enum, default_value = "seed")]
        protocol: ProtocolArg,
    },
    /// Train on a dataset with labels: Stage 1 the geometric branch (default), Stage 2 (`--stage
    /// 2`) the semantic branch and its policy on the geometric branch's candidates.
    Train {
        /// Training configuration (JSON, see `mmgrasp train --print-default`).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Print the default configuration (with --paper: the paper-sized one) and exit.
        #[arg(long)]
        print_default: bool,
        /// Without --config: the seed paper's sizes (20,000 points; for a GPU, build with
        /// `--features cuda`).
        #[arg(long)]
        paper: bool,
        /// Remove or change one part (the paper's ablations): no-shared-attention, no-scene-aware,
        /// no-manifold, lambda=HYP,SPH.
        #[arg(long)]
        ablation: Option<mmgrasp::net::train::Ablation>,
        /// Override the dataset root.
        #[arg(long)]
        data: Option<PathBuf>,
        /// Override the training scenes, e.g. 0-49.
        #[arg(long)]
        scenes: Option<String>,
        /// Override the epochs.
        #[arg(long)]
        epochs: Option<usize>,
        /// Override the seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Output folder (checkpoints, metrics, config).
        #[arg(long, default_value = "runs/default")]
        out: PathBuf,
        /// Continue from the checkpoint in --out, exactly where it stopped.
        #[arg(long)]
        resume: bool,
        /// Stage 1: write a checkpoint and stop after this many minutes (resume later with --resume).
        #[arg(long)]
        max_minutes: Option<f64>,
        /// Stage 1: override the supervision (quality: the first design; graspness: GSNet's).
        #[arg(long)]
        supervision: Option<mmgrasp::net::loss::Supervision>,
        /// Stage 1: validate every this many steps (0: only at epoch ends).
        #[arg(long)]
        validate_every: Option<usize>,
        /// Stage 1: validation scenes (default 95-99; never trained on), e.g. 7 or 90-94.
        #[arg(long, conflicts_with = "no_validation")]
        validation_scenes: Option<String>,
        /// Stage 1: no validation during training.
        #[arg(long)]
        no_validation: bool,
        /// Stage 1: decay of the parameter average that is validated and kept as best.safetensors
        /// (default 0.999; 0: validate the raw parameters). May change on --resume.
        #[arg(long)]
        average_decay: Option<f64>,
        /// 1: the geometric branch; 2: the semantic branch and policy on top of the built-in
        /// geometric branch (needs `bash scripts/setup.sh`; --scenes are its training scenes,
        /// default 0-99; it tests on 100-189).
        #[arg(long, default_value_t = 1)]
        stage: u8,
        /// Stage 2: the held-out scenes it reports grounding on.
        #[arg(long, default_value = "100-189")]
        test_scenes: String,
        /// Stage 2: the image size the encoder sees, WIDTHxHEIGHT (multiples of 32).
        #[arg(long, default_value = "384x224")]
        image_size: String,
        /// Stage 2: without the grounding head (the policy of eq. 8 alone), an ablation.
        #[arg(long)]
        no_grounding_head: bool,
        /// Stage 2: the geometric branch (a Stage-1 output folder) whose candidates the policy
        /// learns to choose from (default: the built-in one); use the pair together afterwards.
        #[arg(long)]
        model: Option<PathBuf>,
    },
    /// Measure the evaluator against the official tool's figures and print a table.
    Bench {
        /// Fewer repetitions (for a smoke run).
        #[arg(long)]
        quick: bool,
    },
    /// Run the built-in example end to end: a synthetic table scene, the built-in model's grasps on
    /// every view, their AP by the official protocol, the best grasp printed and drawn to a PNG.
    Demo {
        /// Output folder.
        #[arg(long, default_value = "mmgrasp-demo")]
        out: PathBuf,
        /// Camera views of the example scene.
        #[arg(long, default_value_t = 4)]
        frames: usize,
        /// A training output folder to use instead of the built-in model.
        #[arg(long)]
        model: Option<PathBuf>,
        /// Seed of every random choice.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// The instruction for view 0 (default: one generated for an object of the scene).
        #[arg(long)]
        text: Option<String>,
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
            grasps,
            each_grasp,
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
        Command::Data { command } => run_data(command),
        Command::Train {
            config,
            print_default,
            paper,
            ablation,
            data,
            scenes,
            epochs,
            seed,
            out,
            resume,
            max_minutes,
            supervision,
            validate_every,
            validation_scenes,
            no_validation,
            average_decay,
            stage,
            test_scenes,
            image_size,
            no_grounding_head,
            model,
        } => {
            if stage == 2 {
                let scenes = match scenes {
                    Some(s) => parse_scene_list(&s).map_err(anyhow::Error::msg)?,
                    None => (0..100).collect(),
                };
                return mmgrasp::stage2::run_stage2(&mmgrasp::stage2::Stage2Run {
                    data: data.unwrap_or_else(|| PathBuf::from("bench")),
                    out,
                    train_scenes: scenes,
                    test_scenes: parse_scene_list(&test_scenes).map_err(anyhow::Error::msg)?,
                    train_stride: 4,
                    test_stride: 8,
                    epochs: epochs.unwrap_or(12),
                    seed: seed.unwrap_or(0),
                    image_size: parse_image_size(&image_size)?,
                    resume,
                    grounding_head: !no_grounding_head,
                    geometric: model,
                });
            }
            if stage != 1 {
                bail!("--stage is 1 or 2, not {stage}");
            }
            if model.is_some() {
                bail!("--model is for --stage 2 (the geometric branch its policy chooses from); Stage 1 starts afresh or continues with --resume");
            }
            let overrides = TrainOverrides {
                ablation,
                data,
                scenes: scenes
                    .map(|s| parse_scene_list(&s).map_err(anyhow::Error::msg))
                    .transpose()?,
                epochs,
                seed,
                supervision,
                validate_every,
                validation_scenes: validation_scenes
                    .map(|s| parse_scene_list(&s).map_err(anyhow::Error::msg))
                    .transpose()?,
                no_validation,
                average_decay,
            };
            run_train(
                config,
                print_default,
                paper,
                &overrides,
                &out,
                resume,
                max_minutes,
            )
        }
        Command::Sim {
            trials,
            seed,
            policy,
            out,
            record,
            record_trials,
            demonstrations,
            model,
            semantic,
            protocol,
        } => {
            if demonstrations.is_some() && policy != mmgrasp::simulate::PolicyKind::Oracle {
                bail!("--demonstrations records the oracle's choices: use it with --policy oracle");
            }
            let summary = mmgrasp::simulate::run(&mmgrasp::simulate::SimRequest {
                trials,
                seed,
                policy,
                out: out.clone(),
                record,
                record_trials,
                demonstrations,
                model,
                semantic,
                protocol: match protocol {
                    ProtocolArg::Seed => mmgrasp::sim::episode::Protocol::Seed,
                    ProtocolArg::Strict => mmgrasp::sim::episode::Protocol::Strict,
                },
            })?;
            mmgrasp::simulate::print_summary(&summary);
            println!("wrote {}", out.join("summary.json").display());
            Ok(())
        }
        Command::Serve {
            addr,
            max_body_mib,
            max_concurrent,
            queue_timeout_s,
            model,
            semantic,
        } => {
            if !(queue_timeout_s.is_finite() && queue_timeout_s > 0.0) {
                bail!("--queue-timeout-s must be a positive number of seconds");
            }
            let predictor = mmgrasp::service::Predictor::load(model, semantic)?;
            mmgrasp::serve::serve(
                predictor,
                mmgrasp::serve::ServerConfig {
                    addr,
                    max_body_bytes: max_body_mib << 20,
                    max_concurrent,
                    queue_timeout: std::time::Duration::from_secs_f64(queue_timeout_s),
                },
            )
        }
        Command::Predict(args) => mmgrasp::predict::run(&args),
        Command::Detect {
            root,
            dump,
            method,
            camera,
            scenes,
            seed,
            model,
            no_collision_filter,
        } => {
            let scenes = parse_scene_list(&scenes).map_err(anyhow::Error::msg)?;
            let detector = match method {
                MethodArg::Antipodal => mmgrasp::detect::Detector::Antipodal,
                MethodArg::Oracle => mmgrasp::detect::Detector::Oracle,
                MethodArg::Net => mmgrasp::detect::Detector::Net {
                    model,
                    collision_filter: !no_collision_filter,
                },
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
        Command::Demo {
            out,
            frames,
            seed,
            model,
            text,
        } => {
            run_demo(&out, frames, seed, model.clone())?;
            run_instructed_demo(&out, seed, model, text)
        }
    }
}

/// The demo's scene: a Seen test scene of the synthetic benchmark's layout.
const DEMO_SCENE: u32 = 100;
/// Label points per object in the demo's dataset (the demo evaluates, it does not train).
const DEMO_LABEL_POINTS: usize = 8;
/// Predicted grasps drawn in the demo's picture.
const DEMO_DRAWN: usize = 10;

fn run_demo(out: &std::path::Path, frames: usize, seed: u64, model: Option<PathBuf>) -> Result<()> {
    use mmgrasp::synth::generate::{generate, GenerateConfig};
    if frames == 0 {
        bail!("--frames must be at least 1");
    }
    let root = out.join("dataset");
    let dump = out.join("dump");
    println!(
        "building the example scene ({frames} views, seed {seed}) in {}",
        root.display()
    );
    let mut gen = GenerateConfig::tiny(
        root.clone(),
        vec![DEMO_SCENE],
        frames,
        DEMO_LABEL_POINTS,
        seed,
    );
    gen.progress = true;
    // The benchmark's own object library (the one the built-in models were trained on).
    gen.library = mmgrasp::synth::objects::LibraryConfig::default();
    generate(&gen)?;
    let start = std::time::Instant::now();
    let n = mmgrasp::detect::run_detector(
        &root,
        &dump,
        Camera::Realsense,
        &[DEMO_SCENE],
        mmgrasp::detect::Detector::Net {
            model,
            collision_filter: true,
        },
        seed,
    )?;
    println!(
        "predicted grasps for {n} views in {:.2} s",
        start.elapsed().as_secs_f64()
    );
    let req = EvalRequest {
        root: root.clone(),
        dump: dump.clone(),
        camera: Camera::Realsense,
        scenes: vec![DEMO_SCENE],
        options: EvalOptions::default(),
        cache_dir: None,
        progress: true,
        grasp_log: None,
    };
    run_eval(&req, Some(&out.join("eval.json")))?;
    let first = mmgrasp::data::layout::dump_path(&dump, DEMO_SCENE, Camera::Realsense, 0);
    let mut grasps = mmgrasp::geometry::GraspGroup::read_npy(&first)?;
    grasps.sort_by_score();
    let Some(best) = grasps.grasps.first() else {
        bail!("the model found no grasp in view 0");
    };
    let q = mmgrasp::geometry::UnitQuaternion::from_matrix(&best.rotation);
    println!(
        "best grasp of view 0 (camera frame, m): at ({:.3}, {:.3}, {:.3}), quaternion (x, y, z, w) = ({:.3}, {:.3}, {:.3}, {:.3}), width {:.3} m, depth {:.2} m, score {:.3}",
        best.translation.x, best.translation.y, best.translation.z, q.i, q.j, q.k, q.w, best.width, best.depth, best.score
    );
    let overlay: Vec<_> = grasps
        .grasps
        .iter()
        .take(DEMO_DRAWN)
        .enumerate()
        .map(|(i, g)| (*g, if i == 0 { [255, 230, 0] } else { [0, 200, 255] }))
        .collect();
    let png = out.join("demo.png");
    mmgrasp::show::draw_frame(&root, DEMO_SCENE, 0, &overlay, &png)?;
    println!(
        "drew the best grasp (yellow) and the next {} (blue) to {}",
        DEMO_DRAWN - 1,
        png.display()
    );
    Ok(())
}

/// The demo's second half: an instruction on view 0, grounded by the semantic branch among the
/// geometric branch's candidates, checked against the scene's labels and drawn.
fn run_instructed_demo(
    out: &std::path::Path,
    seed: u64,
    model: Option<PathBuf>,
    text: Option<String>,
) -> Result<()> {
    use mmgrasp::semantic::samples::{frame_facts, label_object_at, read_library};
    use mmgrasp::synth::instructions::{instructions_for, InstructionKind, Phrasing};
    let root = out.join("dataset");
    let ds = mmgrasp::data::GraspNetRoot::new(&root);
    let cam = Camera::Realsense;
    let facts = frame_facts(&ds, &read_library(&root)?, cam, DEMO_SCENE, 0)?;
    let k = ds.intrinsics(DEMO_SCENE, cam)?;
    let file = |kind: &str| ds.frame_file(DEMO_SCENE, cam, kind, 0, "png");
    let depth = mmgrasp::data::image::read_depth(&file("depth"))?;
    let rgb = mmgrasp::data::image::read_rgb(&file("rgb"))?;
    let label = mmgrasp::data::image::read_label(&file("label"))?;
    let cloud: Vec<_> = mmgrasp::data::camera::depth_to_cloud(
        &depth,
        &k,
        mmgrasp::data::camera::GRASPNET_FACTOR_DEPTH,
    )
    .into_iter()
    .map(|(_, p)| p)
    .collect();
    let grounder = mmgrasp::instructed::load_grounder(model.as_deref(), None)?;
    let start = std::time::Instant::now();
    let prepared = grounder.prepare(&cloud, &rgb, &k)?;
    // The built-in instruction names an object the geometric branch proposes grasps on, so that the
    // choice is the semantic branch's to make: by class when one fits, else by affordance, else any.
    let (instruction, targets) = match text {
        Some(t) => (t, None),
        None => {
            let proposed: Vec<u32> = prepared
                .grasps
                .grasps
                .iter()
                .filter_map(|g| label_object_at(&label, &k, &g.translation))
                .collect();
            let generated = instructions_for(&facts, Phrasing::Seen, seed);
            let reachable = |i: &&mmgrasp::synth::instructions::Instruction| {
                i.satisfied_by.iter().any(|o| proposed.contains(o))
            };
            let of_kind = |kind| generated.iter().filter(reachable).find(|i| i.kind == kind);
            let i = of_kind(InstructionKind::Class)
                .or_else(|| of_kind(InstructionKind::Affordance))
                .or_else(|| generated.iter().find(reachable))
                .or(generated.first())
                .context("the demo scene has no object to name")?;
            (i.text.clone(), Some(i.satisfied_by.clone()))
        }
    };
    println!("instruction for view 0: {instruction:?}");
    let g = grounder.rank(&prepared, &instruction)?;
    println!(
        "grounded among {} candidates in {:.0} ms",
        g.ranked.len(),
        start.elapsed().as_secs_f64() * 1e3
    );
    mmgrasp::instructed::print_grounded(&g, &instruction);
    if let (Some(best), Some(targets)) = (g.chosen(), targets) {
        let on = label_object_at(&label, &k, &best.grasp.translation);
        let verdict = if on.is_some_and(|o| targets.contains(&o)) {
            "on a correct target"
        } else {
            "NOT on a correct target"
        };
        println!(
            "by the scene's labels the chosen grasp is {verdict} (it lies on {}; correct: {targets:?})",
            on.map_or("no object".into(), |o| format!("object {o}"))
        );
    }
    let png = out.join("demo_instruction.png");
    mmgrasp::instructed::draw_grounded(&g, &rgb, &k, &png)?;
    mmgrasp::instructed::write_ranked(&g, &out.join("demo_instruction.npy"))?;
    println!(
        "drew the grounded object (green box), the chosen grasp (yellow) and the next candidates (blue) to {}",
        png.display()
    );
    Ok(())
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

/// Command-line changes to a training configuration.
struct TrainOverrides {
    ablation: Option<mmgrasp::net::train::Ablation>,
    data: Option<PathBuf>,
    scenes: Option<Vec<u32>>,
    epochs: Option<usize>,
    seed: Option<u64>,
    supervision: Option<mmgrasp::net::loss::Supervision>,
    validate_every: Option<usize>,
    validation_scenes: Option<Vec<u32>>,
    no_validation: bool,
    average_decay: Option<f64>,
}

impl TrainOverrides {
    fn apply(&self, cfg: &mut mmgrasp::net::train::TrainConfig) {
        if let Some(a) = self.ablation {
            a.apply(cfg);
        }
        if let Some(d) = &self.data {
            cfg.data = d.clone();
        }
        if let Some(s) = &self.scenes {
            cfg.scenes = s.clone();
        }
        if let Some(e) = self.epochs {
            cfg.epochs = e;
        }
        if let Some(s) = self.seed {
            cfg.seed = s;
        }
        if let Some(s) = self.supervision {
            cfg.supervision = s;
        }
        if self.no_validation {
            cfg.validation = None;
        }
        if let Some(d) = self.average_decay {
            cfg.average_decay = (d > 0.0).then_some(d);
        }
        if let (Some(s), Some(v)) = (&self.validation_scenes, cfg.validation.as_mut()) {
            v.scenes = s.clone();
        }
        if let (Some(n), Some(v)) = (self.validate_every, cfg.validation.as_mut()) {
            v.every = n;
        }
        // Validation scenes are never trained on.
        if let Some(v) = cfg.validation.as_mut() {
            let held_out = &v.scenes;
            cfg.scenes.retain(|s| !held_out.contains(s));
        }
    }
}

/// `WIDTHxHEIGHT`, both positive multiples of 32.
fn parse_image_size(s: &str) -> Result<(usize, usize)> {
    let parsed = s.split_once('x').and_then(|(w, h)| {
        Some((
            w.trim().parse::<usize>().ok()?,
            h.trim().parse::<usize>().ok()?,
        ))
    });
    match parsed {
        Some((w, h)) if w >= 32 && h >= 32 && w % 32 == 0 && h % 32 == 0 => Ok((w, h)),
        _ => bail!("--image-size {s:?}: expected WIDTHxHEIGHT, multiples of 32 (e.g. 768x448)"),
    }
}

fn run_train(
    config: Option<PathBuf>,
    print_default: bool,
    paper: bool,
    overrides: &TrainOverrides,
    out: &std::path::Path,
    resume: bool,
    max_minutes: Option<f64>,
) -> Result<()> {
    use mmgrasp::net::train::{train, TrainConfig};
    let default = if paper {
        TrainConfig::paper(PathBuf::from("bench"))
    } else {
        TrainConfig::default_cpu(PathBuf::from("bench"))
    };
    if print_default {
        let mut cfg = default;
        overrides.apply(&mut cfg);
        println!("{}", serde_json::to_string_pretty(&cfg)?);
        return Ok(());
    }
    // Resuming without --config continues the run's own configuration (not today's default).
    let config = config.or_else(|| {
        let own = out.join("config.json");
        (resume && own.exists()).then_some(own)
    });
    let mut cfg: TrainConfig = match config {
        Some(p) => serde_json::from_slice(
            &std::fs::read(&p).with_context(|| format!("reading {}", p.display()))?,
        )
        .with_context(|| format!("{}: not a training configuration", p.display()))?,
        None => default,
    };
    overrides.apply(&mut cfg);
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "epoch {msg} [{bar:40}] {pos}/{len} frames (eta {eta})",
        )?
        .progress_chars("=> "),
    );
    let started = std::time::Instant::now();
    let deadline = max_minutes.map(|m| started + std::time::Duration::from_secs_f64(m * 60.0));
    let last_drawn = std::cell::Cell::new(None::<f64>);
    let on_step = |p: &mmgrasp::net::train::Progress| {
        bar.set_length(p.steps as u64);
        bar.set_message(format!(
            "{}{}",
            p.epoch,
            p.validation_ap
                .map_or(String::new(), |ap| format!(" (validation AP {ap:.2})"))
        ));
        bar.set_position(p.step as u64);
        // Without a terminal the bar is hidden: a line every tenth of an epoch instead.
        if bar.is_hidden() && (p.step * 10 / p.steps.max(1) != (p.step - 1) * 10 / p.steps.max(1)) {
            eprintln!(
                "epoch {}: {}/{} frames, {:.0} s in this run{}",
                p.epoch,
                p.step,
                p.steps,
                p.seconds,
                p.validation_ap
                    .map_or(String::new(), |ap| format!(", validation AP {ap:.2}"))
            );
        }
        // Redraw the learning curves after each validation, so a long run can be watched.
        if p.validation_ap != last_drawn.get() {
            last_drawn.set(p.validation_ap);
            if let Err(e) = mmgrasp::plot::draw_learning_curves(out) {
                tracing::warn!("learning curves: {e:#}");
            }
        }
    };
    let should_stop = || deadline.is_some_and(|d| std::time::Instant::now() >= d);
    let report = train(
        &cfg,
        out,
        resume,
        &mmgrasp::net::train::TrainHooks {
            on_step: &on_step,
            should_stop: &should_stop,
        },
    )?;
    bar.finish_and_clear();
    for l in &report.validations {
        println!(
            "validation  epoch {:3} step {:4}  AP {:.2} / AP0.8 {:.2} / AP0.4 {:.2}  width error {:.1} mm ({} matched){}  ({:.0} s)",
            l.epoch,
            l.step,
            l.scores.ap.ap,
            l.scores.ap.ap_08,
            l.scores.ap.ap_04,
            l.scores.width.width_error_median_m * 1e3,
            l.scores.width.width_matched,
            if l.best { "  best" } else { "" },
            l.seconds
        );
    }
    for l in &report.epochs {
        println!(
            "epoch {:3}  lr {:.0e}  loss {:.4}  ({:.0} s)",
            l.epoch, l.lr, l.loss.total, l.seconds
        );
    }
    if report.finished {
        println!(
            "model written to {}",
            out.join("model.safetensors").display()
        );
    } else {
        println!(
            "stopped after {:.1} min; checkpoint in {} (continue with --resume)",
            started.elapsed().as_secs_f64() / 60.0,
            out.join("checkpoint").display()
        );
    }
    if let Some(png) = mmgrasp::plot::draw_learning_curves(out)? {
        println!("learning curves drawn to {}", png.display());
    }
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
            label_cache,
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
            cfg.label_cache = label_cache;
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
                "{}: {} objects labelled ({} from the label cache) in {:.1} s ({:.1} s each), {} scenes written in {:.1} s ({:.1} s each), {} already complete",
                out.display(),
                r.objects_labelled,
                r.objects_from_cache,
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
