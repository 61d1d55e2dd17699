//! Policies for the trials. [`Oracle`] knows the target and the scene's ground truth: it runs the
//! antipodal sampler on the fused cloud and keeps the grasps on the target's own points (the
//! ceiling of the simulator itself: if it fails, the simulator is the problem).

use mmgrasp_baseline::antipodal::{antipodal_grasps, AntipodalConfig};
use mmgrasp_baseline::cloud::Cloud;
use mmgrasp_geometry::voxel::voxel_downsample;
use mmgrasp_geometry::{Grasp, Point3};

use crate::episode::{object_points, Decision, Policy};
use crate::observe::in_camera;

/// Voxel size the fused cloud is thinned to before sampling, m.
pub const POLICY_VOXEL_M: f64 = 0.004;
/// A grasp belongs to an object when its centre is this close to one of its points, m.
pub const ON_OBJECT_M: f64 = 0.015;

/// Antipodal grasps (base frame, best first) on the fused cloud, seen from the front camera.
pub fn antipodal_on_cloud(d: &Decision, seed: u64) -> Vec<Grasp> {
    let (cam, _) = d.observation.front();
    let pts = voxel_downsample(&in_camera(&d.observation.cloud, cam), POLICY_VOXEL_M);
    let cloud = Cloud::from_points(pts, seed);
    let mut g = antipodal_grasps(
        &cloud,
        &AntipodalConfig {
            seed,
            ..AntipodalConfig::default()
        },
    );
    g.sort_by_score();
    g.grasps.iter().map(|x| x.transformed(&cam.pose)).collect()
}

/// The grasps whose centre lies on `points`.
pub fn on_points(grasps: Vec<Grasp>, points: &[Point3<f64>]) -> Vec<Grasp> {
    let pts = voxel_downsample(points, POLICY_VOXEL_M);
    grasps
        .into_iter()
        .filter(|g| pts.iter().any(|p| (p - g.translation).norm() < ON_OBJECT_M))
        .collect()
}

/// Ground-truth target and labels: the synthetic benchmark's dense grasp labels of the target
/// (force closure on the object's own geometry, computed once per object and kept), posed by the
/// simulator's true pose, lowest μ first (μ ≤ [`ORACLE_MU`]), kept when the gripper does not overlap
/// the physics' colliders along its approach, closes on no other object's points and passes the
/// gripper's collision check against the observed cloud; then antipodal grasps on the target's
/// points.
pub struct Oracle {
    pub seed: u64,
    labels: std::collections::HashMap<u32, std::sync::Arc<mmgrasp_synth::labels::ObjectLabels>>,
}

impl Oracle {
    pub fn new(seed: u64) -> Self {
        Self {
            seed,
            labels: Default::default(),
        }
    }

    fn labels_of(
        &mut self,
        info: &mmgrasp_synth::objects::ObjectInfo,
    ) -> Option<std::sync::Arc<mmgrasp_synth::labels::ObjectLabels>> {
        if let Some(l) = self.labels.get(&info.id) {
            return Some(l.clone());
        }
        let object = info.object().ok()?;
        let points = object.surface_points(
            mmgrasp_synth::objects::object::MODEL_POINTS,
            u64::from(info.id),
        );
        let sdf = object
            .grid_sdf(u64::from(info.id), Default::default())
            .ok()?;
        let l = std::sync::Arc::new(mmgrasp_synth::labels::label_object(
            &object,
            &sdf,
            &points,
            &mmgrasp_synth::labels::LabelConfig {
                max_points: ORACLE_LABEL_POINTS,
                spacing_m: 0.005,
            },
        ));
        self.labels.insert(info.id, l.clone());
        Some(l)
    }

    /// Label grasps of one object (base frame), best (lowest μ) first, collision-free against the
    /// observed cloud.
    fn label_grasps(
        &mut self,
        d: &Decision,
        object: &crate::scene::SimObject,
        pose: &mmgrasp_geometry::Isometry3<f64>,
    ) -> Vec<Grasp> {
        use mmgrasp_geometry::views::{ViewGrid, DEPTHS_M, NUM_ANGLES, NUM_VIEWS};
        let Some(labels) = self.labels_of(&object.info) else {
            return Vec::new();
        };
        let grid = ViewGrid::default();
        let mut scored: Vec<(f32, Grasp)> = Vec::new();
        for p in 0..labels.points.len() {
            for v in 0..NUM_VIEWS {
                for a in 0..NUM_ANGLES {
                    for k in 0..DEPTHS_M.len() {
                        let i = mmgrasp_synth::labels::label_index(p, v, a, k);
                        let mu = labels.mu[i];
                        if mu > 0.0 && mu <= ORACLE_MU {
                            let g = mmgrasp_synth::labels::label_grasp(&labels, &grid, p, v, a, k);
                            scored.push((mu, g.transformed(pose).with_score(f64::from(1.0 - mu))));
                        }
                    }
                }
            }
        }
        scored.sort_by(|a, b| a.0.total_cmp(&b.0));
        let scene = voxel_downsample(&d.observation.cloud, POLICY_VOXEL_M);
        let gripper = mmgrasp_geometry::gripper::GripperModel::default();
        let others: Vec<Point3<f64>> = d
            .observation
            .cloud
            .iter()
            .zip(&d.observation.labels)
            .filter(|(_, &l)| l != 0 && u32::from(l) != object.info.id + 1)
            .map(|(p, _)| *p)
            .collect();
        scored
            .into_iter()
            .map(|(_, g)| g)
            .filter(|g| !closes_on_others(g, &others))
            .filter(|g| !crate::execute::gripper_overlaps(d.world, g))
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
}

/// Points of other objects allowed between the fingers (sensor noise).
pub const OTHERS_BETWEEN_FINGERS: usize = 5;

/// Whether the closing region of `g` (GraspNet's: from `depth_base` behind the grasp point to the
/// fingertips, the opening wide, the fingers high) holds more than [`OTHERS_BETWEEN_FINGERS`] of
/// `others` (a marker lying in a bowl came up with the bowl).
pub fn closes_on_others(g: &Grasp, others: &[Point3<f64>]) -> bool {
    let m = mmgrasp_geometry::gripper::GripperModel::default();
    let r = g.rotation;
    let half = crate::execute::opening(g) / 2.0;
    others
        .iter()
        .filter(|p| {
            let q = r.transpose() * (*p - g.translation);
            q.x > -m.depth_base && q.x < g.depth && q.y.abs() <= half && q.z.abs() < m.height / 2.0
        })
        .nth(OTHERS_BETWEEN_FINGERS)
        .is_some()
}

/// The floor: the antipodal detector's grasps on the cloud in random order, blind to the
/// instruction.
pub struct RandomGrasps {
    pub seed: u64,
}

impl Policy for RandomGrasps {
    fn name(&self) -> &str {
        "random"
    }

    fn begin_trial(&mut self, seed: u64) {
        self.seed = trial_seed(seed);
    }

    fn grasps(&mut self, d: &Decision) -> Vec<Grasp> {
        use rand::seq::SliceRandom;
        use rand::SeedableRng;
        self.seed = self.seed.wrapping_add(1);
        let mut g = antipodal_on_cloud(d, self.seed);
        g.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(self.seed));
        g
    }
}

/// An object that rests on a target (touching it, its centre higher), if any: ground truth from
/// the physics' contacts.
pub fn resting_on_targets(d: &Decision) -> Option<u32> {
    let w = &d.world.physics;
    let centre = |i: usize| d.poses[i].translation.vector.z;
    for (ti, t) in d.objects.iter().enumerate() {
        if !d.instruction.satisfied_by.contains(&t.info.id) {
            continue;
        }
        for (oi, o) in d.objects.iter().enumerate() {
            if d.instruction.satisfied_by.contains(&o.info.id) || centre(oi) <= centre(ti) {
                continue;
            }
            let touching = w.bodies[t.body].colliders().iter().any(|&a| {
                w.bodies[o.body].colliders().iter().any(|&b| {
                    w.narrow_phase
                        .contact_pair(a, b)
                        .is_some_and(|p| p.has_any_active_contact())
                })
            });
            if touching {
                return Some(o.info.id);
            }
        }
    }
    None
}

/// Label points per object for the oracle.
pub const ORACLE_LABEL_POINTS: usize = 24;
/// The oracle takes label grasps holding at this friction coefficient or less (best first; the
/// objects' friction is 0.8).
pub const ORACLE_MU: f32 = 0.8;
/// Label grasps the oracle offers per action.
pub const ORACLE_CANDIDATES: usize = 60;

/// A policy's per-trial seed: a trial plays the same whatever ran before it in the process.
pub fn trial_seed(trial: u64) -> u64 {
    trial.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0x5EED
}

impl Policy for Oracle {
    fn name(&self) -> &str {
        "oracle"
    }

    fn begin_trial(&mut self, seed: u64) {
        self.seed = trial_seed(seed);
    }

    fn grasps(&mut self, d: &Decision) -> Vec<Grasp> {
        // A fresh sample each action, so that a missed grasp is not simply repeated.
        self.seed = self.seed.wrapping_add(1);
        let mut labelled = Vec::new();
        // What rests on a target falls when the target comes up (a disturbance): clear it first.
        let wanted: Vec<u32> = match resting_on_targets(d) {
            Some(id) => vec![id],
            None => d.instruction.satisfied_by.clone(),
        };
        for o in d.objects {
            if wanted.contains(&o.info.id) {
                let pose = d.poses[d.objects.iter().position(|x| x.body == o.body).unwrap_or(0)];
                labelled.extend(self.label_grasps(d, o, &pose));
            }
        }
        if !labelled.is_empty() {
            // The k-th action starts at the k-th best, so that a missed grasp is not repeated.
            let n = labelled.len();
            labelled.rotate_left(self.seed as usize % n);
        }
        // Antipodal grasps on the target's points after the labels: for a target whose labels
        // the arm cannot reach (a flat object's low grasps, too near the table).
        let all = antipodal_on_cloud(d, self.seed);
        let mut fallback = Vec::new();
        for &id in &wanted {
            fallback.extend(on_points(all.clone(), &object_points(d.observation, id)));
        }
        fallback.sort_by(|a, b| b.score.total_cmp(&a.score));
        labelled.extend(fallback);
        labelled
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode::{run_trial, Outcome};
    use mmgrasp_synth::objects::{LibraryConfig, ObjectLibrary};

    #[test]
    fn trials_are_deterministic_and_the_oracle_lifts_targets() {
        let lib = ObjectLibrary::generate(&LibraryConfig::quick(), 0);
        let mut successes = 0;
        let mut first = None;
        // One oracle for all three: a trial must not depend on the ones before it.
        let mut shared = Oracle::new(0);
        let mut last = None;
        for seed in 0..3 {
            let r = run_trial(&lib, &mut shared, seed).unwrap();
            last = Some(r.clone());
            assert!(!r.actions.is_empty() && r.actions.len() <= crate::episode::MAX_ACTIONS);
            successes += usize::from(r.outcome == Outcome::Success);
            first.get_or_insert(r);
        }
        // Over 100 trials the oracle succeeds in most (docs/simulation.md); three quick ones need one.
        assert!(successes >= 1, "{successes} of 3");
        let alone = run_trial(&lib, &mut Oracle::new(0), 2).unwrap();
        let last = last.unwrap();
        assert_eq!(
            (alone.actions, alone.outcome),
            (last.actions, last.outcome),
            "trial 2 alone plays as after trials 0 and 1"
        );
        let again = run_trial(&lib, &mut Oracle::new(0), 0).unwrap();
        let first = first.unwrap();
        assert_eq!(
            (again.actions, again.outcome, again.sim_s),
            (first.actions, first.outcome, first.sim_s),
            "same seed, same trial"
        );
    }
}
