//! The optional collision filter of the decoded grasps (Sec. III-A's grasp heads, as GraspNet's
//! baselines do): a grasp whose gripper meets a point of the observed cloud, or closes on fewer than
//! the evaluator's 10 points, is dropped, by the same check the evaluator runs against the models.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use mmgrasp_geometry::gripper_spec::GripperSpec;
use mmgrasp_geometry::{Grasp, GraspGroup, Point3};
use rayon::prelude::*;

/// Points farther than this from a grasp's centre cannot touch its gripper (palm, fingers, 10 cm
/// opening), m.
const REACH_M: f64 = 0.15;

/// How much wider than predicted the jaws open where the observed cloud leaves room, m. The width
/// head regresses the label width (contact distance + 1 cm) and errs either way; a jaw that opens
/// too narrow closes into the object's unseen back and fails the evaluator's collision check, one
/// that opens wider costs only where a neighbour stands, and there the predicted width is kept.
/// Chosen on the validation frames (scenes 95-99, the shipped model): AP 55.5 as predicted; 63.1,
/// 64.4, 65.2, 65.5, 64.8, 63.7, 62.5 at 5, 7.5, 10, 12.5, 15, 20, 30 mm (docs/geometric-branch.md).
pub const WIDTH_MARGIN_M: f64 = 0.0125;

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

/// Per grasp, whether `gripper` can make it (stroke, finger length) and its fingers and palm
/// (sized by `gripper`) pass the check against `cloud`.
pub fn collision_mask_with(
    grasps: &GraspGroup,
    cloud: &[Point3<f64>],
    gripper: &GripperSpec,
) -> Vec<bool> {
    let checker = CollisionCloud::new(cloud, *gripper);
    grasps
        .grasps
        .par_iter()
        .map(|g| checker.passes(g, &checker.near(&g.translation)))
        .collect()
}

/// [`collision_filter`] with the jaws opened `margin_m` wider than each grasp's width (up to the
/// gripper's widest) where that passes, else as predicted: a grasp that passes neither is dropped.
pub fn widened_collision_filter(
    grasps: &GraspGroup,
    cloud: &[Point3<f64>],
    margin_m: f64,
) -> GraspGroup {
    let gripper = GripperSpec::default();
    let checker = CollisionCloud::new(cloud, gripper);
    let kept: Vec<Option<Grasp>> = grasps
        .grasps
        .par_iter()
        .map(|g| {
            let near = checker.near(&g.translation);
            let wider = Grasp {
                width: (g.width + margin_m).min(gripper.max_width_m).max(g.width),
                ..*g
            };
            // No margin (or no room below the widest): one check, as `collision_filter`.
            let widened = (wider.width > g.width).then_some(wider);
            widened
                .into_iter()
                .chain([*g])
                .find(|x| checker.passes(x, &near))
        })
        .collect();
    GraspGroup::new(kept.into_iter().flatten().collect())
}

/// An observed cloud indexed once for checking many grasps against it; grasps that share a centre
/// (the cells of one seed's row) share its neighbourhood ([`Self::near`]).
pub struct CollisionCloud<'a> {
    cloud: &'a [Point3<f64>],
    tree: ImmutableKdTree<f64, 3>,
    gripper: GripperSpec,
    reach_m: f64,
}

impl<'a> CollisionCloud<'a> {
    /// `cloud` (the grasps' frame) for `gripper`.
    pub fn new(cloud: &'a [Point3<f64>], gripper: GripperSpec) -> Self {
        let coords: Vec<[f64; 3]> = cloud.iter().map(|p| [p.x, p.y, p.z]).collect();
        Self {
            cloud,
            tree: ImmutableKdTree::new_from_slice(&coords),
            reach_m: REACH_M.max(gripper.reach_m()),
            gripper,
        }
    }

    /// The points a gripper whose grasp centre is `centre` can touch.
    pub fn near(&self, centre: &Point3<f64>) -> Vec<Point3<f64>> {
        self.tree
            .within_unsorted::<SquaredEuclidean>(
                &[centre.x, centre.y, centre.z],
                self.reach_m * self.reach_m,
            )
            .iter()
            .map(|n| self.cloud[n.item as usize])
            .collect()
    }

    /// Whether the gripper can make `g` and passes the check against `near` ([`Self::near`] of
    /// `g`'s centre).
    pub fn passes(&self, g: &Grasp, near: &[Point3<f64>]) -> bool {
        self.gripper.can_make(g) && !self.gripper.model_for(g).check(g, near).failed()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mmgrasp_geometry::{Matrix3, Vector3};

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
        // Widened: the jaws open 1 cm wider where nothing stands in the way.
        let wider = widened_collision_filter(&GraspGroup::new(vec![through, around]), &cloud, 0.01);
        assert_eq!(wider.grasps.len(), 1);
        assert!((wider.grasps[0].width - 0.07).abs() < 1e-12);
        // With a neighbour's wall just outside the predicted jaws, the predicted width is kept.
        let mut walled = cloud.clone();
        for i in 0..16 {
            for k in 0..16 {
                let c = |n: i32| f64::from(n) * 0.002 - 0.015;
                walled.push(Point3::new(c(i), 0.042, c(k) - 0.01));
            }
        }
        let kept = widened_collision_filter(&GraspGroup::new(vec![around]), &walled, 0.01);
        assert_eq!(kept.grasps, vec![around]);
        // No margin: the plain filter.
        let plain = widened_collision_filter(&GraspGroup::new(vec![through, around]), &cloud, 0.0);
        assert_eq!(plain.grasps, vec![around]);
    }
}
