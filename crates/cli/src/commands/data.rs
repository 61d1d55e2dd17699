//! `mmgrasp data`: the synthetic benchmark, generated and drawn.

use std::path::PathBuf;

use crate::app::scene_list::parse_scene_list;
use anyhow::{bail, Context, Result};
use clap::Subcommand;

#[derive(Subcommand)]
pub enum DataCommand {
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
        /// Add every .obj / .ply / .stl below this folder as a Seen object, dropped into the
        /// training scenes beside the procedural ones: a root for the geometric branch's shape
        /// variety (`train --extra-data`). Keep these meshes apart from any `--extra-unknown` ones
        /// (docs/synthetic-benchmark.md says how the random_urdfs meshes are split).
        #[arg(long)]
        training_meshes: Option<PathBuf>,
        /// Reuse object labels made before from this folder (and keep new ones there): labelling
        /// is most of the time; `data/label-cache` in the repository holds the default
        /// benchmark's.
        #[arg(long)]
        label_cache: Option<PathBuf>,
        /// Seen instances per training category (default 3: the benchmark's library). More give a
        /// training set of other objects of the same categories (e.g. for the object reasoner,
        /// `train --stage 2 --grounding-data`); their ids differ from the benchmark's.
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
        seen_per_category: Option<u32>,
        /// Seen instances of each Unknown-split category (banana, hammer, drill, donut, spray
        /// bottle; default 0). For a set only the object reasoner reads, so that it learns their
        /// names too (`train --stage 2 --grounding-data`): such a root is no benchmark, its
        /// training scenes hold categories the benchmark keeps for its Unknown split.
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
        seen_unknown_per_category: Option<u32>,
        /// At most this many label points per object (default 96). Labelling is most of the time;
        /// a set only the object reasoner reads needs few.
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
        label_points: Option<u32>,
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

/// Runs `mmgrasp data ...`.
pub fn run(command: DataCommand) -> Result<()> {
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
            training_meshes,
            label_cache,
            seen_per_category,
            seen_unknown_per_category,
            label_points,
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
            if let Some(n) = seen_per_category {
                cfg.library.seen_per_category = n as usize;
            }
            if let Some(n) = seen_unknown_per_category {
                cfg.library.seen_unknown_per_category = n as usize;
            }
            if let Some(n) = label_points {
                cfg.labels.max_points = n as usize;
            }
            if let Some(dir) = extra_unknown {
                cfg.extra_meshes = mesh_files(&dir)?;
                println!(
                    "adding {} meshes from {} as Unknown objects",
                    cfg.extra_meshes.len(),
                    dir.display()
                );
            }
            if let Some(dir) = training_meshes {
                cfg.training_meshes = mesh_files(&dir)?;
                if let Some(shared) = cfg
                    .training_meshes
                    .iter()
                    .find(|p| cfg.extra_meshes.contains(p))
                {
                    bail!(
                        "{} is both a training mesh and an Unknown one: the Unknown split must hold shapes never trained on",
                        shared.display()
                    );
                }
                println!(
                    "adding {} meshes from {} as training objects",
                    cfg.training_meshes.len(),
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
