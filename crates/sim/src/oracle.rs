//! The simulator's ceiling: a policy that knows the target and the scene's ground truth. It plans
//! like a careful person would with perfect knowledge — a target that nothing leans on first, else
//! one that comes up alone without moving what leans on it (tried in a copy of the world), else
//! the objects that lean on one cleared away (not what carries it; never on the last attempt,
//! every attempt of the strict protocol); the target's dense
//! force-closure labels (posed by the true pose) ranked by the friction they need, then by how
//! little they let gravity twist the object, approaches that keep clear of the neighbours first;
//! and, knowing the physics too, it tries its candidates in a copy of the world and offers first
//! the first that works ([`rehearse`]). A grasp that failed is not tried again, and an object that
//! failed twice waits behind the others. If it fails, the simulator (or the physics of the scene)
//! is the problem.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mmgrasp_data::labels::read_label_file;
use mmgrasp_geometry::gripper::GripperModel;
use mmgrasp_geometry::views::{ViewGrid, DEPTHS_M, NUM_ANGLES, NUM_VIEWS};
use mmgrasp_geometry::voxel::voxel_downsample;
use mmgrasp_geometry::{Grasp, Isometry3, Point3, Vector3};
use mmgrasp_synth::generate::LABELS_VERSION;
use mmgrasp_synth::labels::{label_grasp, label_index, label_object, LabelConfig, ObjectLabels};
use mmgrasp_synth::objects::object::MODEL_POINTS;
use mmgrasp_synth::objects::ObjectInfo;

use crate::episode::{object_points, Decision, Policy, DISTURBANCE_M};
use crate::execute::{
    attempt_planned, gripper_crowds, gripper_overlaps, largest_displacement, plan_grasp, positions,
    Attempt, Executed, PlannedGrasp,
};
use crate::gripper::World;
use crate::policy::{antipodal_on_cloud, closes_on_others, on_points, trial_seed, POLICY_VOXEL_M};
use crate::scene::SimObject;
use crate::ur5::Joints;

/// Label points per object for the oracle.
pub const ORACLE_LABEL_POINTS: usize = 24;
/// The oracle takes label grasps holding at this friction coefficient or less (the objects'
/// friction is 0.8).
pub const ORACLE_MU: f32 = 0.8;
/// Label grasps the oracle offers per object and action.
pub const ORACLE_CANDIDATES: usize = 60;
/// Lever arms (distance of the centre of mass from the closing line) closer than this rank alike,
/// m: among the label grasps of one μ the lower bin goes first.
pub const LEVER_BIN_M: f64 = 0.01;
/// Approaches that come within these distances of a neighbour rank behind those that keep clear,
/// m (within 5 mm last): a ball brushed by a finger rolls away.
pub const CLEARANCES_M: [f64; 2] = [0.005, 0.02];
/// Attempts on one object that did not hold before the oracle turns to the others (it stops
/// clearing a neighbour; a target that keeps failing, an upside-down bowl, goes after the other
/// targets).
pub const MAX_TRIES: usize = 2;
/// Candidates the oracle tries at most per decision in a copy of the world ([`rehearse`]) before
/// it settles for its ranking.
pub const REHEARSALS: usize = 12;
/// A grasp this close (centre, m) and this aligned (approach and closing axes, cosine) to one that
/// failed on the same object is not offered again.
pub const REPEAT_M: f64 = 0.015;
pub const REPEAT_COS: f64 = 0.9;

/// Ground truth: the target(s), the physics' contacts and true poses, the dense labels of the
/// library objects (computed once per object and kept), the record of this trial's failures.
pub struct Oracle {
    pub seed: u64,
    /// A label cache to read dense labels from ([`Oracle::with_label_cache`]).
    label_cache: Option<PathBuf>,
    labels: HashMap<u32, Arc<ObjectLabels>>,
    /// The grasps of the last decision: the object each aims at and its pose then.
    offered: Vec<(Grasp, u32, Isometry3<f64>)>,
    /// This trial's failed grasps, in the frame of the object they aimed at.
    failed: Vec<(u32, Grasp)>,
}

impl Oracle {
    pub fn new(seed: u64) -> Self {
        Self {
            seed,
            label_cache: None,
            labels: Default::default(),
            offered: Vec::new(),
            failed: Vec::new(),
        }
    }

    /// Reads an object's labels from `dir` (a label cache of `mmgrasp data generate
    /// --label-cache`: `NNN_labels.npz` beside `NNN.key`, the benchmark's 96 points an object in
    /// `data/label-cache`) when its key names this very object; other objects are labelled as
    /// before, [`ORACLE_LABEL_POINTS`] points on the fly.
    pub fn with_label_cache(mut self, dir: PathBuf) -> Self {
        self.label_cache = Some(dir);
        self
    }

    fn labels_of(&mut self, info: &ObjectInfo) -> Option<Arc<ObjectLabels>> {
        if let Some(l) = self.labels.get(&info.id) {
            return Some(l.clone());
        }
        if let Some(l) = self
            .label_cache
            .as_deref()
            .and_then(|dir| cached_labels(dir, info))
        {
            let l = Arc::new(l);
            self.labels.insert(info.id, l.clone());
            return Some(l);
        }
        let object = info.object().ok()?;
        let points = object.surface_points(MODEL_POINTS, u64::from(info.id));
        let sdf = object
            .grid_sdf(u64::from(info.id), Default::default())
            .ok()?;
        let l = Arc::new(label_object(
            &object,
            &sdf,
            &points,
            &LabelConfig {
                max_points: ORACLE_LABEL_POINTS,
                spacing_m: 0.005,
            },
        ));
        self.labels.insert(info.id, l.clone());
        Some(l)
    }

    /// Failed attempts on object `id` this trial.
    fn failures(&self, id: u32) -> usize {
        self.failed.iter().filter(|(o, _)| *o == id).count()
    }

    /// Whether `g` (base frame, on object `id` at `pose`) repeats a grasp that failed.
    fn repeats_a_failure(&self, id: u32, pose: &Isometry3<f64>, g: &Grasp) -> bool {
        let local = g.transformed(&pose.inverse());
        self.failed.iter().any(|(o, f)| {
            *o == id
                && (f.translation - local.translation).norm() < REPEAT_M
                && f.rotation.column(0).dot(&local.rotation.column(0)) > REPEAT_COS
                && f.rotation.column(1).dot(&local.rotation.column(1)).abs() > REPEAT_COS
        })
    }

    /// Label grasps of one object (base frame), collision-free against the physics and the
    /// observed cloud, closing on nothing else, that the arm can plan from where it is: the least
    /// μ first, then the least lever (lever first ranked a bowl's rim pinches first, which slip:
    /// 86 % of 100 trials against 88 %).
    fn label_grasps(
        &mut self,
        d: &Decision,
        object: &SimObject,
        pose: &Isometry3<f64>,
    ) -> Vec<Grasp> {
        let Some(labels) = self.labels_of(&object.info) else {
            return Vec::new();
        };
        let grid = ViewGrid::default();
        let com = d.world.physics.bodies[object.body].center_of_mass();
        let com = Point3::new(f64::from(com.x), f64::from(com.y), f64::from(com.z));
        let mut ranked: Vec<((i64, f32), Grasp)> = Vec::new(); // ((lever bin, μ), grasp)
        for p in 0..labels.points.len() {
            for v in 0..NUM_VIEWS {
                for a in 0..NUM_ANGLES {
                    for k in 0..DEPTHS_M.len() {
                        let mu = labels.mu[label_index(p, v, a, k)];
                        if mu > 0.0 && mu <= ORACLE_MU {
                            let g = label_grasp(&labels, &grid, p, v, a, k)
                                .transformed(pose)
                                .with_score(f64::from(1.0 - mu));
                            let bin = (lever_m(&g, &com) / LEVER_BIN_M).floor() as i64;
                            ranked.push(((bin, mu), g));
                        }
                    }
                }
            }
        }
        ranked.sort_by(|a, b| a.0 .1.total_cmp(&b.0 .1).then(a.0 .0.cmp(&b.0 .0)));
        let scene = voxel_downsample(&d.observation.cloud, POLICY_VOXEL_M);
        let gripper = GripperModel::default();
        let others: Vec<Point3<f64>> = d
            .observation
            .cloud
            .iter()
            .zip(&d.observation.labels)
            .filter(|(_, &l)| l != 0 && u32::from(l) != object.info.id + 1)
            .map(|(p, _)| *p)
            .collect();
        ranked
            .into_iter()
            .map(|(_, g)| g)
            .filter(|g| !self.repeats_a_failure(object.info.id, pose, g))
            .filter(|g| !closes_on_others(g, &others))
            .filter(|g| !gripper_overlaps(d.world, g))
            .filter(|g| plan_grasp(d.world, g, &d.arm).is_ok())
            .filter(|g| {
                let near: Vec<Point3<f64>> = scene
                    .iter()
                    .filter(|q| (*q - g.translation).norm() < 0.15)
                    .copied()
                    .collect();
                !gripper.check(g, &near).collision
            })
            .take(ORACLE_CANDIDATES)
            .collect()
    }

    /// The targets (object indices) that failed fewer than [`MAX_TRIES`] times, all of them when
    /// none did.
    fn targets(&self, d: &Decision) -> Vec<usize> {
        let all: Vec<usize> = (0..d.objects.len())
            .filter(|&i| d.instruction.satisfied_by.contains(&d.objects[i].info.id))
            .collect();
        let fresh: Vec<usize> = all
            .iter()
            .copied()
            .filter(|&t| self.failures(d.objects[t].info.id) < MAX_TRIES)
            .collect();
        if fresh.is_empty() {
            all
        } else {
            fresh
        }
    }

    /// The objects to grasp now, given the `targets` ([`Self::targets`]): those that touch
    /// nothing, else those that nothing leans on; else what leans on the target with the fewest such neighbours. An object that failed
    /// [`MAX_TRIES`] times is no longer cleared, nor tried while other targets have failed less.
    fn wanted(&self, d: &Decision, targets: &[usize]) -> Vec<usize> {
        let touches: Vec<Vec<usize>> = targets
            .iter()
            .map(|&t| touching(d.world, d.objects, t))
            .collect();
        let leaning: Vec<Vec<usize>> = targets
            .iter()
            .zip(&touches)
            .map(|(&t, touch)| {
                leaning_among(d.world, d.objects, t, touch)
                    .into_iter()
                    .filter(|&o| self.failures(d.objects[o].info.id) < MAX_TRIES)
                    .collect()
            })
            .collect();
        let free: Vec<usize> = (0..targets.len())
            .filter(|&k| leaning[k].is_empty())
            .collect();
        // Of the free ones, those that touch nothing at all (not even a carrier, which a target
        // resting on its edge drags along) first.
        let alone: Vec<usize> = free
            .iter()
            .filter(|&&k| touches[k].is_empty())
            .map(|&k| targets[k])
            .collect();
        let free: Vec<usize> = free.into_iter().map(|k| targets[k]).collect();
        if !alone.is_empty() {
            return alone;
        }
        if !free.is_empty() {
            return free;
        }
        leaning.into_iter().min_by_key(Vec::len).unwrap_or_default()
    }
}

/// An object's labels from a label cache, if its key (`NNN.key`, JSON) was written for an object
/// equal to `info` (same shape, scale, mass: the labels hold for it whatever points they were
/// sampled at) by the labeller of this build ([`LABELS_VERSION`]).
pub fn cached_labels(dir: &Path, info: &ObjectInfo) -> Option<ObjectLabels> {
    let key = std::fs::read_to_string(dir.join(format!("{:03}.key", info.id))).ok()?;
    let key: serde_json::Value = serde_json::from_str(&key).ok()?;
    if key.get("object")? != &serde_json::to_value(info).ok()?
        || key.get("labels_version")?.as_u64()? != u64::from(LABELS_VERSION)
    {
        return None;
    }
    read_label_file(&dir.join(format!("{:03}_labels.npz", info.id))).ok()
}

/// Distance of `com` from the closing line of `g` (through its centre along its closing axis), m:
/// the lever gravity has to twist the object about the fingers' contacts.
pub fn lever_m(g: &Grasp, com: &Point3<f64>) -> f64 {
    let axis: Vector3<f64> = g.rotation.column(1).normalize();
    let r = com - g.translation;
    (r - axis * r.dot(&axis)).norm()
}

/// The objects (indices) that touch object `t` (active contacts in the physics).
pub fn touching(world: &World, objects: &[SimObject], t: usize) -> Vec<usize> {
    let bodies: Vec<_> = world
        .touching(objects[t].body)
        .into_iter()
        .filter_map(|c| world.body_of(c))
        .collect();
    (0..objects.len())
        .filter(|&o| o != t && bodies.contains(&objects[o].body))
        .collect()
}

/// The objects (indices) that touch object `t` and do not carry it (a carrier's top is below the
/// target's centre of mass, a plate under it, or [`carries`] holds, a bowl the target lies in),
/// highest first: they move when it comes up (a cup the target leans on falls back, a ball beside
/// it rolls). Other targets count too: a target that touches another one is not free either.
pub fn leaning_on(world: &World, objects: &[SimObject], t: usize) -> Vec<usize> {
    leaning_among(world, objects, t, &touching(world, objects, t))
}

/// [`leaning_on`] among `touch`, the objects touching `t` ([`touching`]).
fn leaning_among(world: &World, objects: &[SimObject], t: usize, touch: &[usize]) -> Vec<usize> {
    let w = &world.physics;
    let body = |i: usize| &w.bodies[objects[i].body];
    let top = |i: usize| {
        body(i)
            .colliders()
            .iter()
            .map(|&c| f64::from(w.colliders[c].compute_aabb().maxs.z))
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let com_z = |i: usize| f64::from(body(i).center_of_mass().z);
    let mut out: Vec<usize> = touch
        .iter()
        .copied()
        .filter(|&o| top(o) > com_z(t) && !carries(world, objects, o, t))
        .collect();
    out.sort_by(|&a, &b| com_z(b).total_cmp(&com_z(a)));
    out
}

/// How long the oracle lets a copy of the world run without the target to see what falls, s.
pub const WITHOUT_TARGET_S: f64 = 0.5;

/// Whether object `o` carries target `t`: it holds the target up by a contact from below
/// ([`World::supports`]) and stays put in a copy of the world with the target taken away. A bowl
/// round a banana rises above the banana's centre of mass and still carries it; a can propping
/// up the rim of a tilted bowl holds it from below too, but falls (moves more than
/// [`DISTURBANCE_M`]) once the bowl is gone, so it leans on the bowl as much as it carries it.
pub fn carries(world: &World, objects: &[SimObject], o: usize, t: usize) -> bool {
    if !world.supports(objects[o].body, objects[t].body) {
        return false;
    }
    let mut without = world.fork();
    let start = without.pose(objects[o].body).translation.vector;
    without
        .physics
        .remove_body_with_colliders(objects[t].body, true);
    for _ in 0..(WITHOUT_TARGET_S / crate::gripper::DT_S).round() as usize {
        without.step();
    }
    // Moving less than a disturbance: a bowl rocking back level once the banana is gone stays.
    (without.pose(objects[o].body).translation.vector - start).norm() <= DISTURBANCE_M
}

/// The oracle's look-ahead: the candidates (grasp, object id, pose) that the arm can plan are
/// tried in turn, at most `limit` of them, each in a copy of the world ([`World::fork`]), the
/// whole attempt as the executor runs it; the first that would lift the object it aims at, hold
/// it and move nothing else it reaches more than [`DISTURBANCE_M`] goes first, the others keep
/// their order. Ground truth about the physics, as the poses and labels are: a ceiling, not a
/// policy a robot has.
pub fn rehearse<T: Copy>(
    world: &World,
    objects: &[SimObject],
    arm: &Joints,
    mut candidates: Vec<(Grasp, u32, T)>,
    limit: usize,
) -> Rehearsed<T> {
    let mut tried = 0;
    let mut found = None;
    for (i, c) in candidates.iter().enumerate() {
        if tried == limit {
            break;
        }
        if let Ok(plan) = plan_grasp(world, &c.0, arm) {
            tried += 1;
            if works(world, objects, arm, &c.0, plan, c.1) {
                found = Some(i);
                break;
            }
        }
    }
    if std::env::var("MMGRASP_SIM_DEBUG").is_ok() {
        eprintln!("oracle: rehearsed {tried} grasps, the one that works: {found:?}");
    }
    if let Some(i) = found {
        let c = candidates.remove(i);
        candidates.insert(0, c);
    }
    Rehearsed {
        candidates,
        works: found.is_some(),
    }
}

/// What [`rehearse`] found: the candidates, the one that works first, and whether one did.
pub struct Rehearsed<T> {
    pub candidates: Vec<(Grasp, u32, T)>,
    pub works: bool,
}

/// Whether grasp `g`, tried in a copy of the decision's world, lifts and holds object `id` and
/// moves nothing else it reaches more than [`DISTURBANCE_M`].
fn works(
    world: &World,
    objects: &[SimObject],
    arm: &Joints,
    g: &Grasp,
    plan: PlannedGrasp,
    id: u32,
) -> bool {
    let r = rehearse_attempt(world, objects, arm, g, plan);
    matches!(r.attempt, Attempt::Lifted { held: true, .. })
        && r.lifted_id == Some(id)
        && r.disturbance_m <= DISTURBANCE_M
}

/// How an attempt went in a copy of the world ([`rehearse_attempt`]).
#[derive(Debug, Clone, PartialEq)]
pub struct RehearsedAttempt {
    pub attempt: Attempt,
    /// Library id of the object lifted, if any.
    pub lifted_id: Option<u32>,
    /// Largest displacement of the other objects the attempt reached, m.
    pub disturbance_m: f64,
}

/// Grasp `g` (planned as `plan`) tried in a copy of the world, the whole attempt as the executor
/// runs it; the world itself is left as it was.
pub fn rehearse_attempt(
    world: &World,
    objects: &[SimObject],
    arm: &Joints,
    g: &Grasp,
    plan: PlannedGrasp,
) -> RehearsedAttempt {
    let mut world = world.fork();
    let mut arm = *arm;
    let before = positions(&world, objects);
    let Executed { attempt, reach } = attempt_planned(&mut world, objects, g, plan, &mut arm);
    let after = positions(&world, objects);
    let lifted = match attempt {
        Attempt::Lifted { object, .. } => Some(object),
        _ => None,
    };
    RehearsedAttempt {
        lifted_id: lifted.map(|o| objects[o].info.id),
        disturbance_m: largest_displacement(&before, &after, |i| {
            Some(i) != lifted && reach.reached[i]
        }),
        attempt,
    }
}

impl Policy for Oracle {
    fn name(&self) -> &str {
        "oracle"
    }

    fn begin_trial(&mut self, seed: u64) {
        self.seed = trial_seed(seed);
        self.failed.clear();
        self.offered.clear();
    }

    fn attempted(&mut self, grasp: &Grasp, attempt: &Attempt) {
        let held = matches!(attempt, Attempt::Lifted { held: true, .. });
        if held {
            return;
        }
        if let Some((_, id, pose)) = self.offered.iter().find(|(g, _, _)| g == grasp) {
            self.failed.push((*id, grasp.transformed(&pose.inverse())));
        }
    }

    fn grasps(&mut self, d: &Decision) -> Vec<Grasp> {
        self.seed = self.seed.wrapping_add(1);
        // Antipodal grasps on the objects' points after the labels: for an object whose labels
        // the arm cannot reach (a flat object's low grasps, too near the table).
        let all = antipodal_on_cloud(d, self.seed);
        let targets = self.targets(d);
        let wanted = self.wanted(d, &targets);
        // Something leans on every target: a target that comes up alone without moving its
        // neighbours (in a copy of the world) is taken first, and they are cleared only if none
        // does (seeds 0-99: in one action 66 → 83 %, success 94 % either way). On the last
        // attempt (the strict protocol's only one) nothing is cleared: lifting another object
        // can only fail, so the target's grasps are offered whether or not one works.
        let last = d.actions_left <= 1;
        let direct = (!wanted.iter().any(|i| targets.contains(i)))
            .then(|| {
                rehearse(
                    d.world,
                    d.objects,
                    &d.arm,
                    self.offer(d, &targets, &all),
                    REHEARSALS,
                )
            })
            .filter(|r| r.works || last);
        let chosen = match direct {
            Some(r) => r,
            None => rehearse(
                d.world,
                d.objects,
                &d.arm,
                self.offer(d, &wanted, &all),
                REHEARSALS,
            ),
        };
        self.offered = chosen.candidates;
        self.offered.iter().map(|(g, _, _)| *g).collect()
    }
}

impl Oracle {
    /// The grasps offered on objects `wanted` (indices): their label grasps, those that keep
    /// clear of the neighbours first, then antipodal grasps from `all` on their points.
    fn offer(
        &mut self,
        d: &Decision,
        wanted: &[usize],
        all: &[Grasp],
    ) -> Vec<(Grasp, u32, Isometry3<f64>)> {
        let mut labelled = Vec::new();
        let mut fallback = Vec::new();
        // Approaches that keep clear of the neighbours first: how many of the clearances one
        // crowds (a stable sort below: the label order stays within each group).
        let crowding = |g: &Grasp, body| {
            CLEARANCES_M
                .iter()
                .filter(|&&m| gripper_crowds(d.world, g, body, m))
                .count()
        };
        for &i in wanted {
            let (object, pose) = (&d.objects[i], d.poses[i]);
            let id = object.info.id;
            labelled.extend(
                self.label_grasps(d, object, &pose)
                    .into_iter()
                    .map(|g| (crowding(&g, object.body), (g, id, pose))),
            );
            fallback.extend(
                on_points(all.to_vec(), &object_points(d.observation, id))
                    .into_iter()
                    .filter(|g| !self.repeats_a_failure(id, &pose, g))
                    .map(|g| (g, id, pose)),
            );
        }
        fallback.sort_by(|a, b| b.0.score.total_cmp(&a.0.score));
        labelled.sort_by_key(|(tier, _)| *tier);
        let mut labelled: Vec<_> = labelled.into_iter().map(|(_, x)| x).collect();
        if std::env::var("MMGRASP_SIM_DEBUG").is_ok() {
            let ids: Vec<u32> = wanted.iter().map(|&i| d.objects[i].info.id).collect();
            eprintln!(
                "oracle: wanted {ids:?}, {} label grasps, {} fallback, {} failed before",
                labelled.len(),
                fallback.len(),
                self.failed.len()
            );
        }
        labelled.extend(fallback);
        labelled
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::test_objects;
    use crate::shapes::cube;
    use mmgrasp_geometry::Matrix3;
    use mmgrasp_synth::objects::{LibraryConfig, ObjectLibrary};

    fn top_down(at: Point3<f64>) -> Grasp {
        // Approach straight down, closing along base y.
        let rot = Matrix3::from_columns(&[-Vector3::z(), Vector3::y(), Vector3::x()]);
        Grasp::new(rot, at, 0.05, 0.02)
    }

    #[test]
    fn the_lever_is_the_distance_from_the_closing_line() {
        let g = top_down(Point3::new(0.5, 0.0, 0.05));
        // Along the closing axis: no lever; 3 cm beside it (x) and 4 cm below (z): 5 cm.
        assert!(lever_m(&g, &Point3::new(0.5, 0.2, 0.05)) < 1e-12);
        assert!((lever_m(&g, &Point3::new(0.53, 0.1, 0.01)) - 0.05).abs() < 1e-12);
    }

    #[test]
    fn what_rests_on_or_beside_a_target_leans_on_it_and_its_carrier_does_not() {
        let lib = ObjectLibrary::generate(&LibraryConfig::quick(), 0);
        let mut world = World::new();
        let place = |x: f64, z: f64| Isometry3::translation(x, 0.0, z);
        // A flat slab on the table, a cube on the slab (the target), a cube on the target, and
        // a cube standing apart.
        let slab: Vec<Point3<f64>> = cube(0.04)
            .into_iter()
            .map(|p| Point3::new(p.x * 2.0, p.y * 2.0, p.z * 0.125))
            .collect();
        let bodies = [
            world.add_object(&[slab], &place(0.5, 0.005), 500.0, 0.8),
            world.add_object(&[cube(0.02)], &place(0.5, 0.031), 500.0, 0.8),
            world.add_object(&[cube(0.02)], &place(0.5, 0.072), 500.0, 0.8),
            world.add_object(&[cube(0.02)], &place(0.7, 0.021), 500.0, 0.8),
        ];
        for _ in 0..240 {
            world.step();
        }
        let objects = test_objects(&bodies, &lib);
        assert_eq!(
            leaning_on(&world, &objects, 1),
            vec![2],
            "the cube on top only"
        );
        assert!(
            leaning_on(&world, &objects, 3).is_empty(),
            "nothing touches it"
        );
        // The slab carries the target, and the target rests on it: from the slab's side the
        // target leans on it.
        assert_eq!(leaning_on(&world, &objects, 0), vec![1]);
    }

    #[test]
    fn what_holds_a_target_up_from_below_does_not_lean_on_it_however_tall() {
        let lib = ObjectLibrary::generate(&LibraryConfig::quick(), 0);
        let mut world = World::new();
        let scaled = |sx: f64, sy: f64, sz: f64, dx: f64, dz: f64| -> Vec<Point3<f64>> {
            cube(0.04)
                .into_iter()
                .map(|p| Point3::new(p.x * sx + dx, p.y * sy, p.z * sz + dz))
                .collect()
        };
        // A tray: a 1 cm floor and, at one end, a 6 cm wall (its top far above the cube's
        // centre of mass), like a bowl round a banana; a 4 cm cube on the floor, clear of the wall.
        let tray = [
            scaled(2.0, 1.0, 0.125, 0.0, 0.0),
            scaled(0.125, 1.0, 0.75, 0.075, 0.035),
        ];
        let bodies = [
            world.add_object(&tray, &Isometry3::translation(0.5, 0.0, 0.006), 500.0, 0.8),
            world.add_object(
                &[cube(0.02)],
                &Isometry3::translation(0.48, 0.0, 0.032),
                500.0,
                0.8,
            ),
        ];
        for _ in 0..240 {
            world.step();
        }
        let objects = test_objects(&bodies, &lib);
        assert_eq!(
            touching(&world, &objects, 1),
            vec![0],
            "the cube rests on the tray"
        );
        assert!(world.supports(bodies[0], bodies[1]));
        assert!(!world.supports(bodies[1], bodies[0]));
        let before = (world.steps, world.pose(bodies[1]));
        assert!(
            carries(&world, &objects, 0, 1),
            "the tray stays without the cube"
        );
        assert!(!carries(&world, &objects, 1, 0));
        assert_eq!(
            before,
            (world.steps, world.pose(bodies[1])),
            "tried in a copy"
        );
        assert!(
            leaning_on(&world, &objects, 1).is_empty(),
            "the tray carries the cube"
        );
        assert_eq!(
            leaning_on(&world, &objects, 0),
            vec![1],
            "the cube rests on it"
        );
    }

    #[test]
    fn a_rehearsed_grasp_that_works_goes_before_one_that_misses() {
        let lib = ObjectLibrary::generate(&LibraryConfig::quick(), 0);
        let mut world = World::new();
        // A 5 x 5 x 20 cm block standing on the table (low top-down grasps put the arm's links
        // on the table).
        let block: Vec<Point3<f64>> = cube(0.025)
            .into_iter()
            .map(|p| Point3::new(p.x, p.y, p.z * 4.0))
            .collect();
        let body = world.add_object(
            &[block],
            &Isometry3::translation(0.5, 0.0, 0.101),
            200.0,
            0.8,
        );
        for _ in 0..240 {
            world.step();
        }
        let objects = test_objects(&[body], &lib);
        let id = objects[0].info.id;
        let at = |y: f64| {
            Grasp::new(
                top_down(Point3::origin()).rotation,
                Point3::new(0.5, y, 0.19),
                0.08,
                0.02,
            )
        };
        let (on_block, beside) = (at(0.0), at(0.15));
        let arm = crate::execute::HOME;
        let before = (world.steps, world.pose(body));
        let order = |limit| -> (Vec<Grasp>, bool) {
            let r = rehearse(
                &world,
                &objects,
                &arm,
                vec![(beside, id, ()), (on_block, id, ())],
                limit,
            );
            (r.candidates.into_iter().map(|c| c.0).collect(), r.works)
        };
        assert_eq!(
            order(4),
            (vec![on_block, beside], true),
            "the one that lifts the block first"
        );
        assert_eq!(
            order(1),
            (vec![beside, on_block], false),
            "only the first was tried, and it does not work"
        );
        assert_eq!(before, (world.steps, world.pose(body)), "tried in copies");
    }

    #[test]
    fn the_repositorys_label_cache_holds_the_simulated_library_and_only_it() {
        let cache = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/label-cache");
        let lib = ObjectLibrary::generate(&LibraryConfig::default(), 0);
        let info = &lib.objects[3];
        let l = cached_labels(&cache, info).expect("the benchmark library's labels");
        assert_eq!(l.points.len(), 96);
        assert_eq!(l.mu.len(), 96 * mmgrasp_data::labels::PER_POINT);
        assert!(l.mu.iter().any(|&m| m > 0.0 && m <= ORACLE_MU));
        // Another object under the same id (scaled) is not given them.
        let mut other = info.clone();
        other.scale *= 1.1;
        assert!(cached_labels(&cache, &other).is_none());
        // Nor is an object the cache lacks.
        other.id = 9999;
        assert!(cached_labels(&cache, &other).is_none());
    }

    #[test]
    fn a_target_that_comes_up_alone_is_taken_before_what_leans_on_it_is_cleared() {
        // Trial 17 of `mmgrasp sim --seed 0` ("get something to play"): something leans on the
        // target, and the oracle used to clear it first (two actions); the target comes up
        // alone without moving it.
        let lib = ObjectLibrary::generate(&LibraryConfig::default(), 0);
        let cache = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/label-cache");
        let mut oracle = Oracle::new(0).with_label_cache(cache);
        let r = crate::episode::run_trial(&lib, &mut oracle, 17).unwrap();
        assert_eq!(r.outcome, crate::episode::Outcome::Success);
        assert_eq!(r.actions.len(), 1, "{:?}", r.actions);
        assert!(r.satisfied_by.contains(&r.actions[0].aimed_id.unwrap()));
    }

    #[test]
    fn on_its_last_attempt_the_oracle_clears_nothing() {
        // Trial 2046 of `mmgrasp sim --policy oracle --protocol strict` ("give me the cup"):
        // something leans on the cup and no grasp on it comes up without moving that, so the
        // oracle used to clear it first, which the one attempt cannot survive. Now it lifts the
        // cup (and moves the neighbour, as every grasp it rehearsed on the cup did).
        let lib = ObjectLibrary::generate(&LibraryConfig::default(), 0);
        let cache = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/label-cache");
        let mut oracle = Oracle::new(0).with_label_cache(cache);
        let strict = crate::episode::Protocol::Strict;
        let r = crate::episode::run_trial_recorded(&lib, &mut oracle, 2046, strict, &mut |_| {})
            .unwrap();
        assert_eq!(r.actions.len(), 1, "{:?}", r.actions);
        let a = &r.actions[0];
        assert!(r.satisfied_by.contains(&a.aimed_id.unwrap()), "{a:?}");
        assert_eq!(a.lifted_id, a.aimed_id, "{a:?}");
    }

    #[test]
    fn a_grasp_that_failed_is_not_offered_again_where_the_object_went() {
        let mut oracle = Oracle::new(0);
        let pose = Isometry3::translation(0.5, 0.0, 0.0);
        let g = top_down(Point3::new(0.5, 0.0, 0.05));
        oracle.offered = vec![(g, 7, pose)];
        oracle.attempted(&g, &Attempt::Missed);
        // The object slid 10 cm: the same grasp on it, moved along, repeats the failure.
        let moved = Isometry3::translation(0.6, 0.0, 0.0);
        let same = g.transformed(&(moved * pose.inverse()));
        assert!(oracle.repeats_a_failure(7, &moved, &same));
        // Not on another object, not closing the other way round about the approach.
        assert!(!oracle.repeats_a_failure(8, &moved, &same));
        let turned = same.transformed(&Isometry3::rotation_wrt_point(
            nalgebra::UnitQuaternion::from_axis_angle(
                &Vector3::z_axis(),
                std::f64::consts::FRAC_PI_2,
            ),
            same.translation,
        ));
        assert!(!oracle.repeats_a_failure(7, &moved, &turned));
        // A grasp that held is not a failure; a new trial forgets.
        oracle.attempted(
            &g,
            &Attempt::Lifted {
                object: 0,
                held: true,
            },
        );
        assert_eq!(oracle.failures(7), 1);
        oracle.begin_trial(1);
        assert_eq!(oracle.failures(7), 0);
    }
}
