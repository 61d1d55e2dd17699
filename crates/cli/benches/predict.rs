//! Where `mmgrasp predict --cloud` spends its time on a 20k-point frame, stage by stage, and the
//! whole process, beside Contact-GraspNet's PyTorch port on the same kind of frame (1.06 s, 2
//! threads: ../shared/specs/performance-anchors.md; not rerun here). Prints a table.
//!
//! The frame: view 0 of a synthetic test scene (`mmgrasp data generate`'s scene 100, 1280 x 720),
//! 20 000 of its points drawn with a seeded shuffle, as a binary PLY. Every time is the median of
//! [`RUNS`] runs after one warm-up. `cargo bench -p mmgrasp --bench predict`
//! (`MMGRASP_BENCH_FRAME=f.ply` also keeps the frame).

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use mmgrasp::data::camera::{depth_to_cloud, GRASPNET_FACTOR_DEPTH};
use mmgrasp::data::image::read_depth;
use mmgrasp::data::{Camera, GraspNetRoot};
use mmgrasp::geometry::gripper_spec::GripperSpec;
use mmgrasp::geometry::{GraspGroup, Point3};
use mmgrasp::net::validation::FrameOptions;
use mmgrasp::sensor::cloud::read_cloud;
use mmgrasp::sensor::NonFinite;
use mmgrasp::service::{PredictRequest, Predictor, Scene};
use mmgrasp::synth::generate::{generate, GenerateConfig};
use rand::seq::SliceRandom;
use rand::SeedableRng;

/// Points of the benchmark frame (Contact-GraspNet's input size).
const POINTS: usize = 20_000;
/// Timed runs per row.
const RUNS: usize = 10;
/// Contact-GraspNet's PyTorch port on a 20k-point frame, 2 threads, s (performance-anchors.md).
const CGN_S: f64 = 1.06;

fn median_ms(mut f: impl FnMut()) -> f64 {
    f();
    let mut t: Vec<f64> = (0..RUNS)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[RUNS / 2]
}

fn write_ply(path: &Path, points: &[Point3<f64>]) {
    let mut bytes = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
        points.len()
    )
    .into_bytes();
    for p in points {
        for c in [p.x, p.y, p.z] {
            bytes.extend_from_slice(&(c as f32).to_le_bytes());
        }
    }
    std::fs::write(path, bytes).expect("write the PLY");
}

fn main() {
    // As the binary does, so that in-process times are the binary's.
    mmgrasp::allocator::keep_freed_memory();
    let tmp = tempfile::tempdir().expect("temporary folder");
    let root = tmp.path().join("bench");
    generate(&GenerateConfig::tiny(root.clone(), vec![100], 1, 8, 0)).expect("synthetic scene");
    let ds = GraspNetRoot::new(&root);
    let k = ds.intrinsics(100, Camera::Realsense).expect("intrinsics");
    let depth =
        read_depth(&ds.frame_file(100, Camera::Realsense, "depth", 0, "png")).expect("depth");
    let mut all: Vec<Point3<f64>> = depth_to_cloud(&depth, &k, GRASPNET_FACTOR_DEPTH)
        .into_iter()
        .map(|(_, p)| p)
        .collect();
    all.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(0));
    all.truncate(POINTS);
    let ply = tmp.path().join("frame.ply");
    write_ply(&ply, &all);
    if let Some(keep) = std::env::var_os("MMGRASP_BENCH_FRAME") {
        // For profiling the same frame outside the benchmark (perf, callgrind).
        std::fs::copy(&ply, keep).expect("copy the frame");
    }

    let predictor = Predictor::load(None, None).expect("the built-in model");
    let cloud = read_cloud(&ply).expect("the PLY");
    let points = cloud.points.clone();
    let model = mmgrasp::model::TrainedModel::load(None).expect("built-in model");
    let mut rows: Vec<(&str, f64)> = Vec::new();
    rows.push((
        "read + parse the PLY",
        median_ms(|| {
            std::hint::black_box(read_cloud(&ply).unwrap());
        }),
    ));
    rows.push((
        "validate (finite, plausible camera frame)",
        median_ms(|| {
            let (c, _) = cloud.clone().validated("cloud", NonFinite::Reject).unwrap();
            mmgrasp::sensor::plausible::check_camera_cloud("cloud", &c.points).unwrap();
        }),
    ));
    rows.push((
        "table plane (RANSAC)",
        median_ms(|| {
            std::hint::black_box(mmgrasp::geometry::workspace::fit_table_plane(&points, 0));
        }),
    ));
    rows.push((
        "workspace crop (plane + objects' surroundings)",
        median_ms(|| {
            std::hint::black_box(mmgrasp::geometry::workspace::workspace_indices(&points, 0));
        }),
    ));
    let mut grasps = GraspGroup::new(Vec::new());
    rows.push((
        "geometric branch (crop, sampling, network, decoding)",
        median_ms(|| {
            let options = FrameOptions {
                collision_filter: false,
                table_clearance_m: None,
                max_approach_deg: None,
                ..model.options(None, 0)
            };
            grasps = model.predict(&points, &options).unwrap();
        }),
    ));
    let gripper = GripperSpec::default();
    rows.push((
        "gripper collision check of its grasps",
        median_ms(|| {
            std::hint::black_box(mmgrasp::net::collision::collision_mask_with(
                &grasps, &points, &gripper,
            ));
        }),
    ));
    let request = PredictRequest::new(Scene::Cloud(cloud.clone()));
    let in_process = median_ms(|| {
        std::hint::black_box(predictor.predict(&request).unwrap());
    });
    rows.push(("Predictor::predict, all of it (in process)", in_process));
    let binary = env!("CARGO_BIN_EXE_mmgrasp");
    let process = median_ms(|| {
        let o = Command::new(binary)
            .args(["predict", "--cloud"])
            .arg(&ply)
            .output()
            .expect("mmgrasp runs");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    });
    rows.push((
        "`mmgrasp predict --cloud` process (load, read, predict, print)",
        process,
    ));

    println!(
        "\n`mmgrasp predict` on a {POINTS}-point frame ({} grasps before the gripper checks), median of {RUNS}",
        grasps.len()
    );
    println!("| stage | ms |\n|---|---|");
    for (name, ms) in &rows {
        println!("| {name} | {ms:.1} |");
    }
    println!(
        "\nContact-GraspNet (PyTorch port, 2 threads, {:.0} ms a frame): {:.1}x in process, {:.1}x as a process",
        CGN_S * 1e3,
        CGN_S * 1e3 / in_process,
        CGN_S * 1e3 / process
    );
}
