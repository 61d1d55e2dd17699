//! Evaluator speed: one frame with 50 collision-free grasps over 5 objects (the official tool takes
//! 7.6 s on a 2-core machine like ours), and one 256-frame scene read from disk.
//!
//! `cargo bench -p mmgrasp-eval` ; `mmgrasp bench` prints the same figures as a table with ratios.

use criterion::{criterion_group, criterion_main, Criterion};
use mmgrasp_eval::boxes::BoxScene;
use mmgrasp_eval::{evaluate_dataset, evaluate_frame, EvalOptions, EvalRequest};

fn one_frame(c: &mut Criterion) {
    let scene = BoxScene::benchmark(1, 0);
    let fs = scene.frame_scene(0).expect("fixture");
    let preds = scene.predictions(0);
    let options = EvalOptions::default();
    c.bench_function("frame_50_collision_free_grasps_5_objects", |b| {
        b.iter(|| evaluate_frame(&preds, &fs, &options))
    });
}

fn whole_scene(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("temp dir");
    let written = BoxScene::benchmark(256, 0)
        .write(dir.path())
        .expect("fixture");
    let req = EvalRequest {
        root: written.root,
        dump: written.dump,
        camera: written.camera,
        scenes: vec![written.scene],
        options: EvalOptions::default(),
        cache_dir: None,
        progress: false,
        grasp_log: None,
    };
    let mut g = c.benchmark_group("scene");
    g.sample_size(10);
    g.bench_function("scene_256_frames_from_disk", |b| {
        b.iter(|| evaluate_dataset(&req).expect("eval"))
    });
    g.finish();
}

criterion_group!(benches, one_frame, whole_scene);
criterion_main!(benches);
