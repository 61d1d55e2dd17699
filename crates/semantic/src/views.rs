//! Several cameras' answers to one instruction fused into one ranking (the simulation's three
//! cameras, `specs/sim-benchmark.md`). Each camera's [`GroundedGrasps`] comes from its own frame;
//! here a candidate of any camera is judged by all of them:
//! - **which object it is on**: its object's probability is the mean over the cameras of the
//!   probability each gives its box of that object (the box sharing the most points with the
//!   candidate's own, [`MIN_SHARED_POINTS`]; 0 where a camera has none), so an object that only
//!   one camera takes for the target counts for a third;
//! - **whether it crowds a neighbour**: its gripper's sweep ([`ApproachSweep`]) is checked
//!   against every camera's other objects, which see behind what the candidate's own camera
//!   cannot;
//! - **whether it holds**: the hold model ([`crate::hold::FITTED`]) on the grip measures of every
//!   camera that sees its object and the table, averaged ([`HoldFrom::EveryCamera`]), or on its
//!   own camera's alone ([`HoldFrom::OwnCamera`]);
//! - **"not found"**: when most cameras answer it.
//!
//! The order then follows [`crate::ranking::likely_boxes_by_score`]'s: the candidates on objects at
//! least [`LIKELY_BOX_FRACTION`] as probable as the most probable one first, the least risky and
//! then the likeliest to hold first; then the others, the most probable object first.
//!
//! Measured in the simulation (strict protocol, one attempt; docs/simulation.md, thirty-fifth
//! session): each camera alone succeeds in about as many trials (59 / 59 / 52 of seeds
//! 2000-2099, front / left / right) but in different ones (78 by at least one). Fused, 250 of
//! seeds 2000-2399 against 238 for the front camera alone, but level (116 against 117) on the
//! two blocks that chose nothing; the fused pool holds a candidate that works in 80-84 of 100
//! decisions.

use std::collections::{HashMap, HashSet};

use mmgrasp_geometry::neighbour_clearance::ApproachSweep;
use mmgrasp_geometry::workspace::Plane;
use mmgrasp_geometry::{Grasp, Isometry3, Point3};

use crate::execution::{grip_of, ExecutionRisk};
use crate::hold::FITTED;
use crate::pipeline::GroundedGrasps;
use crate::ranking::LIKELY_BOX_FRACTION;

/// For a candidate on no box: a camera's box shows its object when one of its points lies this
/// close to the grasp point, m (the grasp point lies between the fingers, on the surface the
/// camera that found it sees; a neighbour's points are farther).
pub const SAME_OBJECT_M: f64 = 0.02;

/// Two cameras' boxes show one object where at least this many of one's points lie in the
/// 1 cm voxels around the other's ([`OVERLAP_VOXEL_M`]): all three cameras look down at 45°, so
/// an object's top is seen by each that sees it at all.
pub const MIN_SHARED_POINTS: usize = 10;

/// The voxel size by which two cameras' points count as the same surface, m: about the sensor's
/// noise and the cameras' pixel footprint on the table together.
pub const OVERLAP_VOXEL_M: f64 = 0.01;

/// One camera's answer and where the camera is.
#[derive(Debug, Clone, Copy)]
pub struct ViewAnswer<'a> {
    /// Camera → base.
    pub base_from_camera: Isometry3<f64>,
    pub answer: &'a GroundedGrasps,
}

/// A candidate of one camera, judged by all.
#[derive(Debug, Clone, PartialEq)]
pub struct FusedCandidate {
    /// The grasp, base frame.
    pub grasp: Grasp,
    /// The camera it came from ([`fuse`]'s `views` index) and its rank there.
    pub view: usize,
    pub rank: usize,
    /// The mean over the cameras of the probability of the box each sees at the grasp.
    pub object_probability: f64,
    /// The hold model's probability on its own camera's grip measures (0 without them).
    pub hold: f64,
    /// Its risk, crowding checked against every camera's other objects.
    pub risk: ExecutionRisk,
}

/// The fused ranking.
#[derive(Debug, Clone, PartialEq)]
pub struct FusedGrasps {
    /// Every camera's candidates, the first the chosen grasp.
    pub ranked: Vec<FusedCandidate>,
    /// How many cameras answered "not found".
    pub views_not_found: usize,
    /// "Not found" by most of the cameras: nothing should be executed.
    pub not_found: bool,
}

/// Whose grip measures judge whether a candidate holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HoldFrom {
    /// Its own camera's, as that camera ranked it.
    #[default]
    OwnCamera,
    /// The mean of the hold model's probability over every camera that sees its object and the
    /// table.
    EveryCamera,
}

/// One camera's objects in the base frame: per box, its points.
struct BaseBoxes {
    points: Vec<Vec<Point3<f64>>>,
    probabilities: Vec<f64>,
    /// Every box's points in the camera's own frame, and its table there.
    camera_objects: Vec<Point3<f64>>,
    table: Option<Plane>,
}

impl BaseBoxes {
    fn of(view: &ViewAnswer) -> Self {
        let a = view.answer;
        let points = a
            .boxes
            .iter()
            .map(|b| {
                b.points
                    .iter()
                    .map(|&j| view.base_from_camera * a.workspace[j])
                    .collect()
            })
            .collect();
        let probabilities = a
            .box_probabilities
            .clone()
            .unwrap_or_else(|| vec![0.0; a.boxes.len()]);
        let camera_objects = a
            .boxes
            .iter()
            .flat_map(|b| b.points.iter().map(|&j| a.workspace[j]))
            .collect();
        Self {
            points,
            probabilities,
            camera_objects,
            table: a.table,
        }
    }

    /// The box with a point nearest `p`, within [`SAME_OBJECT_M`].
    fn at(&self, p: &Point3<f64>) -> Option<usize> {
        self.points
            .iter()
            .enumerate()
            .filter_map(|(b, pts)| {
                let d = pts
                    .iter()
                    .map(|q| (q - p).norm_squared())
                    .fold(f64::INFINITY, f64::min);
                (d <= SAME_OBJECT_M * SAME_OBJECT_M).then_some((b, d))
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(b, _)| b)
    }

    /// The voxels of box `b`'s points and their 26 neighbours.
    fn voxels_around(&self, b: usize) -> HashSet<[i64; 3]> {
        let mut set = HashSet::new();
        for p in &self.points[b] {
            let c = voxel(p);
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        set.insert([c[0] + dx, c[1] + dy, c[2] + dz]);
                    }
                }
            }
        }
        set
    }

    /// For each of `self`'s boxes (its voxels `around`, [`Self::voxels_around`]), the boxes of
    /// `other` that share at least [`MIN_SHARED_POINTS`] with it (pieces of one object a camera
    /// split), the most shared first.
    fn matches(around: &[HashSet<[i64; 3]>], other: &BaseBoxes) -> Vec<Vec<usize>> {
        around
            .iter()
            .map(|around| {
                let mut shared: Vec<(usize, usize)> = other
                    .points
                    .iter()
                    .enumerate()
                    .map(|(o, pts)| (o, pts.iter().filter(|p| around.contains(&voxel(p))).count()))
                    .filter(|&(_, n)| n >= MIN_SHARED_POINTS)
                    .collect();
                shared.sort_by_key(|&(o, n)| (std::cmp::Reverse(n), o));
                shared.into_iter().map(|(o, _)| o).collect()
            })
            .collect()
    }

    /// Every box's points but those of `own`.
    fn others(&self, own: &[usize]) -> Vec<Point3<f64>> {
        self.points
            .iter()
            .enumerate()
            .filter(|&(b, _)| !own.contains(&b))
            .flat_map(|(_, pts)| pts.iter().copied())
            .collect()
    }
}

fn voxel(p: &Point3<f64>) -> [i64; 3] {
    [p.x, p.y, p.z].map(|c| (c / OVERLAP_VOXEL_M).floor() as i64)
}

/// Fuses the cameras' answers (each its candidates in its own frame) into one base-frame ranking.
pub fn fuse(views: &[ViewAnswer], hold_from: HoldFrom) -> FusedGrasps {
    let bases: Vec<BaseBoxes> = views.iter().map(BaseBoxes::of).collect();
    // matches[v][w][b]: camera w's boxes showing camera v's box b's object, the likeliest first
    // (empty for w = v, where a candidate's box is its own).
    let matches: Vec<Vec<Vec<Vec<usize>>>> = bases
        .iter()
        .enumerate()
        .map(|(v, a)| {
            let around: Vec<HashSet<[i64; 3]>> =
                (0..a.points.len()).map(|b| a.voxels_around(b)).collect();
            bases
                .iter()
                .enumerate()
                .map(|(w, b)| {
                    if w == v {
                        Vec::new()
                    } else {
                        BaseBoxes::matches(&around, b)
                    }
                })
                .collect()
        })
        .collect();
    let sweep = ApproachSweep::default();
    // Neighbour points per (camera, own boxes), gathered once.
    let mut neighbours: HashMap<(usize, Vec<usize>), Vec<Point3<f64>>> = HashMap::new();
    let mut ranked = Vec::new();
    for (v, view) in views.iter().enumerate() {
        for (rank, r) in view.answer.ranked.iter().enumerate() {
            let grasp = r.grasp.transformed(&view.base_from_camera);
            let p = Point3::from(grasp.translation.coords);
            let mut probability = 0.0;
            let mut crowds = false;
            let own_hold = r.grip.map(|f| FITTED.probability(&f));
            let (mut holds, mut judged) =
                (own_hold.unwrap_or(0.0), usize::from(own_hold.is_some()));
            for (w, base) in bases.iter().enumerate() {
                // An object a camera does not see has no box there, and nothing of it is crowded.
                let own: Vec<usize> = match (w == v, r.object) {
                    (true, own) => own.into_iter().collect(),
                    (false, Some(b)) => matches[v][w][b].clone(),
                    (false, None) => base.at(&p).into_iter().collect(),
                };
                probability += own
                    .first()
                    .and_then(|&b| base.probabilities.get(b))
                    .copied()
                    .unwrap_or(0.0);
                // The pipeline checked the own camera's sweep already, where it took risks.
                if w != v || r.risk.is_none() {
                    let points = neighbours
                        .entry((w, own.clone()))
                        .or_insert_with(|| base.others(&own));
                    // The sweep is checked in the base frame: it is rigid, so any frame serves.
                    crowds |= sweep.crowds(&grasp, points, 0.0);
                }
                if let (HoldFrom::EveryCamera, false, false, Some(table)) =
                    (hold_from, w == v, own.is_empty(), base.table)
                {
                    let g = grasp.transformed(&views[w].base_from_camera.inverse());
                    holds += FITTED.probability(&grip_of(&g, &base.camera_objects, &table));
                    judged += 1;
                }
            }
            let risk = r.risk.unwrap_or_default();
            ranked.push(FusedCandidate {
                grasp,
                view: v,
                rank,
                object_probability: probability / views.len() as f64,
                hold: holds / judged.max(1) as f64,
                risk: ExecutionRisk {
                    crowds_a_neighbour: risk.crowds_a_neighbour || crowds,
                    not_squared_up: risk.not_squared_up,
                },
            });
        }
    }
    order(&mut ranked);
    let views_not_found = views.iter().filter(|v| v.answer.not_found).count();
    FusedGrasps {
        ranked,
        views_not_found,
        not_found: 2 * views_not_found > views.len(),
    }
}

/// The likely objects' candidates first, least risky then likeliest to hold; then the others,
/// the most probable object first.
fn order(ranked: &mut [FusedCandidate]) {
    let top = ranked
        .iter()
        .map(|c| c.object_probability)
        .fold(0.0, f64::max);
    let likely = |c: &FusedCandidate| c.object_probability >= f64::from(LIKELY_BOX_FRACTION) * top;
    ranked.sort_by(|a, b| {
        likely(b)
            .cmp(&likely(a))
            .then_with(|| {
                if likely(a) {
                    a.risk.cmp(&b.risk).then(b.hold.total_cmp(&a.hold))
                } else {
                    b.object_probability
                        .total_cmp(&a.object_probability)
                        .then(a.risk.cmp(&b.risk))
                        .then(b.hold.total_cmp(&a.hold))
                }
            })
            .then(a.view.cmp(&b.view))
            .then(a.rank.cmp(&b.rank))
    });
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use mmgrasp_geometry::{Matrix3, Vector3};
    use nalgebra::{Translation3, UnitQuaternion};

    use super::*;
    use crate::boxes::ObjectBox;
    use crate::pipeline::RankedGrasp;

    /// A 5 x 5 patch of points 5 mm apart, centred on `c` (base frame, m).
    fn patch(c: Point3<f64>) -> Vec<Point3<f64>> {
        (0..25)
            .map(|k| c + Vector3::new(f64::from(k % 5 - 2), f64::from(k / 5 - 2), 0.0) * 0.005)
            .collect()
    }

    /// Straight down onto `p` (base frame), closing along y.
    fn top_down(p: Point3<f64>) -> Grasp {
        let r = Matrix3::from_columns(&[-Vector3::z(), Vector3::y(), Vector3::x()]);
        Grasp::new(r, p, 0.04, 0.02)
    }

    /// A camera at `pose` seeing the objects `seen` (base-frame points each), with these box
    /// probabilities and candidates (base frame, each on its box).
    fn answer(
        pose: Isometry3<f64>,
        seen: &[Vec<Point3<f64>>],
        probabilities: &[f64],
        candidates: &[(Grasp, usize)],
        not_found: bool,
    ) -> GroundedGrasps {
        let to_camera = pose.inverse();
        let mut workspace = Vec::new();
        let boxes = seen
            .iter()
            .map(|pts| {
                let start = workspace.len();
                workspace.extend(pts.iter().map(|p| to_camera * p));
                ObjectBox {
                    points: (start..workspace.len()).collect(),
                    image: [0.0; 4],
                    centroid: to_camera * pts[0],
                    extent: Vector3::zeros(),
                    colour: [0.0; 3],
                }
            })
            .collect();
        GroundedGrasps {
            ranked: candidates
                .iter()
                .enumerate()
                .map(|(k, &(g, b))| RankedGrasp {
                    grasp: g.transformed(&to_camera),
                    probability: 0.0,
                    geometric_rank: k,
                    object: Some(b),
                    risk: None,
                    grip: None,
                })
                .collect(),
            boxes,
            workspace: Arc::new(workspace),
            box_probabilities: Some(probabilities.to_vec()),
            not_found,
            ..GroundedGrasps::default()
        }
    }

    /// The answers as [`fuse`] takes them.
    fn seen<'a>(answers: &[(Isometry3<f64>, &'a GroundedGrasps)]) -> Vec<ViewAnswer<'a>> {
        answers
            .iter()
            .map(|&(base_from_camera, answer)| ViewAnswer {
                base_from_camera,
                answer,
            })
            .collect()
    }

    fn side_camera() -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(0.0, 0.5, 0.75),
            UnitQuaternion::from_euler_angles(0.7, 3.1, 0.8),
        )
    }

    #[test]
    fn an_objects_probability_is_the_cameras_mean_whatever_order_they_list_it_in() {
        let (a, b) = (Point3::new(0.5, 0.0, 0.05), Point3::new(0.6, 0.0, 0.05));
        let front = answer(
            Isometry3::identity(),
            &[patch(a), patch(b)],
            &[0.9, 0.1],
            &[(top_down(a), 0), (top_down(b), 1)],
            false,
        );
        // The side camera lists b first, and takes it for the target.
        let side = answer(
            side_camera(),
            &[patch(b), patch(a)],
            &[0.7, 0.3],
            &[(top_down(b), 0)],
            false,
        );
        let fused = fuse(
            &seen(&[(Isometry3::identity(), &front), (side_camera(), &side)]),
            HoldFrom::OwnCamera,
        );
        let on = |p: Point3<f64>| -> Vec<f64> {
            fused
                .ranked
                .iter()
                .filter(|c| (c.grasp.translation - p).norm() < 1e-9)
                .map(|c| c.object_probability)
                .collect()
        };
        assert_eq!(on(a).len(), 1);
        assert!((on(a)[0] - 0.6).abs() < 1e-9, "{:?}", on(a));
        for p in on(b) {
            assert!((p - 0.4).abs() < 1e-9, "{p}");
        }
        assert!((fused.ranked[0].grasp.translation - a).norm() < 1e-9);
        assert!(!fused.not_found);
    }

    #[test]
    fn a_neighbour_only_another_camera_sees_makes_a_candidate_risky() {
        let a = Point3::new(0.5, 0.0, 0.05);
        // Something 3 cm above the grasp on a, between the fingers' way in: only the side camera
        // sees it.
        let above = Point3::new(0.5, 0.0, 0.08);
        let beside = Point3::new(0.5, 0.1, 0.05);
        let front = answer(
            Isometry3::identity(),
            &[patch(a)],
            &[1.0],
            &[
                (top_down(a), 0),
                (top_down(a + Vector3::new(0.0, 0.0, -0.01)), 0),
            ],
            false,
        );
        let front_alone = fuse(
            &seen(&[(Isometry3::identity(), &front)]),
            HoldFrom::OwnCamera,
        );
        assert!(front_alone
            .ranked
            .iter()
            .all(|c| !c.risk.crowds_a_neighbour));
        let side = answer(
            side_camera(),
            &[patch(a), patch(above), patch(beside)],
            &[1.0, 0.0, 0.0],
            &[],
            false,
        );
        let fused = fuse(
            &seen(&[(Isometry3::identity(), &front), (side_camera(), &side)]),
            HoldFrom::OwnCamera,
        );
        assert!(fused.ranked.iter().all(|c| c.risk.crowds_a_neighbour));
        // Without what is above it, the neighbour beside it crowds neither.
        let side = answer(
            side_camera(),
            &[patch(a), patch(beside)],
            &[1.0, 0.0],
            &[],
            false,
        );
        let fused = fuse(
            &seen(&[(Isometry3::identity(), &front), (side_camera(), &side)]),
            HoldFrom::OwnCamera,
        );
        assert!(fused.ranked.iter().all(|c| !c.risk.crowds_a_neighbour));
    }

    /// The table (base z = 0) as the camera at `pose` sees it.
    fn table_seen_from(pose: Isometry3<f64>) -> Plane {
        let to_camera = pose.inverse();
        let normal = nalgebra::Unit::new_normalize(to_camera.rotation * Vector3::z());
        let origin = to_camera * Point3::origin();
        Plane {
            normal,
            offset: normal.dot(&origin.coords),
        }
    }

    #[test]
    fn every_camera_that_sees_the_object_judges_its_hold() {
        let (a, b) = (Point3::new(0.5, 0.0, 0.02), Point3::new(0.6, 0.1, 0.02));
        let g = top_down(a);
        // The front camera gives no grip measures; the side one sees a and the table; a third
        // sees only b.
        let front = answer(Isometry3::identity(), &[patch(a)], &[1.0], &[(g, 0)], false);
        let mut side = answer(side_camera(), &[patch(a)], &[1.0], &[], false);
        side.table = Some(table_seen_from(side_camera()));
        let far = Isometry3::translation(0.0, -0.5, 0.75);
        let mut other = answer(far, &[patch(b)], &[0.0], &[], false);
        other.table = Some(table_seen_from(far));
        let views = seen(&[
            (Isometry3::identity(), &front),
            (side_camera(), &side),
            (far, &other),
        ]);
        let in_side = g.transformed(&side_camera().inverse());
        let objects: Vec<Point3<f64>> = side.boxes[0]
            .points
            .iter()
            .map(|&j| side.workspace[j])
            .collect();
        let expected = FITTED.probability(&grip_of(&in_side, &objects, &side.table.unwrap()));
        let every = fuse(&views, HoldFrom::EveryCamera);
        assert!((every.ranked[0].hold - expected).abs() < 1e-9);
        assert!(expected > 0.0);
        assert_eq!(fuse(&views, HoldFrom::OwnCamera).ranked[0].hold, 0.0);
    }

    #[test]
    fn not_found_takes_most_of_the_cameras() {
        let a = Point3::new(0.5, 0.0, 0.05);
        let views = |refusals: usize| {
            let answers: Vec<GroundedGrasps> = (0..3)
                .map(|k| {
                    answer(
                        Isometry3::identity(),
                        &[patch(a)],
                        &[1.0],
                        &[(top_down(a), 0)],
                        k < refusals,
                    )
                })
                .collect();
            let views: Vec<ViewAnswer> = answers
                .iter()
                .map(|g| ViewAnswer {
                    base_from_camera: Isometry3::identity(),
                    answer: g,
                })
                .collect();
            let fused = fuse(&views, HoldFrom::OwnCamera);
            (fused.views_not_found, fused.not_found)
        };
        assert_eq!(views(1), (1, false));
        assert_eq!(views(2), (2, true));
        assert_eq!(views(3), (3, true));
    }
}
