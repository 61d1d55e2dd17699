//! The `mmgrasp` binary end to end: demo, eval on a dataset written in the GraspNet layout, and the
//! errors a user sees for bad input.

use std::process::Command;

fn mmgrasp(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_mmgrasp"))
        .args(args)
        .output()
        .expect("binary runs")
}

#[test]
fn demo_then_eval_with_json_and_resume() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("demo");
    let o = mmgrasp(&["demo", "--out", out.to_str().unwrap(), "--frames", "3"]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        stdout.contains("seen") && stdout.contains("AP0.8"),
        "{stdout}"
    );
    assert!(out.join("eval.json").exists());
    assert!(stdout.contains("best grasp of view 0"), "{stdout}");
    let png = std::fs::read(out.join("demo.png")).expect("the picture is written");
    assert_eq!(&png[1..4], b"PNG");
    // The instructed half: an instruction, the grounded object, the label verdict, a picture.
    assert!(stdout.contains("instruction for view 0"), "{stdout}");
    assert!(
        stdout.contains("chosen grasp (camera frame, m)"),
        "{stdout}"
    );
    assert!(
        stdout.contains("by the scene's labels the chosen grasp is"),
        "{stdout}"
    );
    let png = std::fs::read(out.join("demo_instruction.png")).expect("the picture is written");
    assert_eq!(&png[1..4], b"PNG");

    let json = tmp.path().join("r.json");
    let (root, dump) = (out.join("dataset"), out.join("dump"));
    let args = [
        "eval",
        "--root",
        root.to_str().unwrap(),
        "--dump",
        dump.to_str().unwrap(),
        "--scenes",
        "100",
        "--json",
        json.to_str().unwrap(),
    ];
    let o = mmgrasp(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let demo: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("eval.json")).unwrap()).unwrap();
    assert_eq!(
        v["splits"], demo["splits"],
        "eval of the written example reproduces the demo's figures"
    );
    assert_eq!(v["scenes"][0]["frames"].as_array().unwrap().len(), 3);
    assert!(
        dump.join(".mmgrasp-cache/realsense/scene_0100.json")
            .exists(),
        "scene cached for resume"
    );
    // A second run resumes from the cache and reports the same.
    let o = mmgrasp(&args);
    assert!(o.status.success());
    let again: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(again, v);

    predict_on_a_demo_view_and_refuse_bad_clouds(&root, tmp.path());
}

/// `mmgrasp predict` with the built-in model on view 0 of the demo scene as a PLY; NaN and empty
/// clouds are errors that say so.
fn predict_on_a_demo_view_and_refuse_bad_clouds(root: &std::path::Path, tmp: &std::path::Path) {
    use mmgrasp::data::camera::{depth_to_cloud, GRASPNET_FACTOR_DEPTH};
    use mmgrasp::data::mesh::{write_ply, TriMesh};
    use mmgrasp::data::{Camera, GraspNetRoot, Intrinsics};
    let ds = GraspNetRoot::new(root);
    let cam = Camera::Realsense;
    let depth =
        mmgrasp::data::image::read_depth(&ds.frame_file(100, cam, "depth", 0, "png")).unwrap();
    let k = Intrinsics::from_matrix(
        &mmgrasp::data::npy::read_matrix3(&ds.camera_dir(100, cam).join("camK.npy")).unwrap(),
    )
    .unwrap();
    let mut vertices: Vec<_> = depth_to_cloud(&depth, &k, GRASPNET_FACTOR_DEPTH)
        .into_iter()
        .map(|(_, p)| p)
        .collect();
    let ply = tmp.join("view0.ply");
    let cloud = |v: &[mmgrasp::geometry::Point3<f64>]| TriMesh {
        vertices: v.to_vec(),
        faces: Vec::new(),
    };
    write_ply(&ply, &cloud(&vertices)).unwrap();
    let npy = tmp.join("grasps.npy");
    let o = mmgrasp(&[
        "predict",
        "--cloud",
        ply.to_str().unwrap(),
        "--out",
        npy.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let g = mmgrasp::geometry::GraspGroup::read_npy(&npy).unwrap();
    assert!(!g.is_empty(), "grasps found");
    assert!(
        g.grasps.windows(2).all(|w| w[0].score >= w[1].score),
        "ranked"
    );

    // The same view as depth + intrinsics.
    let rgbd = tmp.join("rgbd");
    std::fs::create_dir_all(&rgbd).unwrap();
    std::fs::copy(
        ds.frame_file(100, cam, "depth", 0, "png"),
        rgbd.join("depth.png"),
    )
    .unwrap();
    std::fs::copy(
        ds.camera_dir(100, cam).join("camK.npy"),
        rgbd.join("camK.npy"),
    )
    .unwrap();
    let o = mmgrasp(&[
        "predict",
        "--rgbd",
        rgbd.to_str().unwrap(),
        "--out",
        npy.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        mmgrasp::geometry::GraspGroup::read_npy(&npy)
            .unwrap()
            .grasps,
        g.grasps,
        "a depth image and its cloud give the same grasps"
    );
    instructed_predict(&ds, &rgbd, tmp);
    std::fs::remove_file(rgbd.join("camK.npy")).unwrap();
    let o = mmgrasp(&["predict", "--rgbd", rgbd.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("camK.npy"));

    vertices[7].x = f64::NAN;
    write_ply(&ply, &cloud(&vertices)).unwrap();
    let o = mmgrasp(&["predict", "--cloud", ply.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("(the first is point 7)"));
    write_ply(&ply, &cloud(&[])).unwrap();
    let o = mmgrasp(&["predict", "--cloud", ply.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("no points"));
}

/// `mmgrasp predict --text` on an RGB-D folder: the K candidates ranked by the policy (chosen
/// first), a picture; the errors for a missing or mismatched image and an empty instruction.
fn instructed_predict(
    ds: &mmgrasp::data::GraspNetRoot,
    rgbd: &std::path::Path,
    tmp: &std::path::Path,
) {
    let cam = mmgrasp::data::Camera::Realsense;
    let (npy, png) = (tmp.join("chosen.npy"), tmp.join("chosen.png"));
    let args = |text: &str| -> Vec<String> {
        [
            "predict",
            "--rgbd",
            rgbd.to_str().unwrap(),
            "--text",
            text,
            "--out",
            npy.to_str().unwrap(),
            "--picture",
            png.to_str().unwrap(),
        ]
        .map(String::from)
        .to_vec()
    };
    let run = |a: &[String]| {
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        mmgrasp(&a)
    };
    let o = run(&args("pick up the red object"));
    assert!(!o.status.success(), "no rgb.png yet");
    assert!(String::from_utf8_lossy(&o.stderr).contains("rgb.png"));
    std::fs::copy(
        ds.frame_file(100, cam, "rgb", 0, "png"),
        rgbd.join("rgb.png"),
    )
    .unwrap();
    let o = run(&args("pick up the red object"));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("chosen grasp"), "{stdout}");
    let g = mmgrasp::geometry::GraspGroup::read_npy(&npy).unwrap();
    assert!(!g.is_empty() && g.len() <= 15, "{} candidates", g.len());
    let p: Vec<f64> = g.grasps.iter().map(|g| g.score).collect();
    assert!(
        p.windows(2).all(|w| w[0] >= w[1]),
        "ranked by probability: {p:?}"
    );
    assert!(
        (p.iter().sum::<f64>() - 1.0).abs() < 1e-4,
        "probabilities: {p:?}"
    );
    assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");
    let o = run(&args("   "));
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("instruction"));
    // An image that is not registered to the depth image.
    let small = mmgrasp::data::image::RgbImage {
        width: 64,
        height: 48,
        data: vec![0; 64 * 48 * 3],
    };
    mmgrasp::data::image::write_rgb(&rgbd.join("rgb.png"), &small).unwrap();
    let o = run(&args("pick up the red object"));
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("registered"));
    std::fs::remove_file(rgbd.join("rgb.png")).unwrap();
}

#[test]
fn bad_input_is_a_clear_error() {
    let o = mmgrasp(&[
        "eval",
        "--root",
        "/nonexistent/graspnet",
        "--dump",
        "/tmp",
        "--scenes",
        "100",
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a GraspNet root"));
    let o = mmgrasp(&[
        "eval", "--root", "/tmp", "--dump", "/tmp", "--scenes", "1x0",
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("bad scene id"));
    let o = mmgrasp(&[
        "eval", "--root", "/tmp", "--dump", "/tmp", "--camera", "webcam",
    ]);
    assert!(!o.status.success());
}

#[test]
fn sim_runs_seeded_trials_records_them_and_writes_demonstrations() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("sim");
    let rec = tmp.path().join("rec");
    let demos = tmp.path().join("demos");
    let args = |policy: &'static str| {
        vec![
            "sim",
            "--trials",
            "1",
            "--seed",
            "3",
            "--policy",
            policy,
            "--out",
            out.to_str().unwrap(),
        ]
    };
    let mut a = args("oracle");
    a.extend([
        "--record",
        rec.to_str().unwrap(),
        "--demonstrations",
        demos.to_str().unwrap(),
    ]);
    let o = mmgrasp(&a);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("trials succeeded"), "{stdout}");
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["trials"], 1);
    let trial: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("trial_0003.json")).unwrap()).unwrap();
    assert_eq!(trial["seed"], 3);
    assert!(!trial["actions"].as_array().unwrap().is_empty());
    // The settled scene and one picture per action.
    let png = std::fs::read(rec.join("trial_0003/00.png")).expect("the settled scene is drawn");
    assert_eq!(&png[1..4], b"PNG");
    assert!(rec.join("trial_0003/01.png").exists());
    // One demonstration per decision: K candidates, the expert's pick among them, the frame.
    let jsonl = std::fs::read_to_string(demos.join("demonstrations.jsonl")).unwrap();
    let first: serde_json::Value = serde_json::from_str(jsonl.lines().next().unwrap()).unwrap();
    let k = first["candidates"].as_array().unwrap().len();
    assert!(k > 0 && k <= 15, "{k} candidates");
    assert_eq!(first["candidates"][0].as_array().unwrap().len(), 17);
    if let Some(e) = first["expert"].as_u64() {
        assert!(first["on_target"][e as usize].as_bool().unwrap());
    }
    assert!(demos
        .join(first["frame"].as_str().unwrap())
        .join("camK.npy")
        .exists());
    // Same seed, same trial.
    let again = mmgrasp(&args("oracle"));
    assert!(again.status.success());
    let trial2: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("trial_0003.json")).unwrap()).unwrap();
    assert_eq!(trial["actions"], trial2["actions"]);
    assert_eq!(trial["outcome"], trial2["outcome"]);
    // Demonstrations need the oracle.
    let mut bad = args("random");
    bad.extend(["--demonstrations", demos.to_str().unwrap()]);
    let o = mmgrasp(&bad);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--policy oracle"));
}
