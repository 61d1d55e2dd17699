//! Dense GraspNet-style labels, computed with the evaluator's own gripper model, contact search and
//! force-closure test (one implementation, two uses).
//!
//! Per object: label points (farthest-point sampled on the surface), and for each of 300 views x 12
//! angles x 4 depths the jaw width, the minimum friction coefficient μ of force closure (<= 0 invalid)
//! and the tolerance T. Per scene: whether each label grasp collides with the other objects or the table.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
pub use mmgrasp_data::labels::{
    label_grasp, label_index, read_collision_labels, read_object_labels, write_collision_labels,
    write_object_labels, ObjectLabels, INVALID, LABEL_FRICTIONS, MAX_WIDTH_M, PER_POINT,
    WIDTH_MARGIN_M,
};
use mmgrasp_geometry::contact::{close_jaws, ContactOptions};
use mmgrasp_geometry::force_closure::{antipodal_angles, in_force_closure};
use mmgrasp_geometry::gripper::GripperModel;
use mmgrasp_geometry::sampling::farthest_point_sampling;
use mmgrasp_geometry::views::{ViewGrid, DEPTHS_M, NUM_ANGLES, NUM_VIEWS};
use mmgrasp_geometry::voxel::{voxel_downsample, EVAL_VOXEL_M};
use mmgrasp_geometry::{Grasp, Isometry3, Point3, Sdf, Vector3};
use rayon::prelude::*;

use crate::objects::Object;

/// Views approaching from farther behind the surface than this (cosine to the normal) are skipped
/// as certain self-collisions.
const BEHIND_SURFACE_COS: f64 = -0.5;
/// Quality threshold of the tolerance search: GraspNet's score 1.1 - μ must stay above 0.5.
pub const TOLERANCE_MU: f64 = 0.6;
/// Neighbouring views the tolerance search looks at.
const TOLERANCE_NEIGHBOURS: usize = 40;
/// Radius around a label point holding every scene point a grasp there can touch, m.
const GRIPPER_REACH_M: f64 = 0.13;

/// How densely to label.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LabelConfig {
    /// At most this many label points per object.
    pub max_points: usize,
    /// Label points are at least this far apart, m.
    pub spacing_m: f64,
}

impl Default for LabelConfig {
    fn default() -> Self {
        Self {
            max_points: 96,
            spacing_m: 0.005,
        }
    }
}

fn normal_at(object: &Object, p: &Point3<f64>) -> Vector3<f64> {
    let h = 1e-4;
    let g = Vector3::from_fn(|a, _| {
        let mut e = Vector3::zeros();
        e[a] = h;
        object.sdf(&(p + e)) - object.sdf(&(p - e))
    });
    g.try_normalize(1e-12).unwrap_or_else(Vector3::z)
}

/// Labels an object. `sdf` is its grid SDF (the one written to `textured.sdf`), `surface` its dense
/// surface samples (the `nontextured.ply` points).
pub fn label_object(
    object: &Object,
    sdf: &Sdf,
    surface: &[Point3<f64>],
    config: &LabelConfig,
) -> ObjectLabels {
    let grid = ViewGrid::default();
    let gripper = GripperModel::default();
    let eval_points = voxel_downsample(surface, EVAL_VOXEL_M);
    let points: Vec<Point3<f64>> =
        farthest_point_sampling(surface, config.max_points, config.spacing_m)
            .into_iter()
            .map(|i| surface[i])
            .collect();
    let per_point: Vec<(Vec<f32>, Vec<f32>)> = points
        .par_iter()
        .map(|p| {
            let n = normal_at(object, p);
            let local: Vec<Point3<f64>> = eval_points
                .iter()
                .filter(|q| (*q - p).norm() < GRIPPER_REACH_M)
                .copied()
                .collect();
            let mut width = vec![0.0f32; PER_POINT];
            let mut mu = vec![INVALID; PER_POINT];
            for v in 0..NUM_VIEWS {
                if grid.views()[v].dot(&n) < BEHIND_SURFACE_COS {
                    continue;
                }
                for a in 0..NUM_ANGLES {
                    let r = grid.rotation(v, a);
                    let axis = nalgebra::Unit::new_normalize(r.column(1).into_owned());
                    for (d, &depth) in DEPTHS_M.iter().enumerate() {
                        let center = p + depth * r.column(0);
                        let Some((c1, c2)) =
                            close_jaws(sdf, &center, &axis, MAX_WIDTH_M, ContactOptions::default())
                        else {
                            continue;
                        };
                        let Some(angles) = antipodal_angles(&c1, &c2) else {
                            continue;
                        };
                        let Some(&m) = LABEL_FRICTIONS
                            .iter()
                            .find(|&&m| in_force_closure(&angles, m))
                        else {
                            continue;
                        };
                        let w = ((c1.point - c2.point).norm() + WIDTH_MARGIN_M).min(MAX_WIDTH_M);
                        let g = Grasp::new(*r, *p, w, depth);
                        if gripper.check(&g, &local).collision {
                            continue;
                        }
                        let i = (v * NUM_ANGLES + a) * DEPTHS_M.len() + d;
                        width[i] = w as f32;
                        mu[i] = m as f32;
                    }
                }
            }
            (width, mu)
        })
        .collect();
    let width: Vec<f32> = per_point.iter().flat_map(|x| x.0.iter().copied()).collect();
    let mu: Vec<f32> = per_point.iter().flat_map(|x| x.1.iter().copied()).collect();
    let tolerance = tolerance_labels(&grid, points.len(), &mu);
    ObjectLabels {
        points,
        width,
        mu,
        tolerance,
    }
}

/// The seed paper's tolerance T: for each good grasp, the largest angle on the view sphere within which
/// every neighbouring view (same angle and depth) still has μ below [`TOLERANCE_MU`].
fn tolerance_labels(grid: &ViewGrid, num_points: usize, mu: &[f32]) -> Vec<f32> {
    let views = grid.views();
    let neighbours: Vec<Vec<(usize, f32)>> = views
        .iter()
        .map(|v| {
            let mut n: Vec<(usize, f32)> = views
                .iter()
                .enumerate()
                .map(|(j, w)| (j, v.dot(w).clamp(-1.0, 1.0).acos() as f32))
                .collect();
            n.sort_by(|a, b| a.1.total_cmp(&b.1));
            n.into_iter().skip(1).take(TOLERANCE_NEIGHBOURS).collect()
        })
        .collect();
    let good = |m: f32| m > 0.0 && f64::from(m) < TOLERANCE_MU;
    let mut t = vec![0.0f32; mu.len()];
    for p in 0..num_points {
        for v in 0..NUM_VIEWS {
            for a in 0..NUM_ANGLES {
                for d in 0..DEPTHS_M.len() {
                    if !good(mu[label_index(p, v, a, d)]) {
                        continue;
                    }
                    let mut reach = 0.0;
                    for &(j, ang) in &neighbours[v] {
                        if !good(mu[label_index(p, j, a, d)]) {
                            break;
                        }
                        reach = ang;
                    }
                    t[label_index(p, v, a, d)] = reach;
                }
            }
        }
    }
    t
}

/// An object's labels placed in a scene.
#[derive(Debug, Clone, Copy)]
pub struct PlacedLabels<'a> {
    /// Object → table pose.
    pub pose: Isometry3<f64>,
    /// Its labels.
    pub labels: &'a ObjectLabels,
    /// Its model points (`nontextured.ply`), object frame.
    pub model_points: &'a [Point3<f64>],
}

/// Which label grasps of each placed object collide with the rest of the scene (other objects'
/// model points and the table slab). Invalid label grasps are marked colliding.
pub fn collision_labels(placements: &[PlacedLabels<'_>], table: &[Point3<f64>]) -> Vec<Vec<bool>> {
    let grid = ViewGrid::default();
    let gripper = GripperModel::default();
    let mut scene: Vec<Point3<f64>> = table.to_vec();
    let mut owner: Vec<usize> = vec![usize::MAX; table.len()];
    for (i, placed) in placements.iter().enumerate() {
        for p in voxel_downsample(placed.model_points, EVAL_VOXEL_M) {
            scene.push(placed.pose * p);
            owner.push(i);
        }
    }
    let coords: Vec<[f64; 3]> = scene.iter().map(|p| [p.x, p.y, p.z]).collect();
    let tree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(&coords);
    placements
        .iter()
        .enumerate()
        .map(|(i, placed)| {
            let (pose, labels) = (&placed.pose, placed.labels);
            let per_point: Vec<Vec<bool>> = labels
                .points
                .par_iter()
                .enumerate()
                .map(|(pi, p)| {
                    let c = pose * p;
                    let local: Vec<Point3<f64>> = tree
                        .within_unsorted::<SquaredEuclidean>(
                            &[c.x, c.y, c.z],
                            GRIPPER_REACH_M * GRIPPER_REACH_M,
                        )
                        .into_iter()
                        .filter(|nn| owner[nn.item as usize] != i)
                        .map(|nn| scene[nn.item as usize])
                        .collect();
                    let mut out = vec![true; PER_POINT];
                    for v in 0..NUM_VIEWS {
                        for a in 0..NUM_ANGLES {
                            for d in 0..DEPTHS_M.len() {
                                let idx = label_index(pi, v, a, d);
                                if labels.mu[idx] <= 0.0 {
                                    continue;
                                }
                                let g = label_grasp(labels, &grid, pi, v, a, d).transformed(pose);
                                out[idx - pi * PER_POINT] = gripper.check(&g, &local).collision;
                            }
                        }
                    }
                    out
                })
                .collect();
            per_point.concat()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::{Part, Shape};
    use mmgrasp_geometry::OutOfGrid;
    use ndarray::Array4;

    #[test]
    fn labels_round_trip_through_npz() {
        let obj = Object::new(vec![Part::at_origin(Shape::Cylinder {
            radius: 0.03,
            half_height: 0.05,
        })]);
        let sdf = obj.grid_sdf(1, OutOfGrid::default()).unwrap();
        let surface = obj.surface_points(2000, 2);
        let labels = label_object(
            &obj,
            &sdf,
            &surface,
            &LabelConfig {
                max_points: 2,
                spacing_m: 0.005,
            },
        );
        let dir = tempfile::tempdir().unwrap();
        write_object_labels(dir.path(), 5, &labels).unwrap();
        let back = read_object_labels(dir.path(), 5).unwrap();
        assert_eq!(back.mu, labels.mu);
        assert_eq!(back.width, labels.width);
        assert_eq!(back.tolerance, labels.tolerance, "tolerance read back");
        assert!(back
            .points
            .iter()
            .zip(&labels.points)
            .all(|(a, b)| (a - b).norm() < 1e-6));
        let f = std::fs::File::open(dir.path().join("grasp_label/005_labels.npz")).unwrap();
        let t: Array4<f32> = ndarray_npy::NpzReader::new(f)
            .unwrap()
            .by_name("tolerance")
            .unwrap();
        assert_eq!(t.iter().copied().collect::<Vec<_>>(), labels.tolerance);
    }

    #[test]
    fn box_labels_match_the_evaluator() {
        let obj = Object::new(vec![Part::at_origin(Shape::Cuboid {
            half: Vector3::new(0.03, 0.02, 0.04),
        })]);
        let sdf = obj.grid_sdf(1, OutOfGrid::default()).unwrap();
        let surface = obj.surface_points(4000, 2);
        let labels = label_object(
            &obj,
            &sdf,
            &surface,
            &LabelConfig {
                max_points: 6,
                spacing_m: 0.005,
            },
        );
        assert_eq!(labels.mu.len(), 6 * PER_POINT);
        let valid = labels.mu.iter().filter(|&&m| m > 0.0).count();
        assert!(valid > 500, "{valid} valid label grasps");
        // A valid label, re-scored by the evaluator's own function at its width, holds at its μ.
        let grid = ViewGrid::default();
        let mut checked = 0;
        for i in (0..labels.mu.len())
            .filter(|&i| labels.mu[i] > 0.0)
            .step_by(97)
        {
            let (p, rest) = (i / PER_POINT, i % PER_POINT);
            let (v, a, d) = (rest / (NUM_ANGLES * 4), (rest / 4) % NUM_ANGLES, rest % 4);
            let g = label_grasp(&labels, &grid, p, v, a, d);
            let axis = nalgebra::Unit::new_normalize(g.closing_axis());
            let (c1, c2) = close_jaws(
                &sdf,
                &g.jaw_center(),
                &axis,
                MAX_WIDTH_M,
                ContactOptions::default(),
            )
            .unwrap();
            let ang = antipodal_angles(&c1, &c2).unwrap();
            assert!(in_force_closure(&ang, f64::from(labels.mu[i])));
            assert!(
                !GripperModel::default()
                    .check(&g, &voxel_downsample(&surface, EVAL_VOXEL_M))
                    .collision
            );
            checked += 1;
        }
        assert!(checked > 3);
        assert!(labels.tolerance.iter().any(|&t| t > 0.0));
    }
}
