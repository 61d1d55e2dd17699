//! Each object's candidates squared up to its observed points
//! ([`mmgrasp_geometry::refine::square_up`]) before they are offered: the refined grasp replaces a
//! candidate only when it passes the same checks (the gripper against the whole cloud, the
//! fingers above the table, the caller's own test). The candidates' features, and so the policy's
//! choice, stay those of the grasps the geometric branch proposed.

use mmgrasp_geometry::gripper::GripperModel;
use mmgrasp_geometry::gripper_spec::GripperSpec;
use mmgrasp_geometry::refine::{square_ups, Refinement};
use mmgrasp_geometry::table_clearance::TableClearance;
use mmgrasp_geometry::workspace::Plane;
use mmgrasp_geometry::{Grasp, GraspGroup, Point3};
use mmgrasp_net::collision::CollisionCloud;
use mmgrasp_net::model::Feasible;

use crate::boxes::ObjectBox;

/// Replaces each grasp of `grasps` whose box (`boxes_of`, indices into `boxes`, whose points index
/// `workspace`) is known by its squared-up version where that passes: no collision with `cloud`,
/// clear of `table`, and `feasible`. Returns, per grasp, whether it was replaced.
pub fn square_up_candidates(
    grasps: &mut GraspGroup,
    boxes_of: &[Option<usize>],
    boxes: &[ObjectBox],
    workspace: &[Point3<f64>],
    cloud: &[Point3<f64>],
    table: Option<Plane>,
    feasible: Option<Feasible>,
) -> Vec<bool> {
    let spec = GripperSpec::default();
    let checker = CollisionCloud::new(cloud, spec);
    let clearance = table.map(TableClearance::new);
    let refinement = Refinement {
        down: table.map(|t| -t.normal.into_inner()),
        max_width_m: spec.max_width_m,
        gripper: GripperModel::default(),
    };
    let passes = |s: &Grasp| {
        checker.passes(s, &checker.near(&s.translation))
            && clearance.is_none_or(|c| c.clears(s))
            && feasible.is_none_or(|f| (f.0)(s))
    };
    // Several candidates share a box: its points are gathered once.
    let mut objects: Vec<Option<Vec<Point3<f64>>>> = vec![None; boxes.len()];
    let mut replaced = vec![false; grasps.len()];
    for ((g, b), r) in grasps.grasps.iter_mut().zip(boxes_of).zip(&mut replaced) {
        let Some(b) = *b else { continue };
        let object = objects[b]
            .get_or_insert_with(|| boxes[b].points.iter().map(|&j| workspace[j]).collect());
        if let Some(s) = square_ups(g, object, &refinement).into_iter().find(passes) {
            *g = s;
            *r = true;
        }
    }
    replaced
}

#[cfg(test)]
mod tests {
    use super::*;
    use mmgrasp_geometry::{Matrix3, Vector3};

    /// A 4 cm cube on the table (z up, the table at z = 0), its top and sides on a 2 mm grid.
    fn cube(at: [f64; 2]) -> Vec<Point3<f64>> {
        let mut pts = Vec::new();
        for i in 0..=20 {
            for j in 0..=20 {
                let (x, y) = (
                    at[0] + f64::from(i) * 0.002 - 0.02,
                    at[1] + f64::from(j) * 0.002 - 0.02,
                );
                pts.push(Point3::new(x, y, 0.04));
                if i == 0 || j == 0 || i == 20 || j == 20 {
                    pts.extend((0..20).map(|k| Point3::new(x, y, f64::from(k) * 0.002)));
                }
            }
        }
        pts
    }

    fn the_box(n: usize) -> ObjectBox {
        ObjectBox {
            points: (0..n).collect(),
            image: [0.0; 4],
            centroid: Point3::origin(),
            extent: Vector3::zeros(),
            colour: [0.0; 3],
        }
    }

    /// A grasp from straight down (-z) at the cube's corner, closing on its diagonal.
    fn corner_grasp() -> Grasp {
        let x = -Vector3::z();
        let y = Vector3::new(1.0, 1.0, 0.0).normalize();
        Grasp::new(
            Matrix3::from_columns(&[x, y, x.cross(&y)]),
            Point3::new(0.012, 0.012, 0.04),
            0.07,
            0.02,
        )
    }

    fn table() -> Option<Plane> {
        Some(Plane {
            normal: nalgebra::Unit::new_normalize(Vector3::z()),
            offset: 0.0,
        })
    }

    /// [`square_up_candidates`] of corner grasps in `boxes_of` on the cube at the origin, against
    /// `cloud`: how many were replaced and the grasps.
    fn squared(
        boxes_of: &[Option<usize>],
        cloud: &[Point3<f64>],
        feasible: Option<Feasible>,
    ) -> (usize, Vec<Grasp>) {
        let object = cube([0.0, 0.0]);
        let boxes = [the_box(object.len())];
        let mut grasps = GraspGroup::new(vec![corner_grasp(); boxes_of.len()]);
        let replaced = square_up_candidates(
            &mut grasps,
            boxes_of,
            &boxes,
            &object,
            cloud,
            table(),
            feasible,
        );
        (replaced.iter().filter(|r| **r).count(), grasps.grasps)
    }

    #[test]
    fn a_corner_grasp_is_squared_up_where_it_passes_and_kept_where_not() {
        let object = cube([0.0, 0.0]);
        let (n, grasps) = squared(&[Some(0), None], &object, None);
        assert_eq!(n, 1);
        let s = grasps[0];
        // Across a face, over the middle, the width the cube's and a little.
        let c = s.closing_axis();
        assert!(c.x.abs() > 0.999 || c.y.abs() > 0.999, "closing {c:?}");
        assert!((s.translation.x.powi(2) + s.translation.y.powi(2)).sqrt() < 0.011);
        assert!(s.width > 0.04 && s.width < 0.05, "width {}", s.width);
        assert_eq!(grasps[1], corner_grasp(), "a grasp in no box is kept");

        // The caller's test rejects every squared-up grasp: the candidate stays.
        let never = |_: &Grasp| false;
        let (n, kept) = squared(&[Some(0)], &object, Some(Feasible(&never)));
        assert_eq!((n, kept[0]), (0, corner_grasp()));

        // A neighbour against the cube's sides fills where the fingers would go: kept too.
        let mut cloud = object.clone();
        for side in [-1.0, 1.0] {
            cloud.extend(cube([side * 0.046, 0.0]));
            cloud.extend(cube([0.0, side * 0.046]));
        }
        let (n, blocked) = squared(&[Some(0)], &cloud, None);
        assert_eq!((n, blocked[0]), (0, corner_grasp()));
    }
}
