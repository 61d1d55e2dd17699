//! Depth images saved with numpy: `uint16` `(H, W)` in the camera file's unit, or `float32` /
//! `float64` `(H, W)` in metres (ROS `32FC1`, simulators), NaN / 0 = no reading.

use mmgrasp_data::image::{DepthImage, Image};
use mmgrasp_data::DecodeError;
use ndarray::{ArrayD, Ix2};
use ndarray_npy::{ReadNpyError, ReadNpyExt};

use crate::plausible::{median, units_that_fit, PLAUSIBLE_MEDIAN_RANGE_M};

/// Float depth in metres is kept as 16-bit readings of this unit, m (0.1 mm: finer than any
/// depth camera's noise; readings up to 6.55 m).
pub const FLOAT_DEPTH_UNIT_M: f64 = 1e-4;

/// Whether `bytes` are a `.npy` file.
pub fn is_npy(bytes: &[u8]) -> bool {
    bytes.starts_with(b"\x93NUMPY")
}

/// A decoded `.npy` depth image and the unit its readings are in (`None`: the camera file's).
#[derive(Debug)]
pub struct NpyDepth {
    /// The readings.
    pub image: DepthImage,
    /// Metres per reading when the file held float metres.
    pub unit_m: Option<f64>,
}

fn image_of<T: Copy>(a: &ArrayD<T>) -> Result<(u32, u32, Vec<T>), String> {
    let a = a
        .view()
        .into_dimensionality::<Ix2>()
        .map_err(|_| format!("a depth .npy must be (H, W), found {:?}", a.shape()))?;
    let (h, w) = a.dim();
    let too_big = |n: usize| u32::try_from(n).map_err(|_| format!("{n} pixels across"));
    Ok((too_big(w)?, too_big(h)?, a.iter().copied().collect()))
}

/// Decodes a depth `.npy` (the header checked against the bytes first).
pub fn parse_depth_npy(bytes: &[u8]) -> Result<NpyDepth, DecodeError> {
    mmgrasp_geometry::npy_guard::check_npy_size(bytes)?;
    match ArrayD::<u16>::read_npy(bytes) {
        Ok(a) => {
            let (width, height, data) = image_of(&a)?;
            return Ok(NpyDepth {
                image: Image {
                    width,
                    height,
                    data,
                },
                unit_m: None,
            });
        }
        Err(ReadNpyError::WrongDescriptor(_)) => {}
        Err(e) => return Err(e.to_string().into()),
    }
    let metres = mmgrasp_data::npy::parse_f64_array(bytes).map_err(|e| {
        format!("a depth .npy must be uint16 (the camera's unit) or float (metres): {e}")
    })?;
    let (width, height, values) = image_of(&metres)?;
    depth_from_metres(width, height, &values)
}

/// A depth image of float metres (row-major, `width * height` values; NaN / 0 = no reading) as
/// 16-bit readings of [`FLOAT_DEPTH_UNIT_M`], refusing one whose median reading is implausible in
/// metres (naming the unit that fits).
pub fn depth_from_metres(width: u32, height: u32, values: &[f64]) -> Result<NpyDepth, DecodeError> {
    if values.len() as u64 != u64::from(width) * u64::from(height) {
        return Err(format!("{} depth values for a {width}x{height} image", values.len()).into());
    }
    let readings: Vec<f64> = values
        .iter()
        .copied()
        .filter(|v| v.is_finite() && *v > 0.0)
        .collect();
    if !readings.is_empty() {
        let median = median(readings);
        let (lo, hi) = PLAUSIBLE_MEDIAN_RANGE_M;
        if !(lo..=hi).contains(&median) {
            return Err(format!(
                "float depth is read as metres, but its median reading {median:.4} is outside the plausible {lo}-{hi} m of a tabletop view{}: save metres (or uint16 with the camera file's depth_scale)",
                units_that_fit(median, "metres per value")
            ).into());
        }
    }
    let max = f64::from(u16::MAX) * FLOAT_DEPTH_UNIT_M;
    let data = values
        .iter()
        .map(|&v| {
            if v.is_finite() && v > 0.0 && v <= max {
                (v / FLOAT_DEPTH_UNIT_M).round() as u16
            } else {
                0
            }
        })
        .collect();
    Ok(NpyDepth {
        image: Image {
            width,
            height,
            data,
        },
        unit_m: Some(FLOAT_DEPTH_UNIT_M),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array2;
    use ndarray_npy::WriteNpyExt;

    fn npy<T: ndarray_npy::WritableElement>(a: Array2<T>) -> Vec<u8> {
        let mut out = Vec::new();
        a.write_npy(&mut out).unwrap();
        out
    }

    #[test]
    fn float_metres_and_uint16_read() {
        let f = parse_depth_npy(&npy(Array2::from_shape_vec(
            (2, 3),
            vec![0.6f32, f32::NAN, 0.0, 0.61, 0.62, 0.6],
        )
        .unwrap()))
        .unwrap();
        assert_eq!((f.image.width, f.image.height), (3, 2));
        assert_eq!(f.unit_m, Some(FLOAT_DEPTH_UNIT_M));
        assert_eq!(f.image.data[..3], [6000, 0, 0]);
        let u = parse_depth_npy(&npy(Array2::from_elem((2, 2), 600u16))).unwrap();
        assert_eq!((u.unit_m, u.image.data[0]), (None, 600));
    }

    #[test]
    fn float_millimetres_and_wrong_shapes_are_named() {
        let e = parse_depth_npy(&npy(Array2::from_elem((2, 2), 600.0f64)))
            .unwrap_err()
            .to_string();
        assert!(e.contains("read as metres") && e.contains("= 0.001"), "{e}");
        let mut three = Vec::new();
        ndarray::Array3::<f32>::zeros((2, 2, 3))
            .write_npy(&mut three)
            .unwrap();
        assert!(parse_depth_npy(&three)
            .unwrap_err()
            .to_string()
            .contains("(H, W)"));
    }
}
