//! Grasp-by-grasp parity with graspnetAPI 1.2.11 on cases aimed at the protocol's boundaries:
//! frames of analytic objects (spheres, capsules, thin plates, boxes, cylinders; standing, lying,
//! rolled onto an edge, a few mm apart) with grasps whose fingers graze the table or a neighbour,
//! whose inner region holds about the ten points of the emptiness threshold, NMS pairs at its
//! thresholds and tied scores. The inputs and the official results were written by
//! `scripts/reference/differential.py fixtures` from a run of the real tool (`fixtures/differential`).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use mmgrasp_data::Camera;
use mmgrasp_eval::{
    evaluate_dataset, read_grasp_log, EvalOptions, EvalRequest, GraspLog, Judged, JudgedGrasp,
};
use serde::Deserialize;

fn fixture_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/differential")
}

/// One line of `official.jsonl`: a grasp judged alone, or a frame's protocol result.
#[derive(Deserialize)]
struct Official {
    scene: u32,
    row: Option<usize>,
    kind: Option<String>,
    object_id: Option<u32>,
    score: Option<f64>,
    collision: Option<bool>,
    empty: Option<bool>,
    #[serde(default)]
    collides_with: Vec<String>,
    protocol: Option<OfficialFrame>,
}

#[derive(Deserialize)]
struct OfficialFrame {
    ap: f64,
    #[serde(rename = "ap_0.8")]
    ap_08: f64,
    #[serde(rename = "ap_0.4")]
    ap_04: f64,
    kept: usize,
}

fn official() -> Vec<Official> {
    std::fs::read_to_string(fixture_dir().join("official.jsonl"))
        .expect("fixtures/differential/official.jsonl")
        .lines()
        .map(|l| serde_json::from_str(l).expect("fixture line"))
        .collect()
}

fn scenes(official: &[Official]) -> Vec<u32> {
    let mut s: Vec<u32> = official.iter().map(|o| o.scene).collect();
    s.dedup();
    s
}

fn request(log: &Path, judged: Judged, scenes: Vec<u32>) -> EvalRequest {
    let dir = fixture_dir();
    EvalRequest {
        root: dir.join("root"),
        dump: dir.join("dump"),
        camera: Camera::Realsense,
        scenes,
        options: EvalOptions::default(),
        cache_dir: None,
        progress: false,
        grasp_log: Some(GraspLog {
            path: log.into(),
            judged,
        }),
    }
}

#[test]
fn every_grasp_scores_as_graspnetapi_scores_it() {
    let official = official();
    let tmp = tempfile::tempdir().unwrap();
    let log = tmp.path().join("each.jsonl");
    evaluate_dataset(&request(&log, Judged::EachGrasp, scenes(&official))).unwrap();
    let ours: HashMap<(u32, usize), JudgedGrasp> = read_grasp_log(&log)
        .unwrap()
        .into_iter()
        .map(|g| ((g.scene, g.row.expect("each-grasp rows")), g))
        .collect();
    let mut compared = 0;
    let mut wrong = Vec::new();
    for o in official.iter().filter(|o| o.row.is_some()) {
        let key = (o.scene, o.row.unwrap());
        let m = &ours[&key];
        compared += 1;
        if Some(m.object_id) != o.object_id
            || Some(m.score) != o.score
            || Some(m.collision) != o.collision
            || Some(m.empty) != o.empty
        {
            wrong.push(format!(
                "scene {} row {} ({}): official object {:?} score {:?} collision {:?} empty {:?} \
                 (touches {:?}); mmgrasp object {} score {} collision {} empty {}",
                key.0,
                key.1,
                o.kind.as_deref().unwrap_or("?"),
                o.object_id,
                o.score,
                o.collision,
                o.empty,
                o.collides_with,
                m.object_id,
                m.score,
                m.collision,
                m.empty
            ));
        }
    }
    assert!(compared >= 250, "only {compared} fixture grasps");
    assert!(
        wrong.is_empty(),
        "{} of {compared} grasps differ:\n{}",
        wrong.len(),
        wrong.join("\n")
    );
}

#[test]
fn every_frame_gives_the_official_ap() {
    let official = official();
    let tmp = tempfile::tempdir().unwrap();
    let log = tmp.path().join("protocol.jsonl");
    let out = evaluate_dataset(&request(&log, Judged::Protocol, scenes(&official))).unwrap();
    let kept = read_grasp_log(&log).unwrap();
    for o in &official {
        let Some(p) = &o.protocol else { continue };
        let scene = out.scenes.iter().find(|s| s.scene == o.scene).unwrap();
        let frame = &scene.frames[0].summary;
        for (ours, theirs, what) in [
            (frame.ap, p.ap, "AP"),
            (frame.ap_08, p.ap_08, "AP0.8"),
            (frame.ap_04, p.ap_04, "AP0.4"),
        ] {
            assert!(
                (ours - theirs).abs() < 1e-9,
                "scene {}: {what} {ours} vs official {theirs}",
                o.scene
            );
        }
        let n = kept.iter().filter(|g| g.scene == o.scene).count();
        assert_eq!(
            n, p.kept,
            "scene {}: grasps kept after NMS and top-K",
            o.scene
        );
    }
}

/// The fixture keeps cases on both sides of each boundary it is meant to guard.
#[test]
fn the_fixture_covers_both_sides_of_each_boundary() {
    let official = official();
    let grasps: Vec<&Official> = official.iter().filter(|o| o.row.is_some()).collect();
    let count = |f: &dyn Fn(&Official) -> bool| grasps.iter().filter(|o| f(o)).count();
    let kind = |o: &Official, k: &str| o.kind.as_deref() == Some(k);
    let table_hit = |o: &Official| o.collides_with.iter().any(|c| c == "table");
    let neighbour_hit = |o: &Official| {
        o.collides_with.iter().any(|c| c.starts_with("object"))
            && o.collision == Some(true)
            && o.empty == Some(false)
    };
    let sides = [
        (
            "fingers on the table",
            count(&|o| kind(o, "table") && table_hit(o)),
        ),
        (
            "fingers just above the table",
            count(&|o| kind(o, "table") && !table_hit(o)),
        ),
        (
            "touching a neighbour",
            count(&|o| kind(o, "neighbour") && neighbour_hit(o)),
        ),
        (
            "clear of a neighbour",
            count(&|o| kind(o, "neighbour") && o.collision == Some(false)),
        ),
        (
            "empty",
            count(&|o| kind(o, "empty") && o.empty == Some(true)),
        ),
        (
            "lifted but not empty",
            count(&|o| kind(o, "empty") && o.empty == Some(false)),
        ),
        ("holding", count(&|o| o.score.unwrap_or(-1.0) > 0.0)),
    ];
    for (what, n) in sides {
        assert!(n >= 3, "the fixture has {n} cases '{what}'");
    }
}
