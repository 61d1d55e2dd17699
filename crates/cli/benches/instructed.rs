//! Latency of instruction-conditioned prediction (issue 5): the frozen text encoder on one
//! instruction, the image encoder on the default 384 x 224 input, and `predict --text` end to end
//! (geometric branch → K = 15 candidates → boxes → semantic branch → ranked grasps) on a synthetic
//! 1280 x 720 RGB-D frame, beside the geometric branch alone on the same frame. Needs the encoders
//! (`bash scripts/setup.sh`); without them it says so and measures nothing.

use criterion::{criterion_group, criterion_main, Criterion};
use mmgrasp::data::camera::{depth_to_cloud, GRASPNET_FACTOR_DEPTH};
use mmgrasp::data::image::{read_depth, read_rgb};
use mmgrasp::data::{Camera, GraspNetRoot};
use mmgrasp::synth::generate::{generate, GenerateConfig};

const INSTRUCTION: &str = "pick up the red object";

fn instructed(c: &mut Criterion) {
    let grounder = match mmgrasp::instructed::load_grounder(None, None) {
        Ok(g) => g,
        Err(e) => {
            eprintln!("skipping the instructed benchmarks: {e:#}");
            return;
        }
    };
    let tmp = tempfile::tempdir().expect("temporary folder");
    let root = tmp.path().join("bench");
    generate(&GenerateConfig::tiny(root.clone(), vec![100], 1, 8, 0)).expect("synthetic scene");
    let ds = GraspNetRoot::new(&root);
    let cam = Camera::Realsense;
    let k = ds.intrinsics(100, cam).expect("intrinsics");
    let depth = read_depth(&ds.frame_file(100, cam, "depth", 0, "png")).expect("depth");
    let rgb = read_rgb(&ds.frame_file(100, cam, "rgb", 0, "png")).expect("rgb");
    let cloud: Vec<_> = depth_to_cloud(&depth, &k, GRASPNET_FACTOR_DEPTH)
        .into_iter()
        .map(|(_, p)| p)
        .collect();
    let mut g = c.benchmark_group("instructed");
    g.sample_size(10);
    g.bench_function("text encoder, one instruction", |b| {
        b.iter(|| grounder.text.encode(&[INSTRUCTION]).expect("encode"))
    });
    let (w, h) = mmgrasp::semantic::samples::IMAGE_INPUT;
    g.bench_function("image encoder, 384x224 (resize included)", |b| {
        b.iter(|| {
            let x = grounder.image.input_resized(&rgb, w, h).expect("input");
            grounder.image.features(&x).expect("features")
        })
    });
    let geometric = mmgrasp::model::TrainedModel::load(None).expect("built-in model");
    g.bench_function("geometric branch alone (predict)", |b| {
        b.iter(|| {
            geometric
                .predict(&cloud, &geometric.options(None, 0))
                .expect("predict")
        })
    });
    g.bench_function("predict --text end to end", |b| {
        b.iter(|| {
            grounder
                .predict(&cloud, &rgb, &k, None, INSTRUCTION)
                .expect("predict")
        })
    });
    g.finish();
}

criterion_group!(benches, instructed);
criterion_main!(benches);
