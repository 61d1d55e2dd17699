//! Camera matrices stored as `.npy` (float64 or float32, as numpy saved them).

use std::path::Path;

use mmgrasp_geometry::{Matrix3, Matrix4};
use ndarray::{Array2, Array3, ArrayD, IxDyn};
use ndarray_npy::{ReadNpyError, ReadNpyExt, WriteNpyExt};

use crate::error::DataError;

/// Reads any float `.npy` as f64 with its shape.
pub fn read_f64_array(path: &Path) -> Result<ArrayD<f64>, DataError> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    parse_f64_array(&bytes).map_err(|m| DataError::format(path, m))
}

/// Parses `.npy` bytes of a float dtype as f64 with its shape (the header checked against the
/// bytes first: [`mmgrasp_geometry::npy_guard`]).
pub fn parse_f64_array(bytes: &[u8]) -> Result<ArrayD<f64>, String> {
    mmgrasp_geometry::npy_guard::check_npy_size(bytes)?;
    match ArrayD::<f64>::read_npy(bytes) {
        Ok(a) => Ok(a),
        Err(ReadNpyError::WrongDescriptor(_)) => ArrayD::<f32>::read_npy(bytes)
            .map(|a| a.mapv(f64::from))
            .map_err(|e| format!("not a float array: {e}")),
        Err(e) => Err(e.to_string()),
    }
}

fn expect_shape(path: &Path, a: &ArrayD<f64>, shape: &[Option<usize>]) -> Result<(), DataError> {
    let ok = a.ndim() == shape.len()
        && a.shape()
            .iter()
            .zip(shape)
            .all(|(&n, s)| s.is_none_or(|s| s == n));
    if ok {
        return Ok(());
    }
    let want: Vec<String> = shape
        .iter()
        .map(|s| s.map_or("N".into(), |n| n.to_string()))
        .collect();
    Err(DataError::format(
        path,
        format!(
            "expected shape ({}), found {:?}",
            want.join(", "),
            a.shape()
        ),
    ))
}

/// A `(4, 4)` homogeneous transform.
pub fn read_matrix4(path: &Path) -> Result<Matrix4<f64>, DataError> {
    let a = read_f64_array(path)?;
    expect_shape(path, &a, &[Some(4), Some(4)])?;
    Ok(Matrix4::from_fn(|r, c| a[IxDyn(&[r, c])]))
}

/// A `(3, 3)` matrix (intrinsics `camK.npy`).
pub fn read_matrix3(path: &Path) -> Result<Matrix3<f64>, DataError> {
    let a = read_f64_array(path)?;
    expect_shape(path, &a, &[Some(3), Some(3)])?;
    Ok(Matrix3::from_fn(|r, c| a[IxDyn(&[r, c])]))
}

/// A `(N, 4, 4)` stack of transforms (`camera_poses.npy`).
pub fn read_poses(path: &Path) -> Result<Vec<Matrix4<f64>>, DataError> {
    let a = read_f64_array(path)?;
    expect_shape(path, &a, &[None, Some(4), Some(4)])?;
    Ok((0..a.shape()[0])
        .map(|i| Matrix4::from_fn(|r, c| a[IxDyn(&[i, r, c])]))
        .collect())
}

fn write<A: WriteNpyExt>(path: &Path, a: &A) -> Result<(), DataError> {
    let f = std::fs::File::create(path).map_err(|e| DataError::io(path, e))?;
    a.write_npy(std::io::BufWriter::new(f))
        .map_err(|e| DataError::format(path, e.to_string()))
}

/// Writes a `(4, 4)` float64 matrix.
pub fn write_matrix4(path: &Path, m: &Matrix4<f64>) -> Result<(), DataError> {
    write(path, &Array2::from_shape_fn((4, 4), |(r, c)| m[(r, c)]))
}

/// Writes a `(3, 3)` float64 matrix.
pub fn write_matrix3(path: &Path, m: &Matrix3<f64>) -> Result<(), DataError> {
    write(path, &Array2::from_shape_fn((3, 3), |(r, c)| m[(r, c)]))
}

/// Writes a `(N, 4, 4)` float64 stack.
pub fn write_poses(path: &Path, poses: &[Matrix4<f64>]) -> Result<(), DataError> {
    write(
        path,
        &Array3::from_shape_fn((poses.len(), 4, 4), |(i, r, c)| poses[i][(r, c)]),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matrices_round_trip_and_shapes_are_checked() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("poses.npy");
        let poses = vec![
            Matrix4::identity(),
            Matrix4::new_translation(&mmgrasp_geometry::Vector3::new(0.1, 0.2, 0.3)),
        ];
        write_poses(&p, &poses).unwrap();
        assert_eq!(read_poses(&p).unwrap(), poses);
        let err = read_matrix4(&p).unwrap_err().to_string();
        assert!(
            err.contains("expected shape (4, 4)") && err.contains("poses.npy"),
            "{err}"
        );
        let q = dir.path().join("m.npy");
        write_matrix3(&q, &Matrix3::identity()).unwrap();
        assert_eq!(read_matrix3(&q).unwrap(), Matrix3::identity());
    }
}
