//! `mmgrasp bench`: the speed figures of the performance anchors, measured here, as a table with the
//! peer's figure and the ratio. Run it on an otherwise idle machine; `cargo bench` holds the same
//! workloads under criterion.

use std::time::Instant;

use mmgrasp_eval::boxes::BoxScene;
use mmgrasp_eval::{evaluate_dataset, evaluate_frame, EvalOptions, EvalRequest};

/// graspnetAPI 1.2.11, one frame with 50 collision-free grasps over 5 objects, 2-core machine, s.
pub const OFFICIAL_FRAME_S: f64 = 7.6;
/// Frames in a GraspNet test scene.
pub const FRAMES_PER_SCENE: usize = 256;
/// Test scenes per camera.
pub const TEST_SCENES: usize = 90;

/// One measured row.
#[derive(Debug, Clone)]
pub struct BenchRow {
    /// What was measured.
    pub work: String,
    /// The peer's figure, s (if there is one).
    pub peer_s: Option<f64>,
    /// Ours, s.
    pub ours_s: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn time<T>(reps: usize, mut f: impl FnMut() -> T) -> f64 {
    median(
        (0..reps)
            .map(|_| {
                let t = Instant::now();
                std::hint::black_box(f());
                t.elapsed().as_secs_f64()
            })
            .collect(),
    )
}

/// Runs the evaluator benchmarks; `quick` uses fewer repetitions.
pub fn run_eval_bench(quick: bool) -> anyhow::Result<Vec<BenchRow>> {
    let options = EvalOptions::default();
    let scene = BoxScene::benchmark(1, 0);
    let fs = scene.frame_scene(0).map_err(anyhow::Error::msg)?;
    let preds = scene.predictions(0);
    let frame_s = time(if quick { 20 } else { 200 }, || {
        evaluate_frame(&preds, &fs, &options)
    });

    let dir = tempfile::tempdir()?;
    let written = BoxScene::benchmark(FRAMES_PER_SCENE, 0).write(dir.path())?;
    let req = EvalRequest {
        root: written.root,
        dump: written.dump,
        camera: written.camera,
        scenes: vec![written.scene],
        options,
        cache_dir: None,
        progress: false,
        grasp_log: None,
    };
    let reps = if quick { 1 } else { 3 };
    let mut scene_s = Vec::new();
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()?;
        scene_s.push(pool.install(|| {
            time(reps, || {
                evaluate_dataset(&req).expect("benchmark scene evaluates")
            })
        }));
    }
    let official_scene = OFFICIAL_FRAME_S * FRAMES_PER_SCENE as f64;
    Ok(vec![
        BenchRow {
            work: "1 frame, 50 collision-free grasps, 5 objects (1 core)".into(),
            peer_s: Some(OFFICIAL_FRAME_S),
            ours_s: frame_s,
        },
        BenchRow {
            work: "256-frame scene from disk (1 core)".into(),
            peer_s: Some(official_scene),
            ours_s: scene_s[0],
        },
        BenchRow {
            work: "256-frame scene from disk (2 cores)".into(),
            peer_s: Some(official_scene / 2.0),
            ours_s: scene_s[1],
        },
        BenchRow {
            work: "90-scene test split, one camera (2 cores, extrapolated)".into(),
            peer_s: Some(official_scene * TEST_SCENES as f64 / 2.0),
            ours_s: scene_s[1] * TEST_SCENES as f64,
        },
    ])
}

/// Formats rows as a table.
pub fn table(rows: &[BenchRow]) -> String {
    let fmt = |s: f64| {
        if s < 1.0 {
            format!("{:.2} ms", s * 1e3)
        } else {
            format!("{s:.2} s")
        }
    };
    let mut out = format!(
        "{:<58} {:>14} {:>12} {:>10}\n",
        "work", "graspnetAPI", "mmgrasp", "speed-up"
    );
    for r in rows {
        let (peer, ratio) = match r.peer_s {
            Some(p) => (fmt(p), format!("{:.0}x", p / r.ours_s)),
            None => ("-".into(), "-".into()),
        };
        out += &format!(
            "{:<58} {:>14} {:>12} {:>10}\n",
            r.work,
            peer,
            fmt(r.ours_s),
            ratio
        );
    }
    out
}
