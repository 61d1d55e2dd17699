//! The hand-eye transform: the camera's pose in the robot's base frame, a rigid 4x4 (m).

use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion};

use crate::error::SensorError;

/// How far from orthonormal (max |RᵀR − I|) a hand-eye rotation may be: calibration tools print
/// 6 decimals, which is ~1e-6; 1e-3 still catches a matrix that is not a rotation.
pub const ORTHONORMAL_TOLERANCE: f64 = 1e-3;

/// `base_T_camera`: maps camera-frame points (OpenCV axes) into the robot base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaseFromCamera(pub Isometry3<f64>);

impl BaseFromCamera {
    /// From a row-major 4x4 (what calibration tools print, and `np.savetxt` of `T`). Refuses a
    /// matrix whose last row is not `0 0 0 1`, whose rotation is not orthonormal with det +1, or
    /// that has a non-finite entry.
    pub fn from_rows(input: &str, rows: &[[f64; 4]; 4]) -> Result<Self, SensorError> {
        let m = Matrix4::from_fn(|r, c| rows[r][c]);
        Self::from_matrix(input, &m)
    }

    /// From a homogeneous matrix.
    pub fn from_matrix(input: &str, m: &Matrix4<f64>) -> Result<Self, SensorError> {
        if m.iter().any(|v| !v.is_finite()) {
            return Err(SensorError::invalid(
                input,
                "base_from_camera has a non-finite entry",
            ));
        }
        let last = [m[(3, 0)], m[(3, 1)], m[(3, 2)], m[(3, 3)]];
        if last != [0.0, 0.0, 0.0, 1.0] {
            return Err(SensorError::invalid(
                input,
                format!("base_from_camera's last row is {last:?}, must be [0, 0, 0, 1]"),
            ));
        }
        let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
        let off = (r.transpose() * r - Matrix3::identity()).abs().max();
        if off > ORTHONORMAL_TOLERANCE || r.determinant() < 0.0 {
            return Err(SensorError::invalid(
                input,
                format!(
                    "base_from_camera's rotation is not a rotation (|RᵀR − I| = {off:.2e}, det = {:.3}); is it transposed, scaled, or in millimetres?",
                    r.determinant()
                ),
            ));
        }
        let t = m.fixed_view::<3, 1>(0, 3);
        if t.norm() > 20.0 {
            return Err(SensorError::invalid(
                input,
                format!("base_from_camera puts the camera {:.0} m from the base: translations must be in metres", t.norm()),
            ));
        }
        let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
        Ok(Self(Isometry3::from_parts(
            Translation3::new(t[0], t[1], t[2]),
            rot,
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_what_is_not_a_rigid_transform() {
        let id = [
            [1.0, 0.0, 0.0, 0.1],
            [0.0, 1.0, 0.0, 0.2],
            [0.0, 0.0, 1.0, 0.3],
            [0.0, 0.0, 0.0, 1.0],
        ];
        let t = BaseFromCamera::from_rows("c", &id).unwrap();
        assert!((t.0.translation.vector.z - 0.3).abs() < 1e-12);
        let mut scaled = id;
        scaled[0][0] = 2.0;
        assert!(BaseFromCamera::from_rows("c", &scaled)
            .unwrap_err()
            .message
            .contains("not a rotation"));
        let mut mm = id;
        mm[0][3] = 400.0;
        assert!(BaseFromCamera::from_rows("c", &mm)
            .unwrap_err()
            .message
            .contains("metres"));
        let mut row = id;
        row[3][0] = 1.0;
        assert!(BaseFromCamera::from_rows("c", &row)
            .unwrap_err()
            .message
            .contains("last row"));
        let mut mirror = id;
        mirror[2][2] = -1.0;
        assert!(BaseFromCamera::from_rows("c", &mirror).is_err());
    }
}
