//! One trial of Table III: 5-10 objects dropped and settled, an instruction for a target, then up to
//! [`MAX_ACTIONS`] grasp attempts by a policy. Success: the target is lifted and still held after
//! 2 s, and no other object its contacts reached ([`crate::reach`]) moved more than
//! [`DISTURBANCE_M`]. Grasping a wrong object removes it
//! and counts as an action; so do misses and aborted approaches. Unreachable grasps are skipped
//! (the next candidate is tried) and do not count. [`Protocol::Strict`] allows one attempt.

use mmgrasp_geometry::{Grasp, Point3};
use mmgrasp_synth::instructions::{instructions_for, Instruction, ObjectFacts, Phrasing};
use mmgrasp_synth::objects::ObjectLibrary;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::execute::{
    attempt, largest_displacement, positions, remove_object, Attempt, Executed, HOME,
};
use crate::gripper::World;
use crate::observe::{observe, Observation};
use crate::scene::{drop_clutter, settle, SimObject, MAX_SETTLE_BETWEEN_ACTIONS_S};

/// Objects per trial (inclusive range).
pub const OBJECTS: (usize, usize) = (5, 10);
/// Grasp attempts per trial at most.
pub const MAX_ACTIONS: usize = 8;
/// The other objects may move at most this much, m.
pub const DISTURBANCE_M: f64 = 0.02;
/// Candidates a policy offers per action (tried in order until one is reachable).
pub const CANDIDATES_PER_ACTION: usize = 30;
/// A tried grasp aims at the object with an observed point this close to its centre, m.
pub const AIM_M: f64 = 0.02;

/// How many attempts a trial allows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Protocol {
    /// The seed paper's: up to [`MAX_ACTIONS`] attempts, each wrong object lifted is removed.
    #[default]
    Seed,
    /// One attempt, nothing removed: success only when the first choice is right. The same as
    /// the seed protocol's first action (same scene, same observation), so a seed-protocol run
    /// reports both, except for a policy that plans by [`Decision::actions_left`] (the oracle
    /// clears nothing on its last attempt).
    Strict,
}

impl Protocol {
    /// Attempts allowed.
    pub fn max_actions(self) -> usize {
        match self {
            Self::Seed => MAX_ACTIONS,
            Self::Strict => 1,
        }
    }
}

/// What a policy sees and names.
pub struct Decision<'a> {
    pub observation: &'a Observation,
    pub instruction: &'a Instruction,
    /// The objects still on the table and their true poses (for the oracle only).
    pub objects: &'a [SimObject],
    pub poses: &'a [mmgrasp_geometry::Isometry3<f64>],
    /// The world itself (ground truth, for the oracle only).
    pub world: &'a World,
    /// The arm's joints now (where the next attempt starts planning from).
    pub arm: crate::ur5::Joints,
    /// Attempts the trial still allows, this one included (1: the last, every attempt of the
    /// strict protocol).
    pub actions_left: usize,
}

/// A grasping policy: ranked grasps (base frame) for the instruction.
pub trait Policy {
    fn name(&self) -> &str;
    fn grasps(&mut self, d: &Decision) -> Vec<Grasp>;
    /// Called when trial `seed` starts.
    fn begin_trial(&mut self, _seed: u64) {}
    /// Called after each action with the grasp that was tried (one of the last
    /// [`Policy::grasps`]) and how it ended.
    fn attempted(&mut self, _grasp: &Grasp, _attempt: &Attempt) {}
}

/// One action's record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActionRecord {
    pub attempt: Attempt,
    /// Library id of the object the tried grasp aims at (an observed point of it within
    /// [`AIM_M`] of the grasp centre), if any.
    #[serde(default)]
    pub aimed_id: Option<u32>,
    /// Library id of the lifted object, if any.
    pub lifted_id: Option<u32>,
    /// Largest displacement of the other objects the attempt's contacts reached
    /// ([`crate::reach`]), m.
    pub disturbance_m: f64,
    /// Largest displacement of the objects it did not reach, m: motion of their own (a
    /// simulation artefact), not counted as a disturbance.
    #[serde(default)]
    pub drift_m: f64,
    /// The grasp tried (absent in records written before 2026-12-23).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grasp: Option<TriedGrasp>,
}

/// The grasp an action tried, in the base frame (z up), so that failures can be read from the
/// records.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TriedGrasp {
    /// Its place in the policy's list (0 = the policy's first; the ones before it the arm's
    /// planner rejected).
    pub rank: usize,
    /// Grasp centre, m.
    pub position_m: [f64; 3],
    /// Approach direction (unit; towards the object).
    pub approach: [f64; 3],
    /// Width and depth, m.
    pub width_m: f64,
    pub depth_m: f64,
    /// The policy's score of it.
    pub score: f64,
}

impl TriedGrasp {
    fn new(rank: usize, g: &Grasp) -> Self {
        let a = g.approach();
        Self {
            rank,
            position_m: g.translation.coords.into(),
            approach: [a.x, a.y, a.z],
            width_m: g.width,
            depth_m: g.depth,
            score: g.score,
        }
    }
}

/// How a trial ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Outcome {
    Success,
    /// The target was held but another object moved too much.
    Disturbed,
    /// The target came up but slipped during the hold.
    Dropped,
    /// The policy offered no reachable grasp.
    NoGrasp,
    /// The attempts ran out.
    OutOfActions,
}

/// One trial's record (written as JSON per trial).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialRecord {
    pub seed: u64,
    pub instruction: String,
    pub target_id: u32,
    /// Every object the instruction fits (more than one: ambiguous).
    #[serde(default)]
    pub satisfied_by: Vec<u32>,
    #[serde(default)]
    pub protocol: Protocol,
    pub object_ids: Vec<u32>,
    pub actions: Vec<ActionRecord>,
    pub outcome: Outcome,
    /// Simulated seconds and wall-clock seconds.
    pub sim_s: f64,
    pub wall_s: f64,
}

fn facts(world: &World, objects: &[SimObject]) -> Vec<ObjectFacts> {
    objects
        .iter()
        .map(|o| {
            let c = world.pose(o.body).translation.vector;
            ObjectFacts {
                id: o.info.id,
                category: o.info.category,
                colour: o.info.colour.clone(),
                position: [c.x, c.y, c.z],
            }
        })
        .collect()
}

/// A moment of a trial worth a picture: the settled scene, and the world right after each action
/// (a lifted object still in the air) with the grasp that was tried.
pub struct Moment<'a> {
    pub world: &'a World,
    pub objects: &'a [SimObject],
    pub grasp: Option<&'a Grasp>,
    /// 0 for the settled scene, k for the world after action k.
    pub index: usize,
    pub caption: String,
}

/// Runs trial `seed` with `policy` under the seed paper's protocol.
pub fn run_trial(
    library: &ObjectLibrary,
    policy: &mut dyn Policy,
    seed: u64,
) -> Result<TrialRecord, mmgrasp_data::DataError> {
    run_trial_recorded(library, policy, seed, Protocol::Seed, &mut |_| {})
}

/// The library id of the object `g` aims at: the label of the observed point nearest its centre,
/// within [`AIM_M`].
pub fn aimed_at(obs: &Observation, g: &Grasp) -> Option<u32> {
    obs.cloud
        .iter()
        .zip(&obs.labels)
        .filter(|(_, &l)| l > 0)
        .map(|(p, &l)| ((p - g.translation).norm(), u32::from(l) - 1))
        .filter(|(d, _)| *d < AIM_M)
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, id)| id)
}

/// [`run_trial`] under `protocol`, showing each [`Moment`] to `record`.
pub fn run_trial_recorded(
    library: &ObjectLibrary,
    policy: &mut dyn Policy,
    seed: u64,
    protocol: Protocol,
    record: &mut dyn FnMut(&Moment),
) -> Result<TrialRecord, mmgrasp_data::DataError> {
    let t0 = std::time::Instant::now();
    let debug = std::env::var("MMGRASP_SIM_DEBUG").is_ok();
    policy.begin_trial(seed);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let count = rng.random_range(OBJECTS.0..=OBJECTS.1);
    let mut world = World::new();
    let clutter = drop_clutter(&mut world, library, count, seed)?;
    let mut objects = clutter.objects;
    let object_ids = objects.iter().map(|o| o.info.id).collect();
    let pool = instructions_for(&facts(&world, &objects), Phrasing::Seen, seed);
    let instruction = pool[rng.random_range(0..pool.len().max(1)).min(pool.len() - 1)].clone();
    record(&Moment {
        world: &world,
        objects: &objects,
        grasp: None,
        index: 0,
        caption: format!("{:?}", instruction.text),
    });
    let mut arm = HOME;
    let mut actions = Vec::new();
    let mut outcome = Outcome::OutOfActions;
    while actions.len() < protocol.max_actions() {
        let obs = observe(&world, &objects, library, seed ^ actions.len() as u64)?;
        let poses: Vec<_> = objects.iter().map(|o| world.pose(o.body)).collect();
        let grasps = policy.grasps(&Decision {
            observation: &obs,
            instruction: &instruction,
            objects: &objects,
            poses: &poses,
            world: &world,
            arm,
            actions_left: protocol.max_actions() - actions.len(),
        });
        let before = positions(&world, &objects);
        let mut tried = None;
        let mut aimed_id = None;
        let mut rejected = Vec::new();
        for (rank, g) in grasps.iter().enumerate().take(CANDIDATES_PER_ACTION) {
            let Executed { attempt: a, reach } = attempt(&mut world, &objects, g, &mut arm);
            if let Attempt::Unreachable { reason } = &a {
                if debug {
                    let (t, a) = (g.translation, g.approach());
                    eprintln!(
                        "  rejected at [{:.3}, {:.3}, {:.3}] approach [{:.2}, {:.2}, {:.2}] depth {:.3}, aimed at {:?}: {reason}",
                        t.x, t.y, t.z, a.x, a.y, a.z, g.depth, aimed_at(&obs, g)
                    );
                }
                rejected.push(reason.clone());
            } else {
                aimed_id = aimed_at(&obs, g);
                policy.attempted(g, &a);
                record(&Moment {
                    world: &world,
                    objects: &objects,
                    grasp: Some(g),
                    index: actions.len() + 1,
                    caption: format!("{a:?}"),
                });
                tried = Some((a, reach, TriedGrasp::new(rank, g)));
                break;
            }
        }
        if debug {
            eprintln!(
                "action {}: {} candidates, rejected {rejected:?}, then {:?}, reached {:?}",
                actions.len(),
                grasps.len(),
                tried.as_ref().map(|t| &t.0),
                tried.as_ref().map(|t| &t.1.reached)
            );
        }
        let Some((a, reach, tried_grasp)) = tried else {
            outcome = Outcome::NoGrasp;
            break;
        };
        let after = positions(&world, &objects);
        let lifted = match &a {
            Attempt::Lifted { object, .. } => Some(*object),
            _ => None,
        };
        let other = |i: usize| Some(i) != lifted;
        let disturbance = largest_displacement(&before, &after, |i| other(i) && reach.reached[i]);
        let drift = largest_displacement(&before, &after, |i| other(i) && !reach.reached[i]);
        if debug {
            for (i, (b, a)) in before.iter().zip(&after).enumerate() {
                if other(i) && (a - b).norm() > DISTURBANCE_M {
                    eprintln!(
                        "  {:?} {} moved {:?} (lifted {:?}), reached by the attempt: {}",
                        objects[i].info.category,
                        objects[i].info.id,
                        (a - b).as_slice(),
                        lifted.map(|l| objects[l].info.category),
                        reach.reached[i]
                    );
                }
            }
        }
        actions.push(ActionRecord {
            attempt: a.clone(),
            aimed_id,
            lifted_id: lifted.map(|i| objects[i].info.id),
            disturbance_m: disturbance,
            drift_m: drift,
            grasp: Some(tried_grasp),
        });
        if let Attempt::Lifted { object, held } = a {
            if instruction.satisfied_by.contains(&objects[object].info.id) {
                outcome = match (held, disturbance <= DISTURBANCE_M) {
                    (true, true) => Outcome::Success,
                    (true, false) => Outcome::Disturbed,
                    (false, _) => Outcome::Dropped,
                };
                break;
            }
            remove_object(&mut world, &objects[object]);
            objects.remove(object);
        }
        // What the attempt knocked or the removed object carried comes to rest before the next
        // observation (the next decision saw it in mid-fall and planned on a pose it had left).
        settle(&mut world, &objects, MAX_SETTLE_BETWEEN_ACTIONS_S);
    }
    Ok(TrialRecord {
        seed,
        instruction: instruction.text.clone(),
        target_id: instruction.target,
        satisfied_by: instruction.satisfied_by.clone(),
        protocol,
        object_ids,
        actions,
        outcome,
        sim_s: world.time_s(),
        wall_s: t0.elapsed().as_secs_f64(),
    })
}

/// The points of the fused cloud that show one object (ground truth from the label images).
pub fn object_points(obs: &Observation, id: u32) -> Vec<Point3<f64>> {
    obs.cloud
        .iter()
        .zip(&obs.labels)
        .filter(|(_, &l)| u32::from(l) == id + 1)
        .map(|(p, _)| *p)
        .collect()
}
