//! The three fixed cameras of the reference environment (`specs/sim-benchmark.md`): 640 x 480,
//! fx = fy = 462.14, at front / left / right of the workspace, posed by (roll, pitch, yaw) in the
//! robot base frame as PyBullet's `getQuaternionFromEuler` reads them (R = Rz(yaw) Ry(pitch)
//! Rx(roll)). Camera frames follow OpenCV (x right, y down, z forward), as the environment's view
//! matrices do (look along +z, up = −y).

use std::f64::consts::PI;

use mmgrasp_geometry::{Isometry3, Point3, Vector3};
use nalgebra::{Translation3, UnitQuaternion};

/// Image size, pixels.
pub const WIDTH: u32 = 640;
pub const HEIGHT: u32 = 480;
/// Focal length, pixels.
pub const FOCAL_PX: f64 = 462.14;
/// Depth range, m.
pub const DEPTH_RANGE_M: (f64, f64) = (0.01, 10.0);
/// The workspace in the base frame, m: x, y, z ranges.
pub const WORKSPACE_M: [(f64, f64); 3] = [(0.276, 0.724), (-0.224, 0.224), (0.0, 0.4)];

/// One fixed camera.
#[derive(Debug, Clone, PartialEq)]
pub struct SimCamera {
    pub name: &'static str,
    /// Camera → base.
    pub pose: Isometry3<f64>,
}

impl SimCamera {
    fn new(name: &'static str, position: [f64; 3], rpy: [f64; 3]) -> Self {
        let rotation = UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]);
        Self {
            name,
            pose: Isometry3::from_parts(
                Translation3::new(position[0], position[1], position[2]),
                rotation,
            ),
        }
    }

    /// Pixel (u, v) of a base-frame point, None behind the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<(f64, f64)> {
        let q = self.pose.inverse_transform_point(p);
        (q.z > DEPTH_RANGE_M.0).then(|| {
            (
                FOCAL_PX * q.x / q.z + f64::from(WIDTH) / 2.0,
                FOCAL_PX * q.y / q.z + f64::from(HEIGHT) / 2.0,
            )
        })
    }

    /// The viewing direction (camera z) in the base frame.
    pub fn forward(&self) -> Vector3<f64> {
        self.pose.rotation * Vector3::z()
    }
}

/// Front, left and right, as the spec lists them.
pub fn spec_cameras() -> [SimCamera; 3] {
    [
        SimCamera::new("front", [1.0, 0.0, 0.75], [PI / 4.0, PI, -PI / 2.0]),
        SimCamera::new("left", [0.0, 0.5, 0.75], [PI / 4.5, PI, PI / 4.0]),
        SimCamera::new("right", [0.0, -0.5, 0.75], [PI / 4.5, PI, 3.0 * PI / 4.0]),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_camera_looks_down_at_the_workspace() {
        let [wx, wy, _] = WORKSPACE_M;
        let centre = Point3::new((wx.0 + wx.1) / 2.0, (wy.0 + wy.1) / 2.0, 0.0);
        for cam in spec_cameras() {
            assert!(cam.forward().z < -0.5, "{} looks down", cam.name);
            let (u, v) = cam.project(&centre).expect("in front of the camera");
            assert!(
                (0.0..f64::from(WIDTH)).contains(&u) && (0.0..f64::from(HEIGHT)).contains(&v),
                "{}: the workspace centre at ({u:.0}, {v:.0})",
                cam.name
            );
            // Looking towards the workspace, not away from it.
            let to_centre = (centre - cam.pose.translation.vector).coords.normalize();
            assert!(cam.forward().dot(&to_centre) > 0.7, "{}", cam.name);
        }
    }
}
