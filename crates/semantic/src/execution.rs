//! Whether a candidate's gripper sweeps into another object on its way in
//! ([`mmgrasp_geometry::neighbour_clearance`]), so that among the candidates the order puts
//! together (one box, or the likely boxes' pool, [`crate::ranking`]) those that do not are offered
//! first: the evaluator's gripper check sees the closed grasp with 2 cm of finger only, and a
//! finger or palm that comes down on a neighbour moves it, and the simulation's trial fails.
//!
//! Next after the sweep comes whether squaring up ([`crate::square_up`]) replaced a candidate on an
//! object: one that none of its squared-up versions could replace closes where the rotation
//! head's bins put it, across an edge or a corner (strict protocol, seeds 0-299: in one action
//! 173 → 176 of 300, 4 trials gained and 1 lost, within noise; docs/simulation.md,
//! twenty-eighth session).
//!
//! Ranking by margins of 5 mm and 2 cm as well, and by deeper fingers next, moved about as many
//! first attempts from a success to a miss as it saved from a disturbance (docs/simulation.md,
//! 2026-12-24, twenty-fifth session).

use mmgrasp_geometry::grip::GripFeatures;
use mmgrasp_geometry::neighbour_clearance::ApproachSweep;
use mmgrasp_geometry::workspace::Plane;
use mmgrasp_geometry::{Grasp, GraspGroup, Point3};

use crate::boxes::ObjectBox;

/// A candidate's risk of failing in execution, lower first (compared field by field, in order).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord)]
pub struct ExecutionRisk {
    /// The gripper comes down on another object's points on its way in.
    pub crowds_a_neighbour: bool,
    /// On an object, but none of its squared-up versions passed the checks
    /// ([`crate::square_up`]): it closes as the rotation head's 15° bins put it, often across an
    /// edge or a corner.
    pub not_squared_up: bool,
}

impl ExecutionRisk {
    /// The risk of `g` against `neighbours` (other objects' points, the grasp's frame), on an
    /// object where squaring up did not replace it when `not_squared_up`.
    pub fn of(
        g: &Grasp,
        neighbours: &[Point3<f64>],
        not_squared_up: bool,
        sweep: &ApproachSweep,
    ) -> Self {
        Self {
            crowds_a_neighbour: sweep.crowds(g, neighbours, 0.0),
            not_squared_up,
        }
    }
}

/// For each grasp of `grasps` (in the box `boxes_of` names, whose points index `workspace`), its
/// risks against the other boxes' points; `squared_up` (empty: not squared up at all) says which
/// grasps were replaced by a squared-up version.
pub fn execution_risks(
    grasps: &GraspGroup,
    boxes_of: &[Option<usize>],
    boxes: &[ObjectBox],
    workspace: &[Point3<f64>],
    squared_up: &[bool],
) -> Vec<ExecutionRisk> {
    let sweep = ApproachSweep::default();
    let others = |own: Option<usize>| -> Vec<Point3<f64>> {
        boxes
            .iter()
            .enumerate()
            .filter(|&(b, _)| Some(b) != own)
            .flat_map(|(_, o)| o.points.iter().map(|&j| workspace[j]))
            .collect()
    };
    // Several candidates share a box: its neighbours are gathered once (the last slot: no box).
    let mut neighbours: Vec<Option<Vec<Point3<f64>>>> = vec![None; boxes.len() + 1];
    grasps
        .grasps
        .iter()
        .zip(boxes_of)
        .enumerate()
        .map(|(k, (g, &own))| {
            let slot = own.unwrap_or(boxes.len());
            let points = neighbours[slot].get_or_insert_with(|| others(own));
            let not_squared_up = own.is_some() && squared_up.get(k) == Some(&false);
            ExecutionRisk::of(g, points, not_squared_up, &sweep)
        })
        .collect()
}

/// Object points farther than this from a grasp point lie outside its opened gripper, m (6 cm of
/// finger back along the approach, 6 cm of half opening, 1 cm of finger height: 8.6 cm).
const GRIP_REACH_M: f64 = 0.09;

/// For each grasp of `grasps`, what the camera shows between its fingers
/// ([`GripFeatures::of`]) among the boxes' points (objects, the table removed; they index
/// `workspace`).
pub fn grip_features(
    grasps: &GraspGroup,
    boxes: &[ObjectBox],
    workspace: &[Point3<f64>],
    table: &Plane,
) -> Vec<GripFeatures> {
    let objects: Vec<Point3<f64>> = boxes
        .iter()
        .flat_map(|b| b.points.iter().map(|&j| workspace[j]))
        .collect();
    grasps
        .grasps
        .iter()
        .map(|g| grip_of(g, &objects, table))
        .collect()
}

/// What the camera shows between the fingers of `g` among `objects` (object points, the table
/// removed, the grasp's frame; [`GripFeatures::of`] on those within its reach).
pub fn grip_of(g: &Grasp, objects: &[Point3<f64>], table: &Plane) -> GripFeatures {
    let near: Vec<Point3<f64>> = objects
        .iter()
        .copied()
        .filter(|p| (p - g.translation).norm() < GRIP_REACH_M)
        .collect();
    GripFeatures::of(g, &near, table)
}

#[cfg(test)]
mod tests {
    use super::*;
    use mmgrasp_geometry::{Matrix3, Vector3};

    fn column(at: [f64; 2], height: f64) -> Vec<Point3<f64>> {
        (0..=(height / 0.005) as usize)
            .map(|k| Point3::new(at[0], at[1], k as f64 * 0.005))
            .collect()
    }

    fn the_box(points: std::ops::Range<usize>) -> ObjectBox {
        ObjectBox {
            points: points.collect(),
            image: [0.0; 4],
            centroid: Point3::origin(),
            extent: Vector3::zeros(),
            colour: [0.0; 3],
        }
    }

    /// Straight down onto the post's top, closing along `closing`.
    fn grasp(closing: Vector3<f64>) -> Grasp {
        let down = -Vector3::z();
        Grasp::new(
            Matrix3::from_columns(&[down, closing, down.cross(&closing)]),
            Point3::new(0.0, 0.0, 0.05),
            0.03,
            0.04,
        )
    }

    #[test]
    fn a_grasp_whose_palm_comes_down_on_a_neighbour_ranks_behind_one_across() {
        // A target post 6 cm tall at the origin, a neighbour 8 cm tall 5 cm along x.
        let mut workspace = column([0.0, 0.0], 0.06);
        let n = workspace.len();
        workspace.extend(column([0.05, 0.0], 0.08));
        let boxes = [the_box(0..n), the_box(n..workspace.len())];
        // Closing along x the palm, which spans the whole stroke, comes down to 2 cm above the
        // grasp point (7 cm), 1 cm below the neighbour's top; closing along y the neighbour is
        // 4 cm off the fingers' side and the palm's.
        let grasps = GraspGroup::new(vec![grasp(Vector3::x()), grasp(Vector3::y())]);
        let risk = |crowds_a_neighbour| ExecutionRisk {
            crowds_a_neighbour,
            not_squared_up: false,
        };
        let r = execution_risks(&grasps, &[Some(0), Some(0)], &boxes, &workspace, &[]);
        assert_eq!(r, vec![risk(true), risk(false)]);
        // Counted as grasps on the neighbour, the neighbour is theirs and the post between the
        // fingers is the other object.
        let own = execution_risks(&grasps, &[Some(1), Some(1)], &boxes, &workspace, &[]);
        assert_eq!(own, vec![risk(true), risk(true)]);
    }

    #[test]
    fn a_grasp_on_an_object_that_no_squared_up_version_replaced_ranks_behind() {
        let workspace = column([0.0, 0.0], 0.06);
        let boxes = [the_box(0..workspace.len())];
        let g = grasp(Vector3::y());
        let grasps = GraspGroup::new(vec![g, g, g]);
        // The first was squared up, the second not; the third lies in no box.
        let r = execution_risks(
            &grasps,
            &[Some(0), Some(0), None],
            &boxes,
            &workspace,
            &[true, false, false],
        );
        let flags: Vec<bool> = r.iter().map(|r| r.not_squared_up).collect();
        assert_eq!(flags, vec![false, true, false]);
        assert!(r[0] < r[1]);
        // Without squaring up at all, nothing is flagged.
        let none = execution_risks(&grasps, &[Some(0), Some(0), None], &boxes, &workspace, &[]);
        assert!(none.iter().all(|r| !r.not_squared_up));
        // Crowding a neighbour still weighs more than not being squared up.
        let crowds = ExecutionRisk {
            crowds_a_neighbour: true,
            not_squared_up: false,
        };
        assert!(r[1] < crowds);
    }
}
