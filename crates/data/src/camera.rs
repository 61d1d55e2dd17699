//! Pinhole intrinsics and depth → point cloud (OpenCV camera frame).

use mmgrasp_geometry::{Matrix3, Matrix4, Point3, Vector3};

use crate::image::DepthImage;

/// GraspNet's depth scale: PNG values per metre.
pub const GRASPNET_FACTOR_DEPTH: f64 = 1000.0;

/// Pinhole intrinsics, pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Focal length along u.
    pub fx: f64,
    /// Focal length along v.
    pub fy: f64,
    /// Principal point u.
    pub cx: f64,
    /// Principal point v.
    pub cy: f64,
}

impl Intrinsics {
    /// From a `camK` matrix `[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`.
    pub fn from_matrix(k: &Matrix3<f64>) -> Result<Self, String> {
        let i = Self {
            fx: k[(0, 0)],
            fy: k[(1, 1)],
            cx: k[(0, 2)],
            cy: k[(1, 2)],
        };
        if !(i.fx > 0.0 && i.fy > 0.0 && i.cx.is_finite() && i.cy.is_finite()) {
            return Err(format!(
                "intrinsics need positive focal lengths, found fx={} fy={}",
                i.fx, i.fy
            ));
        }
        Ok(i)
    }

    /// The `camK` matrix.
    pub fn matrix(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// Back-projects a pixel at depth `z` (m): `x = (u - cx) z / fx`, `y = (v - cy) z / fy`.
    pub fn unproject(&self, u: f64, v: f64, z: f64) -> Point3<f64> {
        Point3::new((u - self.cx) * z / self.fx, (v - self.cy) * z / self.fy, z)
    }

    /// Projects a camera-frame point to pixel coordinates (`None` behind the camera).
    pub fn project(&self, p: &Point3<f64>) -> Option<(f64, f64)> {
        (p.z > 0.0).then(|| (self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }
}

/// Camera → world pose of an OpenCV camera at `eye` looking at `target` (z forward, y down, x right),
/// with `up` pointing up in the image. `None` when `up` is parallel to the viewing direction.
pub fn look_at(eye: &Point3<f64>, target: &Point3<f64>, up: &Vector3<f64>) -> Option<Matrix4<f64>> {
    let z = (target - eye).try_normalize(1e-12)?;
    let x = z.cross(up).try_normalize(1e-9)?;
    let y = z.cross(&x);
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&Matrix3::from_columns(&[x, y, z]));
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&eye.coords);
    Some(m)
}

/// The point of every pixel with a depth reading, row-major, with its pixel index.
pub fn depth_to_cloud(
    depth: &DepthImage,
    k: &Intrinsics,
    factor_depth: f64,
) -> Vec<(usize, Point3<f64>)> {
    let w = depth.width as usize;
    depth
        .data
        .iter()
        .enumerate()
        .filter(|(_, &d)| d > 0)
        .map(|(i, &d)| {
            (
                i,
                k.unproject((i % w) as f64, (i / w) as f64, f64::from(d) / factor_depth),
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::Image;

    #[test]
    fn look_at_points_z_at_target_with_y_down() {
        let m = look_at(
            &Point3::new(0.5, 0.0, 0.5),
            &Point3::origin(),
            &Vector3::z(),
        )
        .unwrap();
        let z = m.fixed_view::<3, 1>(0, 2).into_owned();
        assert!((z - Vector3::new(-1.0, 0.0, -1.0).normalize()).norm() < 1e-12);
        assert!(m[(2, 1)] < 0.0, "image y must point down");
        assert!((m.fixed_view::<3, 3>(0, 0).determinant() - 1.0).abs() < 1e-12);
        assert!(look_at(
            &Point3::new(0.0, 0.0, 1.0),
            &Point3::origin(),
            &Vector3::z()
        )
        .is_none());
    }

    #[test]
    fn depth_unprojects_and_projects_back() {
        let k = Intrinsics {
            fx: 631.5,
            fy: 631.2,
            cx: 638.4,
            cy: 366.5,
        };
        let img = Image {
            width: 4,
            height: 2,
            data: vec![0, 500, 0, 0, 0, 0, 0, 1000],
        };
        let c = depth_to_cloud(&img, &k, GRASPNET_FACTOR_DEPTH);
        assert_eq!(c.len(), 2);
        assert_eq!(c[0].0, 1);
        assert_eq!(c[0].1.z, 0.5);
        let (u, v) = k.project(&c[1].1).unwrap();
        assert!((u - 3.0).abs() < 1e-9 && (v - 1.0).abs() < 1e-9);
        assert!(Intrinsics::from_matrix(&Matrix3::zeros()).is_err());
    }
}
