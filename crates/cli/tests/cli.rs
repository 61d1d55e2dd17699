//! The `mmgrasp` binary end to end: demo, eval on a dataset written in the GraspNet layout, and the
//! errors a user sees for bad input.

use std::process::Command;

#[path = "support/loopback.rs"]
#[allow(dead_code)]
mod loopback;
#[path = "support/ranking.rs"]
mod ranking;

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

/// `--per-object 2` on a GraspNet frame takes the frame's label image: at most two grasps per
/// object, each within 2 cm of the points its label marks (back-projected here from the depth).
fn per_object_grasps_from_the_label_image(
    ds: &mmgrasp::data::GraspNetRoot,
    k: &mmgrasp::data::Intrinsics,
) {
    use mmgrasp::data::Camera;
    let dir = ds.scene_dir(100);
    let o = mmgrasp(&[
        "predict",
        "--rgbd",
        dir.to_str().unwrap(),
        "--image",
        "0",
        "--per-object",
        "2",
        "--json",
        "-",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let depth =
        mmgrasp::data::image::read_depth(&ds.frame_file(100, Camera::Realsense, "depth", 0, "png"))
            .unwrap();
    let labels =
        mmgrasp::data::image::read_label(&ds.frame_file(100, Camera::Realsense, "label", 0, "png"))
            .unwrap();
    let mut count = std::collections::BTreeMap::new();
    for g in r["grasps"].as_array().unwrap() {
        let s = g["segment"].as_u64().expect("every grasp has its object") as u8;
        *count.entry(s).or_insert(0) += 1;
        let p: [f64; 3] = serde_json::from_value(g["position_m"].clone()).unwrap();
        let near = (0..depth.data.len()).any(|i| {
            let (u, v) = (
                (i % depth.width as usize) as f64,
                (i / depth.width as usize) as f64,
            );
            let z = f64::from(depth.data[i]) / 1000.0;
            labels.data[i] == s && z > 0.0 && {
                let q = [(u - k.cx) * z / k.fx, (v - k.cy) * z / k.fy, z];
                (0..3).map(|j| (q[j] - p[j]).powi(2)).sum::<f64>() < 0.02f64.powi(2)
            }
        });
        assert!(near, "grasp at {p:?} is not within 2 cm of object {s}");
    }
    assert!(
        count.len() >= 2 && count.values().all(|&n| n <= 2),
        "{count:?}"
    );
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
    // The same view as an RGB-D folder, and in GraspNet's own layout (the camera folder, or the
    // scene folder, with --image).
    for (dir, image) in [
        (rgbd.clone(), None),
        (ds.camera_dir(100, cam), Some("0")),
        (ds.scene_dir(100), Some("0")),
    ] {
        let mut a = vec!["predict", "--rgbd", dir.to_str().unwrap()];
        a.extend(image.map(|i| ["--image", i]).into_iter().flatten());
        a.extend(["--out", npy.to_str().unwrap()]);
        let o = mmgrasp(&a);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(
            mmgrasp::geometry::GraspGroup::read_npy(&npy)
                .unwrap()
                .grasps,
            g.grasps,
            "{}: a depth image and its cloud give the same grasps",
            dir.display()
        );
    }
    per_object_grasps_from_the_label_image(&ds, &k);
    let o = mmgrasp(&[
        "predict",
        "--rgbd",
        ds.camera_dir(100, cam).to_str().unwrap(),
    ]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("--image N"));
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
    let (npy, png, json) = (
        tmp.join("chosen.npy"),
        tmp.join("chosen.png"),
        tmp.join("chosen.json"),
    );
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
            "--json",
            json.to_str().unwrap(),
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
    // K = 15 candidates, or more when every found object's best few need more room, and a second
    // look's few on each object the first pass left without any.
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let found = r["instruction"]["objects_found"].as_u64().unwrap() as usize;
    let k = 15 + mmgrasp::semantic::pipeline::CANDIDATES_PER_OBJECT * found;
    assert!(!g.is_empty() && g.len() <= k, "{} candidates", g.len());
    // The chosen object is the chosen grasp's.
    assert_eq!(r["instruction"]["object_index"], r["grasps"][0]["object"]);
    // Every found object is listed with the grounding's probability and its candidates.
    let objects = r["instruction"]["objects"].as_array().unwrap();
    assert_eq!(objects.len(), found);
    let none = r["instruction"]["none_probability"].as_f64().unwrap();
    let mass: f64 = objects
        .iter()
        .map(|o| o["probability"].as_f64().unwrap())
        .sum();
    assert!((mass + none - 1.0).abs() < 1e-4, "{mass} + {none}");
    let chosen = r["instruction"]["object_index"].as_u64().unwrap() as usize;
    assert!(objects[chosen]["candidates"].as_u64().unwrap() > 0);
    let p: Vec<f64> = g.grasps.iter().map(|g| g.score).collect();
    ranking::assert_box_first(r["grasps"].as_array().unwrap());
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
    // An extra grounding root that is no dataset is refused before anything is built or trained.
    let tmp = tempfile::tempdir().unwrap();
    let o = mmgrasp(&[
        "train",
        "--stage",
        "2",
        "--reasoner-only",
        "--data",
        "/tmp",
        "--out",
        tmp.path().to_str().unwrap(),
        "--grounding-data",
        "/nonexistent/ground",
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--grounding-data /nonexistent/ground: not a generated dataset root"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_dir(tmp.path()).unwrap().count(),
        0,
        "nothing written"
    );
    for (flag, value) in [
        ("--seen-per-category", "0"),
        ("--seen-unknown-per-category", "0"),
        ("--label-points", "0"),
    ] {
        let out = tmp.path().join("g");
        let o = mmgrasp(&[
            "data",
            "generate",
            "--out",
            out.to_str().unwrap(),
            flag,
            value,
        ]);
        assert!(!o.status.success());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains(flag) && err.contains("0 is not in 1.."),
            "{flag}: {err}"
        );
    }
}

/// One seeded simulation trial (seed 3) of `policy`, written to `out`.
fn sim_args<'a>(policy: &'a str, out: &'a std::path::Path) -> Vec<&'a str> {
    let out = out.to_str().unwrap();
    vec![
        "sim", "--trials", "1", "--seed", "3", "--policy", policy, "--out", out,
    ]
}

#[test]
fn sim_runs_seeded_trials_records_them_and_writes_demonstrations() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("sim");
    let rec = tmp.path().join("rec");
    let demos = tmp.path().join("demos");
    let args = |policy: &'static str| sim_args(policy, &out);
    let mut a = args("oracle");
    a.extend([
        "--record",
        rec.to_str().unwrap(),
        "--demonstrations",
        demos.to_str().unwrap(),
        // The demonstrations' candidates from 64 seeds, not the model's 256.
        "--seeds",
        "64",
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
    assert_eq!(
        (&summary["trials"], &summary["seeds"]),
        (&1.into(), &64.into())
    );
    // Rates with their intervals, all trials and by ambiguity; typed attempt endings.
    let m = &summary["metrics"];
    assert_eq!(m["all"]["success_in_one_action"]["n"], 1);
    assert!(m["all"]["success"]["hi"].as_f64().unwrap() > 0.0);
    assert_eq!(
        m["unambiguous"]["trials"].as_u64().unwrap() + m["ambiguous"]["trials"].as_u64().unwrap(),
        1
    );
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
    // K = 15, or CANDIDATES_PER_OBJECT on each found object when that needs more, and as many
    // again from a second look at objects left without any (a sim scene has at most 10 objects;
    // a few more boxes may be found).
    let most = 15 + mmgrasp::semantic::pipeline::CANDIDATES_PER_OBJECT * 12;
    assert!(k > 0 && k <= most, "{k} candidates");
    assert_eq!(first["candidates"][0].as_array().unwrap().len(), 17);
    if let Some(e) = first["expert"].as_u64() {
        assert!(first["on_target"][e as usize].as_bool().unwrap());
    }
    let at = demos.join(first["frame"].as_str().unwrap());
    assert!(at.join("camK.npy").exists());
    // Beside the frame, the decision as a Stage-2 sample (`train --stage 2 --demonstrations`):
    // the same candidates, the expert's pick as its target.
    let features: serde_json::Value =
        serde_json::from_slice(&std::fs::read(at.join("stage2.json")).unwrap()).unwrap();
    assert!(at.join("stage2.safetensors").exists());
    let index = &features;
    assert_eq!(index["frames"].as_array().unwrap().len(), 1);
    assert_eq!(
        index["frames"][0]["candidate_objects"]
            .as_array()
            .unwrap()
            .len(),
        k
    );
    assert_eq!(index["samples"][0]["expert"], first["expert"]);
    assert_eq!(
        index["samples"][0]["instruction"]["text"],
        first["instruction"]
    );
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
    // The oracle on the repository's label cache: it runs and says so; the cache is the
    // oracle's, and a folder that is not there is named.
    let cache = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/label-cache");
    let cache = cache.to_str().unwrap();
    let mut cached = args("oracle");
    cached.extend(["--label-cache", cache]);
    let o = mmgrasp(&cached);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["label_cache"], cache);
    let mut bad = args("random");
    bad.extend(["--label-cache", cache]);
    let o = mmgrasp(&bad);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--policy oracle"));
    let mut bad = args("oracle");
    bad.extend(["--label-cache", "/no/such/cache"]);
    let o = mmgrasp(&bad);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("/no/such/cache: no such folder"));
}

/// `mmgrasp sim --policy mmgrasp`: the shipped models in the loop (instruction, the front
/// camera's frame, the semantic branch's choice among candidates the arm's planner accepts),
/// seeded.
#[test]
fn sim_runs_the_shipped_models_as_its_policy_deterministically() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |out: &std::path::Path| {
        let o = mmgrasp(&sim_args("mmgrasp", out));
        assert!(
            o.status.success(),
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        let read = |name: &str| -> serde_json::Value {
            serde_json::from_slice(&std::fs::read(out.join(name)).unwrap()).unwrap()
        };
        (read("summary.json"), read("trial_0003.json"))
    };
    let (summary, trial) = run(&tmp.path().join("a"));
    assert_eq!(summary["policy"], "mmgrasp");
    assert_eq!(summary["planned_candidates"], true);
    assert_eq!(summary["candidate_order"], "likely-boxes-by-hold");
    // The front camera alone by default.
    assert!(summary.get("all_cameras").is_none(), "{summary}");
    assert_eq!(summary["trials"], 1);
    // Every action aimed at an object of the scene.
    let ids: Vec<&serde_json::Value> = trial["object_ids"].as_array().unwrap().iter().collect();
    let actions = trial["actions"].as_array().unwrap();
    assert!(!actions.is_empty());
    for a in actions {
        assert!(ids.contains(&&a["aimed_id"]), "{a}");
        // ... with the grasp it tried, in the base frame (z up, the table top at 0): on an
        // object on the table, a unit approach.
        let g = &a["grasp"];
        assert!(g["rank"].as_u64().is_some(), "{a}");
        let z = g["position_m"][2].as_f64().unwrap();
        assert!((-0.01..0.3).contains(&z), "{a}");
        let norm: f64 = (0..3)
            .map(|i| g["approach"][i].as_f64().unwrap().powi(2))
            .sum();
        assert!((norm - 1.0).abs() < 1e-6, "{a}");
    }
    // Same seed, same decisions and outcome.
    let (_, again) = run(&tmp.path().join("b"));
    assert_eq!(trial["actions"], again["actions"]);
    assert_eq!(trial["outcome"], again["outcome"]);
    // Every camera asked, their answers fused: it runs, says so, and aims at the scene's objects.
    let out = tmp.path().join("c");
    let mut a = sim_args("mmgrasp", &out);
    a.push("--all-cameras");
    let o = mmgrasp(&a);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["all_cameras"], true);
    let fused: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("trial_0003.json")).unwrap()).unwrap();
    for a in fused["actions"].as_array().unwrap() {
        assert!(ids.contains(&&a["aimed_id"]), "{a}");
    }
}

/// `mmgrasp predict` on a robot's files: the sample RGB-D frame with its camera file (base frame,
/// a Robotiq-2F-85-sized gripper with a TCP offset and z approach, a base-frame workspace), the same cloud as
/// PCD / NPY / PLY (same grasps), and the errors of wrong units, keys and frames.
#[test]
fn predict_from_sensor_files_in_camera_or_base_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let sample = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/sample");
    let s = |p: &std::path::Path| p.to_str().unwrap().to_string();
    let (depth, rgb, camera) = (
        sample.join("depth.png"),
        sample.join("rgb.png"),
        sample.join("camera.toml"),
    );
    let gripper = tmp.path().join("gripper.toml");
    std::fs::write(
        &gripper,
        "max_width_m = 0.085\nfinger_length_m = 0.05\ntcp_offset_m = 0.05\napproach_axis = \"z\"\n",
    )
    .unwrap();
    let (json, npy, png) = (
        tmp.path().join("g.json"),
        tmp.path().join("g.npy"),
        tmp.path().join("g.png"),
    );
    let run = |args: &[String]| {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        mmgrasp(&a)
    };
    let mut args: Vec<String> = [
        "predict",
        "--depth",
        &s(&depth),
        "--rgb",
        &s(&rgb),
        "--camera",
        &s(&camera),
    ]
    .map(String::from)
    .to_vec();
    args.extend(
        [
            "--frame",
            "base",
            "--gripper",
            &s(&gripper),
            "--workspace",
            "base:0.2,-0.4,-0.05,0.9,0.4,0.4",
        ]
        .map(String::from),
    );
    args.extend(
        [
            "--json",
            &s(&json),
            "--out",
            &s(&npy),
            "--picture",
            &s(&png),
        ]
        .map(String::from),
    );
    let o = run(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(r["frame"], "base");
    let grasps = r["grasps"].as_array().unwrap();
    assert!(!grasps.is_empty());
    for g in grasps {
        assert!(g["width_m"].as_f64().unwrap() <= 0.085 + 1e-12);
        let pose: Vec<Vec<f64>> = serde_json::from_value(g["pose"].clone()).unwrap();
        let approach: Vec<f64> = serde_json::from_value(g["approach"].clone()).unwrap();
        for i in 0..3 {
            assert!(
                (pose[i][2] - approach[i]).abs() < 1e-9,
                "z is the approach with approach_axis = z"
            );
        }
        // Inside the base-frame workspace.
        assert!(
            (0.2..=0.9).contains(&pose[0][3]) && (-0.4..=0.4).contains(&pose[1][3]),
            "{pose:?}"
        );
    }
    let rows = mmgrasp::geometry::GraspGroup::read_npy(&npy).unwrap();
    assert_eq!(rows.len(), grasps.len());
    assert!(
        (rows.grasps[0].translation.x - grasps[0]["position_m"][0].as_f64().unwrap()).abs() < 1e-9,
        "the .npy is in the base frame too"
    );
    assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");

    // The frame's cloud as PCD (binary), NPY and PLY: the same grasps from each.
    let cam =
        mmgrasp::sensor::camera::parse_camera("c", &std::fs::read_to_string(&camera).unwrap())
            .unwrap();
    let images =
        mmgrasp::sensor::rgbd::decode_images(&std::fs::read(&depth).unwrap(), None, None).unwrap();
    let mut pts = images.cloud(&cam).unwrap().cloud.points;
    let pcd = tmp.path().join("scan.pcd");
    let mut bytes = format!(
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary\n",
        n = pts.len()
    )
    .into_bytes();
    for p in &pts {
        for v in [p.x, p.y, p.z] {
            bytes.extend((v as f32).to_le_bytes());
        }
    }
    std::fs::write(&pcd, &bytes).unwrap();
    // The float32 points, as the PCD holds them, for the other formats.
    for p in pts.iter_mut() {
        *p = p.map(|v| f64::from(v as f32));
    }
    let ply = tmp.path().join("scan.ply");
    mmgrasp::data::mesh::write_ply(
        &ply,
        &mmgrasp::data::mesh::TriMesh {
            vertices: pts.clone(),
            faces: vec![],
        },
    )
    .unwrap();
    let cloud_npy = tmp.path().join("scan.npy");
    let arr = ndarray::Array2::from_shape_fn((pts.len(), 3), |(i, j)| pts[i][j]);
    ndarray_npy::write_npy(&cloud_npy, &arr).unwrap();
    let mut outputs = Vec::new();
    for (i, f) in [&pcd, &cloud_npy, &ply].iter().enumerate() {
        let out = tmp.path().join(format!("c{i}.npy"));
        let o = run(&[
            "predict",
            "--cloud",
            &s(f),
            "--out",
            &s(&out),
            "--picture",
            &s(&png),
            "--top",
            "20",
        ]
        .map(String::from));
        assert!(
            o.status.success(),
            "{}: {}",
            f.display(),
            String::from_utf8_lossy(&o.stderr)
        );
        outputs.push(
            mmgrasp::geometry::GraspGroup::read_npy(&out)
                .unwrap()
                .grasps,
        );
    }
    assert_eq!(outputs[0].len(), 20);
    assert_eq!(outputs[0], outputs[1], "PCD and NPY");
    assert_eq!(outputs[0], outputs[2], "PCD and PLY");

    // Errors that name the problem.
    let bad_unit = tmp.path().join("metres.toml");
    std::fs::write(
        &bad_unit,
        std::fs::read_to_string(&camera)
            .unwrap()
            .replace("depth_scale = 0.001", "depth_scale = 1.0"),
    )
    .unwrap();
    let typo = tmp.path().join("typo.toml");
    std::fs::write(
        &typo,
        std::fs::read_to_string(&camera)
            .unwrap()
            .replace("fx =", "fxx ="),
    )
    .unwrap();
    let cases: [(Vec<String>, &str); 4] = [
        (
            ["predict", "--depth", &s(&depth), "--camera", &s(&bad_unit)]
                .map(String::from)
                .to_vec(),
            "depth_scale = 0.001",
        ),
        (
            ["predict", "--depth", &s(&depth), "--camera", &s(&typo)]
                .map(String::from)
                .to_vec(),
            "unknown field `fxx`",
        ),
        (
            ["predict", "--cloud", &s(&pcd), "--frame", "base"]
                .map(String::from)
                .to_vec(),
            "base_from_camera",
        ),
        (
            ["predict", "--cloud", &s(&pcd), "--workspace", "0,0,0,1"]
                .map(String::from)
                .to_vec(),
            "expected 6",
        ),
    ];
    for (a, needle) in cases {
        let o = run(&a);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(needle), "{a:?}: {err}");
    }
}

/// `mmgrasp serve` as a process: it prints where it listens, answers `/health`, and stops.
#[test]
fn serve_command_listens_and_answers_health() {
    use std::io::BufRead;
    let mut child = Command::new(env!("CARGO_BIN_EXE_mmgrasp"))
        .args(["serve", "--addr", "127.0.0.1:0", "--max-concurrent", "1"])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let addr: std::net::SocketAddr = line
        .split("http://")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .unwrap_or_else(|| panic!("no address in {line:?}"))
        .parse()
        .unwrap();
    let (status, health) = loopback::request(addr, "GET", "/health", "text/plain", b"").unwrap();
    child.kill().unwrap();
    let _ = child.wait();
    assert_eq!(status, 200);
    assert_eq!(health["max_concurrent"], 1);
}

/// No grasp from below the support: on the sample frame (a table at z = 0 of the base frame) every
/// approach of `predict` descends or runs level by default, stays within a narrower cone when asked,
/// and widening the cone to 180° returns at least as many grasps.
#[test]
fn predict_keeps_approaches_within_the_cone_above_the_table() {
    let tmp = tempfile::tempdir().unwrap();
    let sample = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/sample");
    let s = |p: &std::path::Path| p.to_str().unwrap().to_string();
    let approaches = |cone: Option<&str>| -> Vec<[f64; 3]> {
        let json = tmp
            .path()
            .join(format!("cone{}.json", cone.unwrap_or("default")));
        let mut args = vec![
            "predict".to_string(),
            "--depth".into(),
            s(&sample.join("depth.png")),
            "--camera".into(),
            s(&sample.join("camera.toml")),
            "--frame".into(),
            "base".into(),
            "--top".into(),
            "500".into(),
            "--json".into(),
            s(&json),
            "--out".into(),
            s(&tmp.path().join("g.npy")),
            "--picture".into(),
            s(&tmp.path().join("g.png")),
        ];
        if let Some(c) = cone {
            args.extend(["--max-approach-deg".to_string(), c.to_string()]);
        }
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = mmgrasp(&a);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
        r["grasps"]
            .as_array()
            .unwrap()
            .iter()
            .map(|g| serde_json::from_value(g["approach"].clone()).unwrap())
            .collect()
    };
    // The fitted plane is within a few degrees of z = 0.
    let tilt = 3f64.to_radians().sin();
    let default = approaches(None);
    assert!(!default.is_empty());
    assert!(default.iter().all(|a| a[2] <= tilt), "{default:?}");
    let narrow = approaches(Some("45"));
    assert!(
        narrow.iter().all(|a| -a[2] >= (48f64).to_radians().cos()),
        "{narrow:?}"
    );
    assert!(narrow.len() <= default.len());
    let off = approaches(Some("180"));
    assert!(off.len() >= default.len());
}

/// A mask or a workspace only chooses where grasps may be: every grasp returned with either is
/// collision-free against the whole observed frame (the table outside the mask included), and its
/// fingers stay above the table plane found in the whole frame.
#[test]
fn masks_and_workspaces_keep_collisions_against_the_whole_frame() {
    use mmgrasp::geometry::workspace::fit_table_plane;
    use mmgrasp::service::{PredictRequest, Predictor, Scene};
    let sample = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/sample");
    let read = |f: &str| std::fs::read(sample.join(f)).unwrap();
    let camera = mmgrasp::sensor::camera::parse_camera(
        "camera",
        &std::fs::read_to_string(sample.join("camera.toml")).unwrap(),
    )
    .unwrap();
    let images =
        mmgrasp::sensor::rgbd::decode_images(&read("depth.png"), Some(&read("rgb.png")), None)
            .unwrap();
    let frame = images.cloud(&camera).unwrap();
    let observed = frame.cloud.points.clone();
    let table = fit_table_plane(&observed, 0).expect("the sample shows a table");
    // The mask: the pixels of points more than 1 cm above the table (the objects, no table).
    let mut mask = mmgrasp::data::image::Image {
        width: images.depth.width,
        height: images.depth.height,
        data: vec![0u8; images.depth.data.len()],
    };
    for (p, &px) in observed.iter().zip(&frame.pixels) {
        if table.height(p) > 0.01 {
            mask.data[px] = 255;
        }
    }
    let predictor = Predictor::load(None, None).unwrap();
    let gripper = mmgrasp::geometry::gripper_spec::GripperSpec::default();
    let check = |what: &str, req: PredictRequest| {
        let p = predictor.predict(&req).unwrap();
        let g = &p.camera_grasps;
        assert!(!g.is_empty(), "{what}: no grasp");
        let free = mmgrasp::net::collision::collision_mask_with(g, &observed, &gripper);
        let hits = free.iter().filter(|f| !**f).count();
        assert_eq!(
            hits,
            0,
            "{what}: {hits} of {} grasps meet the frame",
            g.len()
        );
    };
    let mut masked = images.clone();
    masked.mask = Some(mask);
    check(
        "mask",
        PredictRequest::new(Scene::Rgbd {
            images: masked,
            camera,
        }),
    );
    // The workspace: the base-frame box above the table top (z = 0 in the base frame) from 1 cm.
    let mut req = PredictRequest::new(Scene::Rgbd { images, camera });
    req.workspace = Some(
        mmgrasp::sensor::workspace::Workspace::parse("base:0.2,-0.4,0.01,0.9,0.4,0.4").unwrap(),
    );
    check("workspace", req);
}

/// `predict` writes only what was asked: nothing with no output flag, the report on standard
/// output with `--json -` (the summary on standard error), and a reader that goes away (`| head`)
/// neither panics it nor loses its files.
#[test]
fn predict_writes_only_what_was_asked() {
    let tmp = tempfile::tempdir().unwrap();
    let sample = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/sample");
    let s = |f: &str| sample.join(f).to_str().unwrap().to_string();
    let scene = [
        "predict".to_string(),
        "--depth".into(),
        s("depth.png"),
        "--camera".into(),
        s("camera.toml"),
    ];
    let run = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_mmgrasp"))
            .args(&scene)
            .args(extra)
            .current_dir(tmp.path())
            .output()
            .expect("binary runs")
    };
    let o = run(&["--json", "-"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).expect("stdout is the report");
    assert!(!r["grasps"].as_array().unwrap().is_empty());
    assert!(String::from_utf8_lossy(&o.stderr).contains("rank  score"));
    assert_eq!(
        std::fs::read_dir(tmp.path()).unwrap().count(),
        0,
        "no file written without --out / --picture / --json FILE"
    );
    // The reader closes the pipe before anything is written.
    let npy = tmp.path().join("g.npy");
    let mut child = Command::new(env!("CARGO_BIN_EXE_mmgrasp"))
        .args(&scene)
        .args(["--out", npy.to_str().unwrap()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    assert!(
        o.status.success(),
        "closed pipe: {:?} {}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(!mmgrasp::geometry::GraspGroup::read_npy(&npy)
        .unwrap()
        .is_empty());
}

/// `mmgrasp predict --json -` on docs/sample with its segmentation, for `text`.
fn ask_sample(text: &str) -> serde_json::Value {
    let sample = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/sample");
    let o = mmgrasp(&[
        "predict",
        "--rgbd",
        sample.to_str().unwrap(),
        "--segmentation",
        sample.join("label.png").to_str().unwrap(),
        "--text",
        text,
        "--json",
        "-",
    ]);
    assert!(
        o.status.success(),
        "{text}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

/// docs/sample's answers that are no grasp: the blue plate lies flat under the pink can, so it is
/// found with no grasp on it (and none on another object is returned); nonsense names nothing
/// to ground and is "not found" whatever the threshold; the banana is not there and is "not found"
/// at the shipped threshold. With the segmentation every object reports the label it lies on.
#[test]
fn sample_answers_without_a_grasp_name_why() {
    let ask = ask_sample;
    let warned = |r: &serde_json::Value, what: &str| {
        r["warnings"]
            .as_array()
            .unwrap()
            .iter()
            .any(|w| w.as_str().unwrap().contains(what))
    };
    // docs/sample/objects.json: the blue plate is label 34.
    let plate = ask("give me the blue plate");
    let i = &plate["instruction"];
    assert_eq!(i["ungraspable"], true, "{i}");
    assert_eq!(i["not_found"], false);
    assert!(plate["grasps"].as_array().unwrap().is_empty());
    let chosen = i["object_index"].as_u64().unwrap() as usize;
    assert_eq!(i["objects"][chosen]["segment"], 34);
    assert_eq!(i["objects"][chosen]["candidates"], 0);
    assert!(warned(&plate, "no grasp returned"), "{plate}");
    let nonsense = ask("xyzzy frobnicate");
    let i = &nonsense["instruction"];
    assert_eq!(i["not_found"], true, "{i}");
    assert_eq!(i["nothing_to_ground"], true);
    assert!(nonsense["grasps"].as_array().unwrap().is_empty());
    assert!(warned(&nonsense, "names no object"), "{nonsense}");
    let banana = ask("give me the banana");
    let i = &banana["instruction"];
    assert_eq!(i["not_found"], true, "{i}");
    assert!(i.get("nothing_to_ground").is_none());
    assert!(i["none_probability"].as_f64().unwrap() > 0.9, "{i}");
    assert!(banana["grasps"].as_array().unwrap().is_empty());
    assert!(warned(&banana, "no object in view fits"), "{banana}");
    // An answer with a grasp says neither.
    let mug = ask("grasp the orange mug");
    assert_eq!(mug["instruction"]["ungraspable"], false);
    assert!(mug["instruction"].get("nothing_to_ground").is_none());
    assert!(!mug["grasps"].as_array().unwrap().is_empty());
}

/// docs/sample (the simulation's front camera; its objects in docs/sample/objects.json, its
/// segmentation in label.png): an instruction for an object in view grounds on it (grasp 0's
/// segment label), one naming nothing in view answers "not found" with no grasp. The
/// instructions are the ones a user tried on this frame (issue 16) and the same kinds for the
/// other objects; a found object without any grasp on it (the blue plate, flat under the pink
/// can) is right when it is answered as ungraspable. All 8 since 2026-12-25 (thirty-second
/// session: "the pink cylinder" reached the pink can once the colour's floor fell to 1e-4); 7 the
/// session before, 5 on 2026-12-24 and 2 before. "give me the pen" joined in the thirty-fourth
/// session, with the second nearest category's rule.
#[test]
fn sample_instructions_go_to_their_object_or_are_not_found() {
    let sample = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/sample");
    let objects: Vec<serde_json::Value> =
        serde_json::from_slice(&std::fs::read(sample.join("objects.json")).unwrap()).unwrap();
    let label = |category: &str, colour: &str| -> u64 {
        objects
            .iter()
            .find(|o| o["category"] == category && o["colour"] == colour)
            .unwrap_or_else(|| panic!("no {colour} {category} in {objects:?}"))["label"]
            .as_u64()
            .unwrap()
    };
    let cases: Vec<(&str, Option<u64>)> = vec![
        ("pick up the pink cylinder", Some(label("can", "pink"))),
        ("give me the blue plate", Some(label("plate", "blue"))),
        ("grasp the orange mug", Some(label("mug", "orange"))),
        ("pick up the white can", Some(label("can", "white"))),
        ("hand me the drill", Some(label("drill", "green"))),
        ("give me the banana", None),
        // No marker in view; its second nearest category, mug (0.42), is below
        // `nearest_name::SECOND_MIN_SIMILARITY`, so it is not asked.
        ("give me the pen", None),
        ("grasp a yellow object", None),
        ("xyzzy frobnicate", None),
    ];
    let mut wrong = Vec::new();
    for (text, want) in &cases {
        let r = ask_sample(text);
        // A held-out request verb is also asked with a training one (`mmgrasp_semantic::request`).
        let verb = r["instruction"]["training_verb"].as_str();
        assert_eq!(
            verb,
            (*text == "hand me the drill").then_some("give me the drill"),
            "{text}"
        );
        let not_found = r["instruction"]["not_found"].as_bool().unwrap();
        // An object found without any grasp on it is answered as that object, with no grasp.
        let got = match r["instruction"]["ungraspable"].as_bool().unwrap() {
            true => {
                assert!(r["grasps"].as_array().unwrap().is_empty(), "{text}");
                let i = r["instruction"]["object_index"].as_u64().unwrap() as usize;
                r["instruction"]["objects"][i]["segment"].as_u64()
            }
            false => r["grasps"][0]["segment"].as_u64(),
        };
        match want {
            Some(l) if not_found || got != Some(*l) => wrong.push(format!(
                "{text:?}: grasp on {got:?} (not found: {not_found}), want {l}"
            )),
            None if !not_found => wrong.push(format!("{text:?}: grasp on {got:?}, want not found")),
            None => assert!(r["grasps"].as_array().unwrap().is_empty(), "{text}"),
            _ => {}
        }
    }
    assert!(wrong.is_empty(), "{wrong:#?}");
}
