//! Whether a candidate's gripper sweeps into another object on its way in
//! ([`mmgrasp_geometry::neighbour_clearance`]), so that among the candidates the order puts
//! together (one box, or the likely boxes' pool, [`crate::ranking`]) those that do not are offered
//! first: the evaluator's gripper check sees the closed grasp with 2 cm of finger only, and a
//! finger or palm that comes down on a neighbour moves it, and the simulation's trial fails.
//!
//! Only a sweep into the neighbours' points ranks a candidate behind. Ranking by margins of 5 mm
//! and 2 cm as well, and by deeper fingers next, moved about as many first attempts from a
//! success to a miss as it saved from a disturbance (docs/simulation.md, 2026-12-24,
//! twenty-fifth session).

use mmgrasp_geometry::neighbour_clearance::ApproachSweep;
use mmgrasp_geometry::{Grasp, GraspGroup, Point3};

use crate::boxes::ObjectBox;

/// A candidate's risk of failing in execution, lower first.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord)]
pub struct ExecutionRisk {
    /// The gripper comes down on another object's points on its way in.
    pub crowds_a_neighbour: bool,
}

impl ExecutionRisk {
    /// The risk of `g` against `neighbours` (other objects' points, the grasp's frame).
    pub fn of(g: &Grasp, neighbours: &[Point3<f64>], sweep: &ApproachSweep) -> Self {
        Self {
            crowds_a_neighbour: sweep.crowds(g, neighbours, 0.0),
        }
    }
}

/// For each grasp of `grasps` (in the box `boxes_of` names, whose points index `workspace`), its
/// risks against the other boxes' points.
pub fn execution_risks(
    grasps: &GraspGroup,
    boxes_of: &[Option<usize>],
    boxes: &[ObjectBox],
    workspace: &[Point3<f64>],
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
        .map(|(g, &own)| {
            let slot = own.unwrap_or(boxes.len());
            let points = neighbours[slot].get_or_insert_with(|| others(own));
            ExecutionRisk::of(g, points, &sweep)
        })
        .collect()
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
        let risk = |crowds_a_neighbour| ExecutionRisk { crowds_a_neighbour };
        let r = execution_risks(&grasps, &[Some(0), Some(0)], &boxes, &workspace);
        assert_eq!(r, vec![risk(true), risk(false)]);
        // Counted as grasps on the neighbour, the neighbour is theirs and the post between the
        // fingers is the other object.
        let own = execution_risks(&grasps, &[Some(1), Some(1)], &boxes, &workspace);
        assert_eq!(own, vec![risk(true), risk(true)]);
    }
}
