//! The table slab the evaluator adds to the scene points.

use nalgebra::{Matrix4, Point3};

/// Sample spacing of the slab, m.
pub const TABLE_GRID_M: f64 = 0.008;
/// Slab size x, y, z, m.
pub const TABLE_SIZE_M: [f64; 3] = [1.0, 1.0, 0.05];
/// Slab offset in the table frame, m (the slab's top face is the table plane z = 0).
pub const TABLE_OFFSET_M: [f64; 3] = [-0.5, -0.5, -0.05];

fn linspace(stop: f64, n: usize) -> Vec<f64> {
    if n == 1 {
        return vec![0.0];
    }
    let step = stop / (n - 1) as f64;
    (0..n)
        .map(|i| if i == n - 1 { stop } else { i as f64 * step })
        .collect()
}

/// graspnetAPI's `create_table_points(1.0, 1.0, 0.05, dx=-0.5, dy=-0.5, dz=-0.05, grid_size=0.008)`, in the
/// table frame: `int(l / grid)` samples per axis, ordered y slowest, then x, then z (numpy `meshgrid 'xy'`).
pub fn table_points() -> Vec<Point3<f64>> {
    let n = TABLE_SIZE_M.map(|l| (l / TABLE_GRID_M) as usize);
    let [xs, ys, zs] = [0, 1, 2].map(|a| linspace(TABLE_SIZE_M[a], n[a]));
    let mut pts = Vec::with_capacity(n[0] * n[1] * n[2]);
    for y in &ys {
        for x in &xs {
            for z in &zs {
                pts.push(Point3::new(
                    x + TABLE_OFFSET_M[0],
                    y + TABLE_OFFSET_M[1],
                    z + TABLE_OFFSET_M[2],
                ));
            }
        }
    }
    pts
}

/// Applies a homogeneous transform as graspnetAPI's `transform_points` (`T · [p; 1]`).
pub fn transform_points(points: &[Point3<f64>], t: &Matrix4<f64>) -> Vec<Point3<f64>> {
    points.iter().map(|p| transform_point(p, t)).collect()
}

/// One point through a homogeneous transform, summing in numpy's order.
pub fn transform_point(p: &Point3<f64>, t: &Matrix4<f64>) -> Point3<f64> {
    let row = |r: usize| t[(r, 0)] * p.x + t[(r, 1)] * p.y + t[(r, 2)] * p.z + t[(r, 3)];
    Point3::new(row(0), row(1), row(2))
}

/// The slab in a frame's camera coordinates: `inv(cam0_wrt_table · camera_pose) · table`.
pub fn table_in_camera(
    cam0_wrt_table: &Matrix4<f64>,
    camera_pose: &Matrix4<f64>,
) -> Option<Vec<Point3<f64>>> {
    let cam_to_table = cam0_wrt_table * camera_pose;
    let inv = cam_to_table.try_inverse()?;
    Some(transform_points(&table_points(), &inv))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slab_has_graspnet_size_and_extent() {
        let t = table_points();
        assert_eq!(t.len(), 125 * 125 * 6);
        assert_eq!(t[0], Point3::new(-0.5, -0.5, -0.05));
        assert_eq!(t[5], Point3::new(-0.5, -0.5, 0.0));
        assert_eq!(t[6].x, -0.5 + 1.0 / 124.0);
    }
}
