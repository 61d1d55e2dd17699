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
/// Give up settling after this long, s.
pub const MAX_SETTLE_S: f64 = 10.0;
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
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            rng.random::<f64>() - 0.5,
            rng.random::<f64>() - 0.5,
            rng.random::<f64>() - 0.5,
            rng.random::<f64>() - 0.5,
        ));
        let [wx, wy, _] = WORKSPACE_M;
        let x = rng.random_range(wx.0 + DROP_MARGIN_M..wx.1 - DROP_MARGIN_M);
        let y = rng.random_range(wy.0 + DROP_MARGIN_M..wy.1 - DROP_MARGIN_M);
        let z = DROP_HEIGHT_M + DROP_STEP_M * i as f64;
        let pose = Isometry3::from_parts(Vector3::new(x, y, z).into(), q);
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
    let (mut t, mut resting_since, mut settled) = (0.0, None, false);
    while t < MAX_SETTLE_S {
        world.step();
        t += crate::gripper::DT_S;
        if t > 0.5 && at_rest(world, &objects) {
            let since = *resting_since.get_or_insert(t);
            if t - since >= SETTLED_FOR_S {
                settled = true;
                break;
            }
        } else {
            resting_since = None;
        }
    }
    // Objects that rolled out of the workspace are taken away (they are not part of the trial).
    let mut kept = Vec::with_capacity(objects.len());
    for o in objects {
        if in_workspace(&world.pose(o.body).translation.vector) {
            kept.push(o);
        } else {
            world.physics.remove_body_with_colliders(o.body, true);
        }
    }
    Ok(Clutter {
        objects: kept,
        settle_time_s: t,
        settled,
    })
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
        assert!((4..=6).contains(&poses.len()), "{} kept", poses.len());
        for p in &poses {
            let c = p.translation.vector;
            assert!(c.z > -0.01 && c.z < 0.2, "on the table: {c:?}");
            assert!(in_workspace(&c), "in the workspace: {c:?}");
        }
        assert_eq!(run().2, poses, "same seed, same clutter");
    }

    #[test]
    fn a_settled_scene_stays_put_with_nothing_touching_it() {
        // Trial 80 of `mmgrasp sim` (the default library), where a drill fell over during the first
        // attempt: left alone, the settled scene stays put (so the attempt knocked it).
        let lib = ObjectLibrary::generate(&LibraryConfig::default(), 0);
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(80);
        let count = rand::Rng::random_range(
            &mut rng,
            crate::episode::OBJECTS.0..=crate::episode::OBJECTS.1,
        );
        let mut w = World::new();
        let c = drop_clutter(&mut w, &lib, count, 80).unwrap();
        // (It spends the whole settling time here: something keeps a slow motion.)
        let before: Vec<_> = c
            .objects
            .iter()
            .map(|o| w.pose(o.body).translation.vector)
            .collect();
        for _ in 0..(3.0 / crate::gripper::DT_S) as usize {
            w.step();
        }
        for (o, b) in c.objects.iter().zip(&before) {
            let moved = (w.pose(o.body).translation.vector - b).norm();
            assert!(
                moved < crate::episode::DISTURBANCE_M,
                "{:?} moved {moved:.3} m in 3 s on its own",
                o.info.category
            );
        }
    }
}
