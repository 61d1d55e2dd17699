//! The CLI's readers for Python: the same formats, checks and messages as `mmgrasp predict`.

use std::path::PathBuf;

use mmgrasp::sensor::error::read_bounded;
use mmgrasp::sensor::limits::MAX_IMAGE_BYTES;
use mmgrasp::sensor::rgbd::decode_images;
use mmgrasp::sensor::SensorError;
use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{self, invalid};

/// Points (N, 3) and their colours (N, 3) if the file has them.
type Cloud<'py> = (Bound<'py, PyArray2<f64>>, Option<Bound<'py, PyArray2<u8>>>);

/// Reads a point cloud (PLY, PCD, `.npy`): `(points (N, 3) float64 m, colors (N, 3) uint8 or
/// None)`. NaN points are kept (organised clouds): `predict(..., drop_non_finite=True)` drops them.
#[pyfunction]
pub fn read_cloud<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Cloud<'py>> {
    let c = py
        .detach(|| mmgrasp::sensor::cloud::read_cloud(&path))
        .map_err(errors::sensor)?;
    let n = c.points.len();
    let p: Vec<f64> = c.points.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
    let points = Array2::from_shape_vec((n, 3), p).expect("3 per point");
    let colors = c.colors.map(|c| {
        Array2::from_shape_vec((n, 3), c.into_iter().flatten().collect())
            .expect("3 per colour")
            .into_pyarray(py)
    });
    Ok((points.into_pyarray(py), colors))
}

/// Reads a depth image as `mmgrasp predict --depth` does: a 16-bit PNG or a uint16 `.npy` →
/// (H, W) uint16 in the camera's unit; a float `.npy` → (H, W) float64 metres (0 = no reading).
#[pyfunction]
pub fn read_depth(py: Python<'_>, path: PathBuf) -> PyResult<Py<PyAny>> {
    let bytes = read_bounded(&path, MAX_IMAGE_BYTES).map_err(errors::sensor)?;
    let images = decode_images(&bytes, None, None)
        .map_err(|e| invalid(&path.display().to_string(), e.message))?;
    let d = images.depth;
    let shape = (d.height as usize, d.width as usize);
    Ok(match images.depth_unit_m {
        None => Array2::from_shape_vec(shape, d.data)
            .expect("one reading a pixel")
            .into_pyarray(py)
            .into_any()
            .unbind(),
        Some(unit) => {
            Array2::from_shape_vec(shape, d.data.iter().map(|&v| f64::from(v) * unit).collect())
                .expect("one reading a pixel")
                .into_pyarray(py)
                .into_any()
                .unbind()
        }
    })
}

/// Reads an RGB PNG (8-bit RGB or RGBA) → (H, W, 3) uint8.
#[pyfunction]
pub fn read_rgb(py: Python<'_>, path: PathBuf) -> PyResult<Py<PyAny>> {
    let bytes = read_bounded(&path, MAX_IMAGE_BYTES).map_err(errors::sensor)?;
    let img = mmgrasp::data::image::parse_rgb(&bytes)
        .map_err(|e| errors::sensor(SensorError::decode(path.display().to_string(), e)))?;
    Ok(
        Array3::from_shape_vec((img.height as usize, img.width as usize, 3), img.data)
            .expect("3 bytes a pixel")
            .into_pyarray(py)
            .into_any()
            .unbind(),
    )
}

/// Reads and checks a camera file (TOML / JSON / ROS camera_info YAML, `mmgrasp predict --camera`) → a dict of
/// `predict_rgbd`'s keywords: `K` (3, 3), `depth_scale`, `min_depth`, `max_depth`,
/// `base_from_camera` (4, 4) or None, and the image `width`, `height`.
#[pyfunction]
pub fn read_camera(py: Python<'_>, path: PathBuf) -> PyResult<Bound<'_, PyDict>> {
    let input = path.display().to_string();
    let file = mmgrasp::sensor::camera::read_camera_file(&path).map_err(errors::sensor)?;
    let c = file.check(&input).map_err(errors::sensor)?;
    let d = PyDict::new(py);
    let k = c.intrinsics.matrix();
    let k = Array2::from_shape_fn((3, 3), |(r, col)| k[(r, col)]);
    d.set_item("K", k.into_pyarray(py))?;
    // The file's own numbers where it has them: predict_rgbd then builds the camera the CLI builds,
    // to the bit (a depth scale or a hand-eye matrix rebuilt from the checked camera would not be).
    d.set_item(
        "depth_scale",
        file.depth_scale.unwrap_or(1.0 / c.factor_depth),
    )?;
    d.set_item("min_depth", c.depth_range.0)?;
    d.set_item(
        "max_depth",
        c.depth_range.1.is_finite().then_some(c.depth_range.1),
    )?;
    let base = file
        .base_from_camera
        .map(|m| Array2::from_shape_fn((4, 4), |(r, col)| m[r][col]).into_pyarray(py));
    d.set_item("base_from_camera", base)?;
    d.set_item("width", c.size.0)?;
    d.set_item("height", c.size.1)?;
    Ok(d)
}
