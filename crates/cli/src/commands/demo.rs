//! `mmgrasp demo`: the built-in example end to end.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;
use mmgrasp::data::Camera;
use mmgrasp::eval::{EvalOptions, EvalRequest};

/// The arguments of `mmgrasp demo`.
#[derive(Args)]
pub struct DemoArgs {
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
}

/// Runs `mmgrasp demo`.
pub fn run(args: DemoArgs) -> Result<()> {
    let DemoArgs {
        out,
        frames,
        seed,
        model,
        text,
    } = args;
    run_demo(&out, frames, seed, model.clone())?;
    run_instructed_demo(&out, seed, model, text)
}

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
            width_margin_m: mmgrasp::net::collision::WIDTH_MARGIN_M,
            seeds: Some(mmgrasp::net::validation::DETECT_SEEDS),
            validation_filters: false,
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
    super::eval::run_eval(&req, Some(&out.join("eval.json")))?;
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
    // The scene's table frame is where "left of" points, as a robot's base frame would be given.
    let table = mmgrasp_semantic::grounding_set::table_from_camera(&ds, cam, DEMO_SCENE, 0)?;
    let prepared = grounder.prepare(&cloud, &rgb, &k, Some(table))?;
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
