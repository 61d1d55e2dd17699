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

/// Ground-truth target, antipodal grasps on it.
pub struct Oracle {
    pub seed: u64,
}

impl Policy for Oracle {
    fn name(&self) -> &str {
        "oracle"
    }

    fn grasps(&mut self, d: &Decision) -> Vec<Grasp> {
        // A fresh sample each action, so that a missed grasp is not simply repeated.
        self.seed = self.seed.wrapping_add(1);
        let all = antipodal_on_cloud(d, self.seed);
        let mut out = Vec::new();
        for &id in &d.instruction.satisfied_by {
            out.extend(on_points(all.clone(), &object_points(d.observation, id)));
        }
        out.sort_by(|a, b| b.score.total_cmp(&a.score));
        out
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
        for seed in 0..3 {
            let r = run_trial(&lib, &mut Oracle { seed: 0 }, seed).unwrap();
            assert!(!r.actions.is_empty() && r.actions.len() <= crate::episode::MAX_ACTIONS);
            successes += usize::from(r.outcome == Outcome::Success);
            first.get_or_insert(r);
        }
        // Not yet the simulator's ceiling (issue 6): a miss is often a shallow grasp on a rim.
        assert!(successes >= 1, "{successes} of 3");
        let again = run_trial(&lib, &mut Oracle { seed: 0 }, 0).unwrap();
        let first = first.unwrap();
        assert_eq!(
            (again.actions, again.outcome, again.sim_s),
            (first.actions, first.outcome, first.sim_s),
            "same seed, same trial"
        );
    }
}
