//! The frame that spatial words refer to: x forward (away from the robot), y to its left, z up.
//!
//! "The cup left of the red box" is said in the robot's frame, not the camera's: the synthetic
//! benchmark's instructions use the table frame (`mmgrasp_synth::instructions`: "left of" = +y), and
//! its cameras stand all around the table (scene 0's eight views face eight directions), so a
//! camera-frame position says nothing about "left". Measured: with camera-frame boxes the shipped
//! policy grounded spatial instructions 25.2 % of the time, against 17.4 % for a random choice.
//!
//! With a known base frame (the benchmark's table frame, `--base-from-camera`, the simulation's world)
//! the reference is that frame. Without one it is the camera's view: up is the table's normal, left
//! is the image's left (−x of the camera) laid onto the table.

use mmgrasp_geometry::workspace::Plane;
use mmgrasp_geometry::{Isometry3, Matrix3, Point3, Rotation3, Vector3};
use nalgebra::Translation3;

/// Where the spatial words' frame stands relative to the camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceFrame {
    /// Maps camera-frame points (m) into the reference frame (m).
    pub from_camera: Isometry3<f64>,
}

impl ReferenceFrame {
    /// A known base frame (x forward, y left, z up): `base_from_camera` maps camera points into it.
    pub fn from_base(base_from_camera: Isometry3<f64>) -> Self {
        Self {
            from_camera: base_from_camera,
        }
    }

    /// The camera's view: z along the table's normal (up, towards the camera), y the camera's −x
    /// laid onto the table, x = y × z; the camera's own axes (x right, y down, z forward) when
    /// there is no table.
    pub fn from_view(table: Option<&Plane>) -> Self {
        let up = match table {
            Some(p) => p.normal.into_inner(),
            None => -Vector3::y(),
        };
        let left = -Vector3::x() + up * up.x; // −x minus its component along up
        let left = if left.norm() < 1e-6 {
            // The camera's x is the table normal (a camera on its side): use its −y instead.
            (-Vector3::y() + up * up.y).normalize()
        } else {
            left.normalize()
        };
        let forward = left.cross(&up);
        // Rows: the reference axes in camera coordinates, so R · p_cam = p_ref.
        let r = Matrix3::from_rows(&[forward.transpose(), left.transpose(), up.transpose()]);
        Self {
            from_camera: Isometry3::from_parts(
                Translation3::identity(),
                Rotation3::from_matrix_unchecked(r).into(),
            ),
        }
    }

    /// A camera-frame point in the reference frame.
    pub fn point(&self, p: &Point3<f64>) -> Point3<f64> {
        self.from_camera * p
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Unit;

    #[test]
    fn the_view_frame_puts_the_images_left_at_plus_y_and_up_along_the_table_normal() {
        // A camera looking down at 45 degrees: the table's normal points up and towards it.
        let n = Unit::new_normalize(Vector3::new(0.0, -1.0, -1.0));
        let f = ReferenceFrame::from_view(Some(&Plane {
            normal: n,
            offset: -0.5,
        }));
        let a = Point3::new(-0.1, 0.0, 0.6); // left in the image
        let b = Point3::new(0.1, 0.0, 0.6);
        assert!(f.point(&a).y > f.point(&b).y + 0.19);
        let low = Point3::new(0.0, 0.1, 0.6);
        let high = low + n.into_inner() * 0.05;
        assert!((f.point(&high).z - f.point(&low).z - 0.05).abs() < 1e-12);
        // A far point is forward of a near one on the table.
        let near = Point3::new(0.0, 0.1, 0.5);
        let far = Point3::new(0.0, 0.0, 0.6);
        assert!(f.point(&far).x > f.point(&near).x);
        let r = f.from_camera.rotation.to_rotation_matrix();
        assert!((r.matrix().determinant() - 1.0).abs() < 1e-12, "a rotation");
        // Without a table: the camera's own axes, left = −x.
        let f = ReferenceFrame::from_view(None);
        assert!((f.point(&a).y - 0.1).abs() < 1e-12);
    }
}
