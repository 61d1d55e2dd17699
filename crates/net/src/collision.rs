//! The optional collision filter of the decoded grasps (Sec. III-A's grasp heads, as GraspNet's
//! baselines do): a grasp whose gripper meets a point of the observed cloud, or closes on fewer than
//! the evaluator's 10 points, is dropped, by the same check the evaluator runs against the models.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use mmgrasp_geometry::gripper_spec::GripperSpec;
use mmgrasp_geometry::{GraspGroup, Point3};
use rayon::prelude::*;

/// Points farther than this from a grasp's centre cannot touch its gripper (palm, fingers, 10 cm
/// opening), m.
const REACH_M: f64 = 0.15;

/// The grasps of `grasps` that pass the gripper check against `cloud` (same frame), in their order.
pub fn collision_filter(grasps: &GraspGroup, cloud: &[Point3<f64>]) -> GraspGroup {
    collision_filter_with(grasps, cloud, &GripperSpec::default())
}

/// [`collision_filter`] for the given gripper (grasps it cannot make are dropped too).
pub fn collision_filter_with(
    grasps: &GraspGroup,
    cloud: &[Point3<f64>],
    gripper: &GripperSpec,
) -> GraspGroup {
    let keep = collision_mask_with(grasps, cloud, gripper);
    GraspGroup::new(
        grasps
            .grasps
            .iter()
            .zip(keep)
            .filter(|(_, k)| *k)
            .map(|(g, _)| *g)
            .collect(),
    )
}

/// Per grasp of `grasps`, whether it passes the gripper check against `cloud` (same frame).
pub fn collision_mask(grasps: &GraspGroup, cloud: &[Point3<f64>]) -> Vec<bool> {
    collision_mask_with(grasps, cloud, &GripperSpec::default())
}

/// Per grasp, whether `gripper` can make it (stroke, finger length) and its fingers and palm
/// (sized by `gripper`) pass the check against `cloud`.
pub fn collision_mask_with(
    grasps: &GraspGroup,
    cloud: &[Point3<f64>],
    gripper: &GripperSpec,
) -> Vec<bool> {
    let coords: Vec<[f64; 3]> = cloud.iter().map(|p| [p.x, p.y, p.z]).collect();
    let tree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(&coords);
    let reach = REACH_M.max(gripper.reach_m());
    grasps
        .grasps
        .par_iter()
        .map(|g| {
            if !gripper.can_make(g) {
                return false;
            }
            let t = g.translation;
            let near: Vec<Point3<f64>> = tree
                .within_unsorted::<SquaredEuclidean>(&[t.x, t.y, t.z], reach * reach)
                .iter()
                .map(|n| cloud[n.item as usize])
                .collect();
            !gripper.model_for(g).check(g, &near).failed()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use mmgrasp_geometry::{Grasp, Matrix3, Vector3};

    #[test]
    fn keeps_a_grasp_around_a_block_and_drops_one_through_it() {
        // A 3 cm block of points on a 2 mm grid around the origin.
        let mut cloud = Vec::new();
        for i in 0..16 {
            for j in 0..16 {
                for k in 0..16 {
                    let c = |n: i32| f64::from(n) * 0.002 - 0.015;
                    cloud.push(Point3::new(c(i), c(j), c(k)));
                }
            }
        }
        // Top-down: approach +z, closing along y.
        let r = Matrix3::from_columns(&[Vector3::z(), Vector3::y(), -Vector3::x()]);
        let around = Grasp::new(r, Point3::new(0.0, 0.0, -0.01), 0.06, 0.02);
        let through = Grasp::new(r, Point3::new(0.0, 0.0, -0.01), 0.01, 0.02);
        let kept = collision_filter(&GraspGroup::new(vec![through, around]), &cloud);
        assert_eq!(kept.grasps, vec![around]);
    }
}
