//! Policies for the trials: the instruction-blind floor ([`RandomGrasps`]) and what the others
//! share (antipodal grasps on the fused cloud, grasps on an object's points, the closing-region
//! check). The ceiling, [`crate::oracle::Oracle`], has its own file.

use mmgrasp_baseline::antipodal::{antipodal_grasps, AntipodalConfig};
use mmgrasp_baseline::cloud::Cloud;
use mmgrasp_geometry::voxel::voxel_downsample;
use mmgrasp_geometry::{Grasp, Point3};

use crate::episode::{Decision, Policy};
use crate::observe::in_camera;
pub use crate::oracle::Oracle;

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

/// A policy's per-trial seed: a trial plays the same whatever ran before it in the process.
pub fn trial_seed(trial: u64) -> u64 {
    trial.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0x5EED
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
