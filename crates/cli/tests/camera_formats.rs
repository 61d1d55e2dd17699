//! The inputs robot engineers have, end to end through `mmgrasp predict`: the sample frame
//! (docs/sample) with its camera as a ROS `camera_info.yaml` instead of the TOML file, its depth as
//! float metres in a 32-bit TIFF and an OpenEXR, and as a flat `--rgbd` folder. Each gives the
//! grasps the TOML + PNG frame gives.

use std::io::Cursor;
use std::path::{Path, PathBuf};
use std::process::Command;

fn sample(f: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../docs/sample")
        .join(f)
}

/// `mmgrasp predict SCENE... --json -`: the report's grasps (position, width) in order.
fn grasps(scene: &[&Path], flags: &[&str]) -> Vec<([f64; 3], f64)> {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_mmgrasp"));
    cmd.arg("predict");
    for (flag, path) in flags.iter().zip(scene) {
        cmd.arg(flag).arg(path);
    }
    let o = cmd.args(["--json", "-"]).output().expect("binary runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    r["grasps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| {
            let p: [f64; 3] = serde_json::from_value(g["position_m"].clone()).unwrap();
            (p, g["width_m"].as_f64().unwrap())
        })
        .collect()
}

/// The sample camera as `camera_calibration` writes it (no depth unit: REP 118's millimetres).
const CAMERA_INFO: &str = "image_width: 640
image_height: 480
camera_name: front
camera_matrix:
  rows: 3
  cols: 3
  data: [462.14, 0, 320, 0, 462.14, 240, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0, 0, 0, 0, 0]
";

/// The sample depth (16-bit mm) as float metres, row-major.
fn depth_metres() -> (u32, u32, Vec<f32>) {
    let d = mmgrasp::data::image::read_depth(&sample("depth.png")).unwrap();
    let metres = d.data.iter().map(|&v| v as f32 / 1000.0).collect();
    (d.width, d.height, metres)
}

#[test]
fn camera_info_yaml_and_float_depth_files_give_the_sample_grasps() {
    let tmp = tempfile::tempdir().unwrap();
    let (depth, camera) = (sample("depth.png"), sample("camera.toml"));
    let reference = grasps(&[&depth, &camera], &["--depth", "--camera"]);
    assert!(!reference.is_empty());

    // The same camera as camera_info.yaml: the same numbers, the same grasps to the bit.
    let info = tmp.path().join("camera_info.yaml");
    std::fs::write(&info, CAMERA_INFO).unwrap();
    assert_eq!(
        grasps(&[&depth, &info], &["--depth", "--camera"]),
        reference
    );

    // A flat --rgbd folder with the camera_info.yaml beside depth.png.
    let folder = tmp.path().join("frame");
    std::fs::create_dir_all(&folder).unwrap();
    std::fs::copy(&depth, folder.join("depth.png")).unwrap();
    std::fs::copy(&info, folder.join("camera_info.yaml")).unwrap();
    assert_eq!(grasps(&[&folder], &["--rgbd"]), reference);

    // Float metres (kept at 0.1 mm): the same grasps within a micrometre.
    let (w, h, metres) = depth_metres();
    let tiff = tmp.path().join("depth.tiff");
    let mut out = Cursor::new(Vec::new());
    tiff::encoder::TiffEncoder::new(&mut out)
        .unwrap()
        .write_image::<tiff::encoder::colortype::Gray32Float>(w, h, &metres)
        .unwrap();
    std::fs::write(&tiff, out.into_inner()).unwrap();
    let exr = tmp.path().join("depth.exr");
    {
        use exr::prelude::*;
        let channel = AnyChannel::new("Y", FlatSamples::F32(metres.clone()));
        let layer = Layer::new(
            (w as usize, h as usize),
            LayerAttributes::default(),
            Encoding::FAST_LOSSLESS,
            AnyChannels::sort(SmallVec::from_vec(vec![channel])),
        );
        Image::from_layer(layer).write().to_file(&exr).unwrap();
    }
    for file in [&tiff, &exr] {
        let g = grasps(&[file, &info], &["--depth", "--camera"]);
        assert_eq!(g.len(), reference.len(), "{}", file.display());
        for ((p, w), (q, v)) in g.iter().zip(&reference) {
            let d = (0..3).map(|i| (p[i] - q[i]).abs()).fold(0.0, f64::max);
            assert!(
                d < 1e-6 && (w - v).abs() < 1e-6,
                "{}: {p:?} vs {q:?}",
                file.display()
            );
        }
    }
}
