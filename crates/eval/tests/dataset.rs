//! End to end: the oracle's two-box scene written in the GraspNet layout and evaluated from disk, as
//! `mmgrasp eval` does: same AP as graspnetAPI, missing predictions score zero, bad files are named,
//! and finished scenes are cached and reused.

use std::path::{Path, PathBuf};

use mmgrasp_data::layout::dump_path;
use mmgrasp_data::mesh::read_obj;
use mmgrasp_data::writer::SceneFiles;
use mmgrasp_data::{Camera, GraspNetRoot, Intrinsics, ObjectPose, TriMesh};
use mmgrasp_eval::{evaluate_dataset, EvalOptions, EvalRequest};
use mmgrasp_geometry::{GraspGroup, Matrix4, OutOfGrid, Point3, Sdf};
use ndarray::{Array2, Array3};
use ndarray_npy::NpzReader;

fn oracle_dir() -> PathBuf {
    std::env::var_os("MMGRASP_ORACLE_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/oracle/graspnetapi-box")
        })
}

/// Writes the oracle scene as scene 100 with two frames; predictions only for frame 0.
fn write_oracle_dataset(root: &Path, dump: &Path) {
    let dir = oracle_dir();
    let mut npz =
        NpzReader::new(std::fs::File::open(dir.join("golden_eval_grasp.npz")).expect("oracle npz"))
            .unwrap();
    let poses: Array3<f64> = npz.by_name("poses_cam").unwrap();
    let model: Array2<f64> = npz.by_name("model_pts").unwrap();
    let grasps: Array2<f64> = npz.by_name("grasps_in").unwrap();
    let points: Vec<Point3<f64>> = model
        .rows()
        .into_iter()
        .map(|r| Point3::new(r[0], r[1], r[2]))
        .collect();
    let mesh: TriMesh = read_obj(&dir.join("textured.obj")).unwrap();
    let sdf = Sdf::read_text(&dir.join("textured.sdf"), OutOfGrid::AllSurface).unwrap();
    let ds = GraspNetRoot::new(root);
    for id in [0, 1] {
        ds.write_model(id, &mesh, Some(&points), &sdf).unwrap();
    }
    let objects: Vec<ObjectPose> = (0..2)
        .map(|i| ObjectPose {
            object_id: i as u32,
            pose: Matrix4::from_fn(|r, c| poses[(i, r, c)]),
        })
        .collect();
    let cam_to_table = Matrix4::new(
        1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.6, 0.0, 0.0, 0.0, 1.0,
    );
    let files = SceneFiles {
        camera: Camera::Realsense,
        intrinsics: Intrinsics {
            fx: 631.5,
            fy: 631.2,
            cx: 638.4,
            cy: 366.5,
        },
        cam0_wrt_table: cam_to_table,
        camera_poses: &[Matrix4::identity(), Matrix4::identity()],
        annotations: &[objects.clone(), objects],
    };
    ds.write_scene(100, &files).unwrap();
    let p = dump_path(dump, 100, Camera::Realsense, 0);
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    GraspGroup::from_array(&grasps, &p)
        .unwrap()
        .write_npy(&p)
        .unwrap();
}

fn request(root: &Path, dump: &Path, cache: Option<PathBuf>) -> EvalRequest {
    EvalRequest {
        root: root.into(),
        dump: dump.into(),
        camera: Camera::Realsense,
        scenes: vec![100],
        options: EvalOptions::default(),
        cache_dir: cache,
        progress: false,
        grasp_log: None,
    }
}

#[test]
fn dataset_on_disk_gives_the_official_ap() {
    let tmp = tempfile::tempdir().unwrap();
    let (root, dump) = (tmp.path().join("root"), tmp.path().join("dump"));
    write_oracle_dataset(&root, &dump);
    let out = evaluate_dataset(&request(&root, &dump, None)).unwrap();
    let scene = &out.scenes[0];
    assert_eq!(
        scene.frames.len(),
        2,
        "frame count comes from camera_poses.npy"
    );
    assert_eq!(scene.missing_predictions, 1);
    let r3 = |x: f64| (x * 1000.0).round() / 1000.0;
    assert_eq!(r3(scene.frames[0].summary.ap), 24.521);
    assert_eq!(r3(scene.frames[0].summary.ap_08), 30.63);
    assert_eq!(r3(scene.frames[0].summary.ap_04), 21.069);
    assert_eq!(scene.frames[1].summary.ap, 0.0);
    assert!((out.splits["seen"].ap - scene.frames[0].summary.ap / 2.0).abs() < 1e-12);
    assert_eq!(out.splits["all"], out.splits["seen"]);

    let json: serde_json::Value = serde_json::to_value(&out).unwrap();
    assert!(json["splits"]["seen"]["ap_0.8"].is_number());
    assert_eq!(json["scenes"][0]["scene"], 100);
    assert_eq!(json["scenes"][0]["frames"][0]["frame"], 0);
    assert!(json["scenes"][0]["frames"][0]["ap_0.4"].is_number());
    assert!(out.table().contains("seen"));
}

#[test]
fn finished_scenes_are_cached_and_invalidated_by_a_new_dump() {
    let tmp = tempfile::tempdir().unwrap();
    let (root, dump, cache) = (
        tmp.path().join("root"),
        tmp.path().join("dump"),
        tmp.path().join("cache"),
    );
    write_oracle_dataset(&root, &dump);
    let first = evaluate_dataset(&request(&root, &dump, Some(cache.clone()))).unwrap();
    let file = cache.join("realsense").join("scene_0100.json");
    assert!(file.exists());
    // Doctor the cache: a second run must read it rather than recompute.
    let mut c: serde_json::Value = serde_json::from_slice(&std::fs::read(&file).unwrap()).unwrap();
    c["frames"][1] = serde_json::to_value(vec![[1.0; 6]; 50]).unwrap();
    std::fs::write(&file, serde_json::to_vec(&c).unwrap()).unwrap();
    let second = evaluate_dataset(&request(&root, &dump, Some(cache.clone()))).unwrap();
    assert_eq!(second.scenes[0].frames[1].summary.ap, 100.0);
    // New predictions for frame 1 change the fingerprint: recomputed, the doctored value is gone.
    let p0 = dump_path(&dump, 100, Camera::Realsense, 0);
    let p1 = dump_path(&dump, 100, Camera::Realsense, 1);
    std::fs::copy(&p0, &p1).unwrap();
    let third = evaluate_dataset(&request(&root, &dump, Some(cache))).unwrap();
    assert_eq!(
        third.scenes[0].frames[1].summary,
        first.scenes[0].frames[0].summary
    );
}

#[test]
fn malformed_predictions_are_an_error_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let (root, dump) = (tmp.path().join("root"), tmp.path().join("dump"));
    write_oracle_dataset(&root, &dump);
    let p = dump_path(&dump, 100, Camera::Realsense, 1);
    std::fs::write(&p, b"\x93NUMPY garbage").unwrap();
    let err = evaluate_dataset(&request(&root, &dump, None))
        .unwrap_err()
        .to_string();
    assert!(err.contains("0001.npy"), "{err}");
    // An empty array is a warning and a zero, not an error.
    GraspGroup::default().write_npy(&p).unwrap();
    let out = evaluate_dataset(&request(&root, &dump, None)).unwrap();
    assert_eq!(out.scenes[0].missing_predictions, 1);
    // A missing scene is an error naming the path.
    let mut req = request(&root, &dump, None);
    req.scenes = vec![101];
    let err = evaluate_dataset(&req).unwrap_err().to_string();
    assert!(err.contains("scene_0101"), "{err}");
}
