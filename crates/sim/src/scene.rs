//! A trial's clutter: 5-10 objects of the synthetic library dropped into the workspace from 20 cm
//! with random orientations and simulated until everything moves slower than 5 mm/s (the reference
//! environment's procedure). Frames: the robot base (z up, the table top at z = 0).

use mmgrasp_geometry::{Isometry3, UnitQuaternion, Vector3};
use mmgrasp_synth::objects::{ObjectInfo, ObjectLibrary};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rapier3d::prelude::RigidBodyHandle;

use crate::cameras::WORKSPACE_M;
use crate::gripper::World;

/// Drop height of the first object, m, and the extra height per further object (so that drops do
/// not start interpenetrating).
pub const DROP_HEIGHT_M: f64 = 0.2;
pub const DROP_STEP_M: f64 = 0.05;
/// Objects are dropped this far inside the workspace's edges, m.
pub const DROP_MARGIN_M: f64 = 0.06;
/// Settled when every object moves slower than this, m/s.
pub const SETTLED_SPEED_M_S: f32 = 0.005;
/// ... for this long without a break, s (one slow instant is not rest: an object can be slow at
/// the top of a fall).
pub const SETTLED_FOR_S: f64 = 0.5;
/// ... and moves less than this over that time, m: an object tipping over or rocking slowly can
/// stay under the speed threshold for a while and still be on its way.
pub const SETTLED_DRIFT_M: f64 = 0.001;
/// Rounds of dropping again the objects that rolled out of the workspace.
pub const REDROP_ROUNDS: usize = 3;
/// An object dropped again starts this far above the clutter's top, m.
pub const DROP_CLEARANCE_M: f64 = 0.05;
/// Rest counts only after this long, s: objects dropped are slow at the top of their fall.
pub const SETTLE_AFTER_S: f64 = 0.5;
/// Give up settling after this long, s.
pub const MAX_SETTLE_S: f64 = 10.0;
/// Between two actions the scene settles for at most this long, s (about the time a robot takes
/// to put a wrong object aside and return): what the last attempt knocked over, or what the
/// object it removed carried, comes to rest before the next observation.
pub const MAX_SETTLE_BETWEEN_ACTIONS_S: f64 = 3.0;
/// How far past the workspace's edge a settled object may rest and stay in the trial, m.
pub const WORKSPACE_SLACK_M: f64 = 0.02;
/// Friction of the objects.
pub const OBJECT_FRICTION: f32 = 0.8;

/// One object in the world.
#[derive(Debug, Clone)]
pub struct SimObject {
    /// Library entry.
    pub info: ObjectInfo,
    pub body: RigidBodyHandle,
}

/// The objects of a trial, settled.
#[derive(Debug, Clone)]
pub struct Clutter {
    pub objects: Vec<SimObject>,
    /// Simulated time to rest, s, and whether rest was reached.
    pub settle_time_s: f64,
    pub settled: bool,
}

/// Drops `count` distinct objects drawn from `library` (with `seed`) and settles them.
pub fn drop_clutter(
    world: &mut World,
    library: &ObjectLibrary,
    count: usize,
    seed: u64,
) -> Result<Clutter, mmgrasp_data::DataError> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut pool: Vec<&ObjectInfo> = library.objects.iter().collect();
    pool.shuffle(&mut rng);
    let mut objects = Vec::new();
    for (i, info) in pool.into_iter().take(count).enumerate() {
        let parts = crate::shapes::physics_pieces(info.id, &info.object()?);
        let pose = drop_pose(&mut rng, DROP_HEIGHT_M + DROP_STEP_M * i as f64);
        let body = world.add_object(
            &parts,
            &pose,
            info.category.density() as f32,
            OBJECT_FRICTION,
        );
        objects.push(SimObject {
            info: info.clone(),
            body,
        });
    }
    // Settled, then the objects that rolled out of the workspace are dropped again (the trial
    // keeps its 5-10 objects: by the first settling, 1.7 per scene had rolled off), and the
    // scene settles again; what still lies outside after the last round is taken away. Whatever
    // leaned on a taken object settles too: left unsettled, a bowl resting on one slid 1.3 cm
    // during the first approach and counted as a disturbance (trial 34).
    let mut t = 0.0;
    let mut round = 0;
    let settled = loop {
        let (dt, rest) = settle(world, &objects, MAX_SETTLE_S);
        t += dt;
        let outside: Vec<usize> = (0..objects.len())
            .filter(|&i| !in_workspace(&world.pose(objects[i].body).translation.vector))
            .collect();
        if outside.is_empty() {
            break rest;
        }
        round += 1;
        if round > REDROP_ROUNDS {
            for &i in outside.iter().rev() {
                world
                    .physics
                    .remove_body_with_colliders(objects[i].body, true);
                objects.remove(i);
            }
            let (dt, rest) = settle(world, &objects, MAX_SETTLE_S);
            t += dt;
            break rest;
        }
        let top = clutter_top(world, &objects);
        for (k, &i) in outside.iter().enumerate() {
            let pose = drop_pose(&mut rng, top + DROP_CLEARANCE_M + DROP_STEP_M * k as f64);
            let b = &mut world.physics.bodies[objects[i].body];
            b.set_position(crate::gripper::to_pose(&pose), true);
            b.set_linvel(Default::default(), true);
            b.set_angvel(Default::default(), true);
        }
    };
    Ok(Clutter {
        objects,
        settle_time_s: t,
        settled,
    })
}

/// A drop pose: uniformly random orientation, over the workspace inside [`DROP_MARGIN_M`], at
/// height `z`.
fn drop_pose<R: Rng>(rng: &mut R, z: f64) -> Isometry3<f64> {
    let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        rng.random::<f64>() - 0.5,
        rng.random::<f64>() - 0.5,
        rng.random::<f64>() - 0.5,
        rng.random::<f64>() - 0.5,
    ));
    let [wx, wy, _] = WORKSPACE_M;
    let x = rng.random_range(wx.0 + DROP_MARGIN_M..wx.1 - DROP_MARGIN_M);
    let y = rng.random_range(wy.0 + DROP_MARGIN_M..wy.1 - DROP_MARGIN_M);
    Isometry3::from_parts(Vector3::new(x, y, z).into(), q)
}

/// The highest point of the objects' colliders, m (0 with none).
fn clutter_top(world: &World, objects: &[SimObject]) -> f64 {
    objects
        .iter()
        .flat_map(|o| world.physics.bodies[o.body].colliders())
        .map(|&c| f64::from(world.physics.colliders[c].compute_aabb().maxs.z))
        .fold(0.0, f64::max)
}

/// Steps the world until every object has been at rest for [`SETTLED_FOR_S`] (none counts before
/// [`SETTLE_AFTER_S`]), at most `max_s`. Returns the time simulated and whether rest was reached.
pub fn settle(world: &mut World, objects: &[SimObject], max_s: f64) -> (f64, bool) {
    let positions = |world: &World| -> Vec<Vector3<f64>> {
        objects
            .iter()
            .map(|o| world.pose(o.body).translation.vector)
            .collect()
    };
    let (mut t, mut resting_since) = (0.0, None);
    while t < max_s {
        world.step();
        t += crate::gripper::DT_S;
        if t > SETTLE_AFTER_S && at_rest(world, objects) {
            let (since, from) = resting_since.get_or_insert_with(|| (t, positions(world)));
            if t - *since >= SETTLED_FOR_S {
                let drift = positions(world)
                    .iter()
                    .zip(from.iter())
                    .map(|(a, b)| (a - b).norm())
                    .fold(0.0, f64::max);
                if drift < SETTLED_DRIFT_M {
                    return (t, true);
                }
                resting_since = None;
            }
        } else {
            resting_since = None;
        }
    }
    (t, false)
}

/// Whether a point (base frame) lies over the workspace, within [`WORKSPACE_SLACK_M`].
pub fn in_workspace(p: &Vector3<f64>) -> bool {
    let [wx, wy, _] = WORKSPACE_M;
    p.x > wx.0 - WORKSPACE_SLACK_M
        && p.x < wx.1 + WORKSPACE_SLACK_M
        && p.y > wy.0 - WORKSPACE_SLACK_M
        && p.y < wy.1 + WORKSPACE_SLACK_M
        && p.z > -0.01
}

/// Whether every object moves slower than [`SETTLED_SPEED_M_S`].
pub fn at_rest(world: &World, objects: &[SimObject]) -> bool {
    objects.iter().all(|o| {
        let b = &world.physics.bodies[o.body];
        b.linvel().length() < SETTLED_SPEED_M_S && b.angvel().length() < 0.05
    })
}

/// Bodies already in a world as a trial's objects, with the library's first entries as their
/// identities (for tests).
#[cfg(test)]
pub(crate) fn test_objects(bodies: &[RigidBodyHandle], library: &ObjectLibrary) -> Vec<SimObject> {
    bodies
        .iter()
        .zip(&library.objects)
        .map(|(&body, info)| SimObject {
            info: info.clone(),
            body,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use mmgrasp_synth::objects::LibraryConfig;

    #[test]
    fn dropped_objects_settle_in_the_workspace_deterministically() {
        let lib = ObjectLibrary::generate(&LibraryConfig::quick(), 0);
        let run = || {
            let mut w = World::new();
            let c = drop_clutter(&mut w, &lib, 6, 3).unwrap();
            let poses: Vec<_> = c.objects.iter().map(|o| w.pose(o.body)).collect();
            (c.settled, c.settle_time_s, poses)
        };
        let (settled, t, poses) = run();
        assert!(settled, "at rest after {t} s");
        assert_eq!(poses.len(), 6, "all kept");
        for p in &poses {
            let c = p.translation.vector;
            assert!(c.z > -0.01 && c.z < 0.2, "on the table: {c:?}");
            assert!(in_workspace(&c), "in the workspace: {c:?}");
        }
        assert_eq!(run().2, poses, "same seed, same clutter");
    }

    /// The settled clutter of trial `seed` of `mmgrasp sim` (default library, the trial's count).
    fn trial_clutter(seed: u64) -> (World, Clutter) {
        let lib = ObjectLibrary::generate(&LibraryConfig::default(), 0);
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed);
        let count = rand::Rng::random_range(
            &mut rng,
            crate::episode::OBJECTS.0..=crate::episode::OBJECTS.1,
        );
        let mut w = World::new();
        let c = drop_clutter(&mut w, &lib, count, seed).unwrap();
        (w, c)
    }

    #[test]
    fn objects_that_rolled_out_are_dropped_again_and_the_trial_keeps_its_count() {
        // Trial 7: 3 of its 5 objects rolled off the workspace in the first settling.
        let (w, c) = trial_clutter(7);
        assert_eq!(c.objects.len(), 5);
        assert!(c.settled);
        for o in &c.objects {
            assert!(in_workspace(&w.pose(o.body).translation.vector));
        }
    }
}
