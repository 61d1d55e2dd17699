//! Parity with graspnetAPI 1.2.11 on the two-box scene of `shared/oracle/graspnetapi-box`
//! (inputs and outputs of the official evaluator; see that folder's README).

use std::path::PathBuf;
use std::sync::Arc;

use mmgrasp_eval::table::table_in_camera;
use mmgrasp_eval::{evaluate_frame, EvalObject, EvalOptions, FrameScene};
use mmgrasp_geometry::contact::ContactOptions;
use mmgrasp_geometry::force_closure::grasp_friction_score;
use mmgrasp_geometry::{Grasp, GraspGroup, Matrix4, OutOfGrid, Point3, Sdf, Vector3};
use nalgebra::Unit;
use ndarray::{Array1, Array2, Array3};
use ndarray_npy::NpzReader;

fn oracle_dir() -> PathBuf {
    let dir = std::env::var_os("MMGRASP_ORACLE_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/oracle/graspnetapi-box")
        });
    assert!(
        dir.join("golden_eval_grasp.npz").exists(),
        "oracle files not found in {} (set MMGRASP_ORACLE_DIR)",
        dir.display()
    );
    dir
}

struct Golden {
    poses: Vec<Matrix4<f64>>,
    model: Vec<Point3<f64>>,
    table: Vec<Point3<f64>>,
    grasps_in: GraspGroup,
    kept: Array2<f64>,
    scores: Array1<f64>,
    acc: Array2<f64>,
}

fn points(a: &Array2<f64>) -> Vec<Point3<f64>> {
    a.rows()
        .into_iter()
        .map(|r| Point3::new(r[0], r[1], r[2]))
        .collect()
}

fn golden() -> Golden {
    let dir = oracle_dir();
    let mut npz =
        NpzReader::new(std::fs::File::open(dir.join("golden_eval_grasp.npz")).unwrap()).unwrap();
    let poses: Array3<f64> = npz.by_name("poses_cam").unwrap();
    let poses = (0..poses.shape()[0])
        .map(|i| Matrix4::from_fn(|r, c| poses[(i, r, c)]))
        .collect();
    let grasps_in: Array2<f64> = npz.by_name("grasps_in").unwrap();
    Golden {
        poses,
        model: points(&npz.by_name("model_pts").unwrap()),
        table: points(&npz.by_name("table_cam").unwrap()),
        grasps_in: GraspGroup::from_array(&grasps_in, &dir).unwrap(),
        kept: npz.by_name("grasps_kept").unwrap(),
        scores: npz.by_name("scores").unwrap(),
        acc: npz.by_name("acc").unwrap(),
    }
}

fn box_object(options: &EvalOptions) -> Arc<EvalObject> {
    let sdf = Sdf::read_text(&oracle_dir().join("textured.sdf"), options.out_of_grid).unwrap();
    Arc::new(EvalObject::from_model_points(0, &golden().model, sdf))
}

fn scene(g: &Golden, options: &EvalOptions) -> FrameScene {
    let obj = box_object(options);
    FrameScene {
        objects: vec![obj.clone(), obj],
        poses: g.poses.clone(),
        table: g.table.clone(),
    }
}

#[test]
fn kept_grasps_scores_and_precision_match_exactly() {
    let g = golden();
    let options = EvalOptions::default();
    let eval = evaluate_frame(&g.grasps_in, &scene(&g, &options), &options);
    assert_eq!(eval.grasps.len(), g.kept.nrows(), "number of kept grasps");
    for (i, e) in eval.grasps.iter().enumerate() {
        let row = e.grasp.to_row();
        for (j, v) in row.iter().enumerate() {
            assert_eq!(*v, g.kept[(i, j)], "kept grasp {i} column {j}");
        }
        assert_eq!(e.score, g.scores[i], "score of kept grasp {i}");
    }
    for k in 0..50 {
        for f in 0..6 {
            assert_eq!(eval.precision.0[k][f], g.acc[(k, f)], "acc[{k}][{f}]");
        }
    }
    let round3 = |x: f64| (x * 100.0 * 1000.0).round() / 1000.0;
    assert_eq!(round3(eval.precision.ap()), 24.521);
    assert_eq!(round3(eval.precision.ap_08()), 30.63);
    assert_eq!(round3(eval.precision.ap_04()), 21.069);
}

#[test]
fn deterministic_options_agree_on_the_oracle_scene() {
    let g = golden();
    let options = EvalOptions::deterministic();
    let eval = evaluate_frame(&g.grasps_in, &scene(&g, &options), &options);
    let scores: Vec<f64> = eval.grasps.iter().map(|e| e.score).collect();
    assert_eq!(scores, g.scores.to_vec());
}

#[test]
fn table_slab_matches_the_official_points() {
    let g = golden();
    let cam_to_table = Matrix4::new(
        1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.6, 0.0, 0.0, 0.0, 1.0,
    );
    let ours = table_in_camera(&cam_to_table, &Matrix4::identity()).unwrap();
    assert_eq!(ours.len(), g.table.len());
    for (a, b) in ours.iter().zip(&g.table) {
        assert!((a - b).norm() < 1e-12, "{a} vs {b}");
    }
}

/// `force_closure_sweep` of results.json: a grasp of width 0.1 at the box centre line, its closing axis
/// tilted θ about the vertical approach; official score per θ.
#[test]
fn force_closure_sweep_matches() {
    let sdf = Sdf::read_text(&oracle_dir().join("textured.sdf"), OutOfGrid::default()).unwrap();
    let sweep = [
        (0, 0.2),
        (5, 0.2),
        (10, 0.2),
        (15, 0.4),
        (20, 0.4),
        (25, 0.6),
        (30, 0.6),
        (35, 0.8),
        (40, 1.0),
        (50, 1.2),
        (60, 0.6),
        (80, 0.2),
    ];
    for (deg, expected) in sweep {
        let t = f64::from(deg).to_radians();
        let axis = Unit::new_normalize(Vector3::new(-t.sin(), t.cos(), 0.0));
        let score = grasp_friction_score(
            &sdf,
            &Point3::new(0.0, 0.0, 0.02),
            &axis,
            0.1,
            ContactOptions::default(),
        );
        assert_eq!(score, expected, "tilt {deg}°");
    }
}

/// `collision_cases` of results.json, on box 0 of the scene (top face at camera z = 0.5).
#[test]
fn collision_cases_match() {
    let g = golden();
    let options = EvalOptions::default();
    let sc = scene(&g, &options);
    let top = g.grasps_in.grasps[0];
    let case = |width: f64, z: f64| {
        let mut grasp: Grasp = top;
        grasp.width = width;
        grasp.translation.z = z;
        evaluate_frame(&GraspGroup::new(vec![grasp]), &sc, &options).grasps[0]
    };
    let good = case(0.06, 0.5);
    assert!(
        !good.collision && !good.empty && good.score == 0.2,
        "{good:?}"
    );
    let narrow = case(0.03, 0.5);
    assert!(
        narrow.collision && !narrow.empty && narrow.score == -1.0,
        "{narrow:?}"
    );
    let deep = case(0.06, 0.525);
    assert!(
        deep.collision && !deep.empty && deep.score == -1.0,
        "{deep:?}"
    );
    let above = case(0.06, 0.45);
    assert!(
        above.collision && above.empty && above.score == -1.0,
        "{above:?}"
    );
}
