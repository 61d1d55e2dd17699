//! The view / in-plane angle / depth parameterisation of GraspNet labels.
//!
//! A label grasp at a surface point is indexed by a view `v` (one of [`NUM_VIEWS`] Fibonacci-sphere
//! directions), an in-plane angle `a` (one of [`NUM_ANGLES`] steps of π/12) and a depth (one of
//! [`DEPTHS_M`]). The gripper approaches along `-view` (towards the point from outside).

use nalgebra::{Matrix3, Rotation3, Unit, Vector3};

/// Number of approach views on the sphere.
pub const NUM_VIEWS: usize = 300;
/// Number of in-plane rotations, π/12 apart.
pub const NUM_ANGLES: usize = 12;
/// Finger insertion depths, m.
pub const DEPTHS_M: [f64; 4] = [0.01, 0.02, 0.03, 0.04];

/// `N` near-uniform unit vectors: `z_i = (2i+1)/N - 1`, azimuth `2π i φ`, `φ = (√5 - 1)/2`.
pub fn fibonacci_views(n: usize) -> Vec<Vector3<f64>> {
    let phi = (5f64.sqrt() - 1.0) / 2.0;
    (0..n)
        .map(|i| {
            let z = (2.0 * i as f64 + 1.0) / n as f64 - 1.0;
            let r = (1.0 - z * z).sqrt();
            let a = 2.0 * std::f64::consts::PI * i as f64 * phi;
            Vector3::new(r * a.cos(), r * a.sin(), z)
        })
        .collect()
}

/// In-plane angle of index `a`, rad.
pub fn angle_of(index: usize) -> f64 {
    index as f64 * std::f64::consts::PI / NUM_ANGLES as f64
}

/// Gripper rotation from an approach direction and an in-plane angle (graspnetAPI's
/// `viewpoint_params_to_matrix`): x = approach, y = normalize([-x_y, x_x, 0]) (or [0, 1, 0] when the
/// approach is vertical), z = x × y, then rotated by `angle` about x.
pub fn approach_to_rotation(approach: &Vector3<f64>, angle: f64) -> Matrix3<f64> {
    let x = approach.normalize();
    let mut y = Vector3::new(-approach.y, approach.x, 0.0);
    if y.norm() == 0.0 {
        y = Vector3::y();
    }
    let y = y.normalize();
    let z = x.cross(&y);
    let frame = Matrix3::from_columns(&[x, y, z]);
    let spin = Rotation3::from_axis_angle(&Vector3::x_axis(), angle);
    frame * spin.matrix()
}

/// One cell of the label grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct GraspParam {
    /// View index in `0..NUM_VIEWS`.
    pub view: usize,
    /// Angle index in `0..NUM_ANGLES`.
    pub angle: usize,
    /// Depth index in `0..DEPTHS_M.len()`.
    pub depth: usize,
}

/// The precomputed label grid: views and the rotation of every (view, angle) pair.
#[derive(Debug, Clone)]
pub struct ViewGrid {
    views: Vec<Vector3<f64>>,
    rotations: Vec<Matrix3<f64>>,
}

impl Default for ViewGrid {
    fn default() -> Self {
        Self::new(NUM_VIEWS)
    }
}

impl ViewGrid {
    /// Grid with `num_views` Fibonacci views and [`NUM_ANGLES`] angles each.
    pub fn new(num_views: usize) -> Self {
        let views = fibonacci_views(num_views);
        let rotations = views
            .iter()
            .flat_map(|v| (0..NUM_ANGLES).map(move |a| approach_to_rotation(&(-v), angle_of(a))))
            .collect();
        Self { views, rotations }
    }

    /// The view directions (pointing away from the surface; the approach is their negation).
    pub fn views(&self) -> &[Vector3<f64>] {
        &self.views
    }

    /// Gripper rotation of a label cell (approach = -view).
    pub fn rotation(&self, view: usize, angle: usize) -> &Matrix3<f64> {
        &self.rotations[view * NUM_ANGLES + angle]
    }

    /// Depth of a label cell, m.
    pub fn depth(param: &GraspParam) -> f64 {
        DEPTHS_M[param.depth]
    }

    /// The view whose approach (-view) is closest to `approach`.
    pub fn nearest_view(&self, approach: &Unit<Vector3<f64>>) -> usize {
        let mut best = (f64::NEG_INFINITY, 0);
        for (i, v) in self.views.iter().enumerate() {
            let c = -v.dot(approach);
            if c > best.0 {
                best = (c, i);
            }
        }
        best.1
    }

    /// Nearest label cell (view, angle) to a rotation; angles are taken modulo π (the jaw is symmetric).
    pub fn nearest_param(&self, rotation: &Matrix3<f64>, depth: f64) -> GraspParam {
        let approach = Unit::new_normalize(rotation.column(0).into_owned());
        let view = self.nearest_view(&approach);
        let closing = rotation.column(1).into_owned();
        let mut best = (f64::NEG_INFINITY, 0);
        for a in 0..NUM_ANGLES {
            let c = self.rotation(view, a).column(1).dot(&closing).abs();
            if c > best.0 {
                best = (c, a);
            }
        }
        let depth_index = (0..DEPTHS_M.len())
            .min_by(|&i, &j| {
                (DEPTHS_M[i] - depth)
                    .abs()
                    .total_cmp(&(DEPTHS_M[j] - depth).abs())
            })
            .unwrap_or(0);
        GraspParam {
            view,
            angle: best.1,
            depth: depth_index,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn views_are_unit_and_spread() {
        let v = fibonacci_views(NUM_VIEWS);
        assert_eq!(v.len(), 300);
        assert!(v.iter().all(|v| (v.norm() - 1.0).abs() < 1e-12));
        let mean: Vector3<f64> = v.iter().sum::<Vector3<f64>>() / 300.0;
        assert!(mean.norm() < 0.01, "mean {mean}");
        // First view, by the formula: z = 1/300 - 1, azimuth 0.
        assert!((v[0].z - (1.0 / 300.0 - 1.0)).abs() < 1e-15 && v[0].y == 0.0);
    }

    #[test]
    fn vertical_approach_uses_y_fallback() {
        let r = approach_to_rotation(&Vector3::new(0.0, 0.0, 1.0), 0.0);
        assert_eq!(r.column(1).into_owned(), Vector3::y());
        assert!((r.column(2).into_owned() - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-15);
    }

    proptest! {
        #[test]
        fn rotations_are_proper_and_approach_first(x in -1.0..1.0f64, y in -1.0..1.0f64, z in -1.0..1.0f64, a in 0.0..3.2f64) {
            let v = Vector3::new(x, y, z);
            prop_assume!(v.norm() > 1e-3);
            let r = approach_to_rotation(&v, a);
            prop_assert!((r.transpose() * r - Matrix3::identity()).abs().max() < 1e-12);
            prop_assert!((r.determinant() - 1.0).abs() < 1e-12);
            prop_assert!((r.column(0) - v.normalize()).norm() < 1e-12);
        }

        #[test]
        fn nearest_param_inverts_the_grid(view in 0..NUM_VIEWS, angle in 0..NUM_ANGLES, depth in 0..4usize) {
            let grid = ViewGrid::default();
            let p = grid.nearest_param(grid.rotation(view, angle), DEPTHS_M[depth]);
            prop_assert_eq!(p, GraspParam { view, angle, depth });
        }
    }
}
