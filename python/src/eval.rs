//! The evaluator behind `mmgrasp.GraspNetEval` (python/mmgrasp/graspnet_eval.py): whole scenes of
//! a GraspNet-layout dataset, scored as graspnetAPI 1.2.11 scores them, with the GIL released.

use std::path::PathBuf;

use mmgrasp::data::Camera;
use mmgrasp::eval::protocol::{PRECISION_FRICTIONS, TOP_K};
use mmgrasp::eval::{evaluate_dataset, EvalOptions, EvalRequest, GraspLog, Judged, JudgedGrasp};
use mmgrasp::geometry::grasp::GRASP_COLUMNS;
use mmgrasp::geometry::reference_sort::numpy_argsort;
use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3};
use pyo3::prelude::*;

use crate::errors::{self, invalid};

/// What `eval_grasp` kept of one frame, as `GraspNetEval.eval_scene(return_list=True)` returns
/// it: the grasps (n, 17) sorted by predicted score (numpy's argsort of the negated scores), their
/// friction scores (n,) and collision-or-empty flags (n,).
type FrameLists<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
);

/// One scene: precision@k of each frame `(frames, 50, 6)`, the frames whose prediction file was
/// missing, and with `judged` the kept grasps of each frame.
type SceneOut<'py> = (
    Bound<'py, PyArray3<f64>>,
    usize,
    Option<Vec<FrameLists<'py>>>,
);

fn frame_lists<'py>(py: Python<'py>, kept: Vec<&JudgedGrasp>) -> FrameLists<'py> {
    let negated: Vec<f64> = kept.iter().map(|g| -g.grasp[0]).collect();
    let grasps: Vec<&JudgedGrasp> = numpy_argsort(&negated).iter().map(|&i| kept[i]).collect();
    let rows: Vec<f64> = grasps.iter().flat_map(|g| g.grasp).collect();
    (
        Array2::from_shape_vec((grasps.len(), GRASP_COLUMNS), rows)
            .expect("17 columns a grasp")
            .into_pyarray(py),
        Array1::from_iter(grasps.iter().map(|g| g.score)).into_pyarray(py),
        Array1::from_iter(grasps.iter().map(|g| g.collision)).into_pyarray(py),
    )
}

/// Scores `scene_ids` of the dataset at `root` against the dump folder `dump`
/// (`scene_%04d/<camera>/%04d.npy`): per scene, the `(frames, 50, 6)` precision matrices (rows
/// k = 1..50, columns μ = 0.2..1.2) graspnetAPI's `eval_scene` returns, the count of frames
/// without a prediction file (scored zero), and with `judged` what each frame kept.
#[pyfunction]
#[pyo3(signature = (root, camera, dump, scene_ids, *, judged=false, progress=false))]
pub fn eval_scenes<'py>(
    py: Python<'py>,
    root: PathBuf,
    camera: &str,
    dump: PathBuf,
    scene_ids: Vec<u32>,
    judged: bool,
    progress: bool,
) -> PyResult<Vec<SceneOut<'py>>> {
    let camera: Camera = camera.parse().map_err(|m: String| invalid("camera", m))?;
    let log_dir = tempfile::tempdir()?;
    let req = EvalRequest {
        root,
        dump,
        camera,
        scenes: scene_ids.clone(),
        options: EvalOptions::default(),
        cache_dir: None,
        progress,
        grasp_log: judged.then(|| GraspLog {
            path: log_dir.path().join("judged.jsonl"),
            judged: Judged::Protocol,
        }),
    };
    let out = py
        .detach(|| evaluate_dataset(&req))
        .map_err(|e| errors::any(e.into()))?;
    let mut scenes = Vec::with_capacity(scene_ids.len());
    for id in scene_ids {
        let s = out
            .scenes
            .iter()
            .find(|s| s.scene == id)
            .ok_or_else(|| invalid("scene_ids", format!("scene {id} was not evaluated")))?;
        let frames = s.precision.len();
        let flat: Vec<f64> = s
            .precision
            .iter()
            .flat_map(|m| m.0.iter().flatten().copied())
            .collect();
        let acc = Array3::from_shape_vec((frames, TOP_K, PRECISION_FRICTIONS.len()), flat)
            .expect("a 50 x 6 matrix a frame");
        let lists = judged.then(|| {
            (0..frames)
                .map(|f| frame_lists(py, s.grasps.iter().filter(|g| g.frame == f).collect()))
                .collect()
        });
        scenes.push((acc.into_pyarray(py), s.missing_predictions, lists));
    }
    Ok(scenes)
}
