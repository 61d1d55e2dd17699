//! Cluttered scenes: objects dropped on a table and settled with rapier3d.

use mmgrasp_geometry::{Isometry3, Point3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};

use crate::objects::{Object, ObjectInfo};

/// Half size of the square drop area on the table, m (the spec's 0.45 m workspace).
pub const WORKSPACE_HALF_M: f64 = 0.225;
/// Objects settle when every one moves slower than this, m/s.
pub const SETTLED_SPEED: f64 = 0.005;
/// Height of the first drop above the table, m.
const DROP_HEIGHT_M: f64 = 0.12;
/// Extra height per further object so that drops do not start interpenetrating, m.
const DROP_STEP_M: f64 = 0.07;
/// Physics step, s.
const DT_S: f32 = 1.0 / 120.0;
/// Give up settling after this long, s.
const MAX_SETTLE_S: f32 = 12.0;
/// Half size of the table collider, m.
const TABLE_HALF_M: f32 = 0.5;
/// An object whose centre ends lower than this or beyond the table edge fell off, m.
const FELL_OFF_Z_M: f64 = -0.02;
/// Friction of every collider.
const FRICTION: f32 = 0.8;

/// One object resting on the table.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Placement {
    /// Library id.
    pub object_id: u32,
    /// Object → table pose.
    pub pose: Isometry3<f64>,
}

/// A settled scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SettledScene {
    /// Objects that came to rest on the table.
    pub placements: Vec<Placement>,
    /// Simulated time until rest, s.
    pub settle_time_s: f64,
    /// Whether every object came below [`SETTLED_SPEED`] before the time limit.
    pub settled: bool,
}

fn to_vec(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

/// Drops `objects` (library entries) in order from staggered heights with random orientations and
/// simulates until rest. Objects that fall off the table are left out of the result.
pub fn settle(objects: &[(&ObjectInfo, Object)], seed: u64) -> SettledScene {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut world = PhysicsWorld::new();
    world.gravity = Vector::new(0.0, 0.0, -9.81);
    world.integration_parameters.dt = DT_S;
    world.insert_collider(
        ColliderBuilder::cuboid(TABLE_HALF_M, TABLE_HALF_M, 0.05)
            .translation(Vector::new(0.0, 0.0, -0.05))
            .friction(FRICTION),
        None,
    );
    let mut handles = Vec::new();
    for (i, (info, object)) in objects.iter().enumerate() {
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            rng.random::<f64>() - 0.5,
            rng.random::<f64>() - 0.5,
            rng.random::<f64>() - 0.5,
            rng.random::<f64>() - 0.5,
        ));
        let xy = [
            rng.random_range(-WORKSPACE_HALF_M..WORKSPACE_HALF_M),
            rng.random_range(-WORKSPACE_HALF_M..WORKSPACE_HALF_M),
        ];
        let z = DROP_HEIGHT_M + DROP_STEP_M * i as f64;
        let rot = Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32);
        let body = RigidBodyBuilder::dynamic()
            .pose(Pose::from_parts(
                Vector::new(xy[0] as f32, xy[1] as f32, z as f32),
                rot,
            ))
            .linear_damping(0.2)
            .angular_damping(0.5)
            .ccd_enabled(true);
        let h = world.insert_body(body);
        for part in object.part_meshes() {
            let pts: Vec<Vector> = part.vertices.iter().map(|v| to_vec(&v.coords)).collect();
            if let Some(c) = ColliderBuilder::convex_hull(&pts) {
                world.insert_collider(
                    c.density(info.category.density() as f32).friction(FRICTION),
                    Some(h),
                );
            }
        }
        handles.push((info.id, h));
    }
    let mut t = 0.0f32;
    let mut settled = false;
    while t < MAX_SETTLE_S {
        world.step();
        t += DT_S;
        if t > 0.5 {
            settled = handles.iter().all(|(_, h)| {
                let b = &world.bodies[*h];
                b.linvel().length() < SETTLED_SPEED as f32 && b.angvel().length() < 0.05
            });
            if settled {
                break;
            }
        }
    }
    let placements = handles
        .iter()
        .filter_map(|(id, h)| {
            let p = world.bodies[*h].position();
            let tr = p.translation;
            let r = p.rotation;
            let pose = Isometry3::from_parts(
                nalgebra::Translation3::new(f64::from(tr.x), f64::from(tr.y), f64::from(tr.z)),
                UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                    f64::from(r.w),
                    f64::from(r.x),
                    f64::from(r.y),
                    f64::from(r.z),
                )),
            );
            let c: Point3<f64> = pose * Point3::origin();
            let on_table = c.z > FELL_OFF_Z_M
                && c.x.abs() < f64::from(TABLE_HALF_M)
                && c.y.abs() < f64::from(TABLE_HALF_M);
            on_table.then_some(Placement {
                object_id: *id,
                pose,
            })
        })
        .collect();
    SettledScene {
        placements,
        settle_time_s: f64::from(t),
        settled,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::{LibraryConfig, ObjectLibrary};

    #[test]
    fn objects_come_to_rest_on_the_table_deterministically() {
        let lib = ObjectLibrary::generate(&LibraryConfig::quick(), 3);
        let chosen: Vec<_> = lib
            .objects
            .iter()
            .take(6)
            .map(|o| (o, o.object().unwrap()))
            .collect();
        let a = settle(&chosen, 11);
        let b = settle(&chosen, 11);
        assert_eq!(a, b, "same seed, same scene");
        assert!(
            a.settled,
            "settled within the time limit ({} s)",
            a.settle_time_s
        );
        assert!(a.placements.len() >= 5);
        for (p, (_, obj)) in a.placements.iter().zip(&chosen) {
            // Resting: the lowest mesh point is at the table (not floating, not sunk).
            let lowest = obj
                .mesh()
                .vertices
                .iter()
                .map(|v| (p.pose * v).z)
                .fold(f64::INFINITY, f64::min);
            assert!(
                lowest > -0.004 && lowest < 0.25,
                "object {} lowest point {lowest}",
                p.object_id
            );
        }
    }
}
