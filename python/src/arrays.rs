//! numpy arrays (or anything `numpy.asarray` takes) → checked Rust inputs. Each error names the
//! argument and says what shape and dtype it found; values are copied, so the caller's array may
//! change once the call returns.

use mmgrasp::data::image::{DepthImage, Image, LabelImage, RgbImage};
use mmgrasp::geometry::Point3;
use mmgrasp::sensor::depth_npy::depth_from_metres;
use mmgrasp::sensor::{PointCloud, SensorError};
use numpy::PyReadonlyArrayDyn;
use pyo3::prelude::*;

use crate::errors::{self, invalid};

/// An array and what it is, for messages.
struct Array<'py> {
    array: Bound<'py, PyAny>,
    shape: Vec<usize>,
    /// numpy's dtype kind: `f` float, `u` / `i` integer, `b` bool.
    kind: char,
    dtype: String,
}

impl<'py> Array<'py> {
    fn of(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Self> {
        let py = obj.py();
        let array = py
            .import("numpy")?
            .call_method1("asarray", (obj,))
            .map_err(|e| invalid(name, format!("not an array: {e}")))?;
        let dtype = array.getattr("dtype")?;
        let kind: String = dtype.getattr("kind")?.extract()?;
        Ok(Self {
            shape: array.getattr("shape")?.extract()?,
            kind: kind.chars().next().unwrap_or('?'),
            dtype: dtype.str()?.to_string(),
            array,
        })
    }

    fn describe(&self) -> String {
        format!("{:?} {}", self.shape, self.dtype)
    }

    /// The values as `T` (numpy converts them), row-major.
    fn values<T: numpy::Element + Copy>(&self, dtype: &str) -> PyResult<Vec<T>> {
        let converted = self.array.call_method1("astype", (dtype,))?;
        let a: PyReadonlyArrayDyn<'_, T> = converted.extract()?;
        Ok(a.as_array().iter().copied().collect())
    }
}

/// Pixels of an `[H, W]` image as (width, height).
fn image_size(name: &str, a: &Array<'_>) -> PyResult<(u32, u32)> {
    let (h, w) = (a.shape[0], a.shape[1]);
    let fits = |n: usize| u32::try_from(n).ok().filter(|&n| n > 0);
    match (fits(w), fits(h)) {
        (Some(w), Some(h)) => Ok((w, h)),
        _ => Err(invalid(name, format!("an image of {w}x{h} pixels"))),
    }
}

/// `(N, 3)` float points, m (float32 or float64; integers refused: a unit mistake).
pub fn points(obj: &Bound<'_, PyAny>) -> PyResult<Vec<Point3<f64>>> {
    let name = "points";
    let a = Array::of(obj, name)?;
    if a.shape.len() != 2 || a.shape[1] != 3 || a.kind != 'f' {
        return Err(invalid(
            name,
            format!(
                "must be an (N, 3) float array of metres (camera frame), found {}",
                a.describe()
            ),
        ));
    }
    let v: Vec<f64> = a.values("float64")?;
    Ok(v.chunks_exact(3)
        .map(|p| Point3::new(p[0], p[1], p[2]))
        .collect())
}

/// `(N, 3)` colours: uint8 0-255, or float 0-1 (Open3D's convention).
pub fn colors(obj: &Bound<'_, PyAny>, n: usize) -> PyResult<Vec<[u8; 3]>> {
    let name = "colors";
    let a = Array::of(obj, name)?;
    if a.shape != [n, 3] || !matches!(a.kind, 'u' | 'f') {
        return Err(invalid(
            name,
            format!(
                "must be ({n}, 3) like the points, uint8 0-255 or float 0-1, found {}",
                a.describe()
            ),
        ));
    }
    let bytes: Vec<u8> = if a.kind == 'u' {
        let v: Vec<u64> = a.values("uint64")?;
        if let Some(bad) = v.iter().find(|&&c| c > 255) {
            return Err(invalid(name, format!("value {bad} is over 255")));
        }
        v.into_iter().map(|c| c as u8).collect()
    } else {
        let v: Vec<f64> = a.values("float64")?;
        if let Some(bad) = v.iter().find(|c| !(0.0..=1.0).contains(*c)) {
            return Err(invalid(
                name,
                format!("float colours must lie in 0-1, found {bad} (give uint8 for 0-255)"),
            ));
        }
        v.into_iter().map(|c| (c * 255.0).round() as u8).collect()
    };
    Ok(bytes.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

/// A point cloud from `points` and optional `colors`.
pub fn cloud(
    points_obj: &Bound<'_, PyAny>,
    colors_obj: Option<&Bound<'_, PyAny>>,
) -> PyResult<PointCloud> {
    let points = points(points_obj)?;
    let colors = colors_obj.map(|c| colors(c, points.len())).transpose()?;
    Ok(PointCloud { points, colors })
}

/// A `(R, C)` float matrix, row-major.
pub fn matrix<const R: usize, const C: usize>(
    obj: &Bound<'_, PyAny>,
    name: &str,
) -> PyResult<[[f64; C]; R]> {
    let a = Array::of(obj, name)?;
    if a.shape != [R, C] || !matches!(a.kind, 'f' | 'i' | 'u') {
        return Err(invalid(
            name,
            format!("must be a ({R}, {C}) matrix, found {}", a.describe()),
        ));
    }
    let v: Vec<f64> = a.values("float64")?;
    Ok(std::array::from_fn(|r| {
        std::array::from_fn(|c| v[r * C + c])
    }))
}

/// A depth image and the metres per reading it fixes: `(H, W)` uint16 in the caller's unit
/// (`None`: `depth_scale` decides), or float metres (kept as 0.1 mm readings, NaN / 0 = none).
pub fn depth(obj: &Bound<'_, PyAny>) -> PyResult<(DepthImage, Option<f64>)> {
    let name = "depth";
    let a = Array::of(obj, name)?;
    let ok_kind = matches!((a.kind, a.dtype.as_str()), ('f', _) | ('u', "uint16"));
    if a.shape.len() != 2 || !ok_kind {
        return Err(invalid(
            name,
            format!(
                "must be an (H, W) uint16 image in the camera's unit, or float metres, found {}",
                a.describe()
            ),
        ));
    }
    let (width, height) = image_size(name, &a)?;
    if a.kind == 'u' {
        let data: Vec<u16> = a.values("uint16")?;
        return Ok((
            Image {
                width,
                height,
                data,
            },
            None,
        ));
    }
    let metres: Vec<f64> = a.values("float64")?;
    let d = depth_from_metres(width, height, &metres)
        .map_err(|e| errors::sensor(SensorError::decode(name, e)))?;
    Ok((d.image, d.unit_m))
}

/// An `(H, W, 3)` uint8 RGB image.
pub fn rgb(obj: &Bound<'_, PyAny>) -> PyResult<RgbImage> {
    let name = "rgb";
    let a = Array::of(obj, name)?;
    if a.shape.len() != 3 || a.shape[2] != 3 || a.dtype != "uint8" {
        return Err(invalid(
            name,
            format!(
                "must be an (H, W, 3) uint8 RGB image, found {}",
                a.describe()
            ),
        ));
    }
    let (width, height) = image_size(name, &a)?;
    Ok(Image {
        width,
        height,
        data: a.values("uint8")?,
    })
}

/// An `(H, W)` array of one of the dtype `kinds` with its (width, height); `what` names the
/// expected values in the error.
fn plane<'py>(
    obj: &Bound<'py, PyAny>,
    name: &str,
    kinds: &[char],
    what: &str,
) -> PyResult<(Array<'py>, u32, u32)> {
    let a = Array::of(obj, name)?;
    if a.shape.len() != 2 || !kinds.contains(&a.kind) {
        return Err(invalid(
            name,
            format!("must be an (H, W) {what}, found {}", a.describe()),
        ));
    }
    let (width, height) = image_size(name, &a)?;
    Ok((a, width, height))
}

/// An `(H, W)` integer label image: 0 = background, 1-255 = objects.
pub fn segmentation(obj: &Bound<'_, PyAny>) -> PyResult<LabelImage> {
    let name = "segmentation";
    let what = "integer label image (0 = background, 1-255 = objects)";
    let (a, width, height) = plane(obj, name, &['u', 'i'], what)?;
    let labels: Vec<i64> = a.values("int64")?;
    if let Some(bad) = labels.iter().find(|l| !(0..=255).contains(*l)) {
        return Err(invalid(name, format!("label {bad} is outside 0-255")));
    }
    Ok(Image {
        width,
        height,
        data: labels.into_iter().map(|l| l as u8).collect(),
    })
}

/// An `(H, W)` mask: non-zero (or True) pixels are kept.
pub fn mask(obj: &Bound<'_, PyAny>) -> PyResult<LabelImage> {
    let what = "bool or integer image (non-zero = keep)";
    let (a, width, height) = plane(obj, "mask", &['b', 'u', 'i'], what)?;
    let keep: Vec<bool> = a.values("bool")?;
    Ok(Image {
        width,
        height,
        data: keep.into_iter().map(u8::from).collect(),
    })
}
