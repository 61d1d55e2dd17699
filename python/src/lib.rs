//! `mmgrasp._native`: the Rust side of the Python package (`python/mmgrasp`). numpy arrays in,
//! the same [`mmgrasp::service::Predictor`] as `mmgrasp predict` and `mmgrasp serve`, numpy
//! arrays out; the GIL is released while a prediction or an evaluation runs.
//!
//! | file | what |
//! |---|---|
//! | [`predictor`] | `Predictor`: the models, loaded once; `predict`, `predict_rgbd` |
//! | [`result`] | `GraspResult`: the answer as numpy arrays, JSON, gripper meshes, a picture |
//! | [`arrays`] | numpy → checked Rust inputs (shapes, dtypes), errors naming the argument |
//! | [`files`] | the readers of the CLI (clouds, depth, RGB, camera files) for Python |
//! | [`eval`] | the GraspNet-1Billion evaluator behind `mmgrasp.GraspNetEval` |
//! | [`errors`] | Rust errors → Python exceptions with the CLI's messages |

use pyo3::prelude::*;

mod arrays;
mod errors;
mod eval;
mod files;
mod predictor;
mod result;

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<predictor::Predictor>()?;
    m.add_class::<result::GraspResult>()?;
    m.add_function(wrap_pyfunction!(files::read_cloud, m)?)?;
    m.add_function(wrap_pyfunction!(files::read_depth, m)?)?;
    m.add_function(wrap_pyfunction!(files::read_rgb, m)?)?;
    m.add_function(wrap_pyfunction!(files::read_camera, m)?)?;
    m.add_function(wrap_pyfunction!(eval::eval_scenes, m)?)?;
    m.add("DEFAULT_TOP_K", mmgrasp::service::DEFAULT_TOP_K)?;
    m.add(
        "DEFAULT_MAX_APPROACH_DEG",
        mmgrasp::geometry::approach_cone::DEFAULT_MAX_APPROACH_DEG,
    )?;
    m.add("EVAL_TOP_K", mmgrasp::eval::protocol::TOP_K)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
