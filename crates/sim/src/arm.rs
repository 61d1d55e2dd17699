//! The UR5's links as kinematic capsules along the arm's centreline (the DH frame origins), moved
//! with the joints the controller plans. They push objects they meet (the contact force counts
//! towards the approach's abort) and, by collision groups, never touch each other or the gripper.
//! The base-to-shoulder link is left out: it stands on the table.

use mmgrasp_geometry::{Isometry3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;

use crate::gripper::{to_pose, World, ARM_GROUP, DT_S, WORLD_GROUP};
use crate::ur5::{frame_origins, Joints};

/// Capsule radius of the links from the shoulder (upper arm, forearm, wrists 1-3), m (the UR5's
/// tubes are ~9 cm across, its wrists ~7.5 cm).
pub const LINK_RADII_M: [f64; 5] = [0.045, 0.04, 0.0375, 0.0375, 0.0375];

fn groups() -> InteractionGroups {
    InteractionGroups::new(ARM_GROUP, WORLD_GROUP, InteractionTestMode::And)
}

/// The capsules at joints `q`: (pose with the capsule's axis along local y, half length, radius).
pub fn links(q: &Joints) -> Vec<(Isometry3<f64>, f64, f64)> {
    let o = frame_origins(q);
    (1..6)
        .filter_map(|i| {
            let (a, b) = (o[i], o[i + 1]);
            let d = b - a;
            let len = d.norm();
            // Zero-length DH steps (none for the UR5, but keep the pose defined).
            (len > 1e-6).then(|| {
                let rot =
                    UnitQuaternion::rotation_between(&Vector3::y(), &d).unwrap_or_else(|| {
                        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
                    });
                (
                    Isometry3::from_parts(((a + b) / 2.0).into(), rot),
                    len / 2.0,
                    LINK_RADII_M[i - 1],
                )
            })
        })
        .collect()
}

/// The arm's link bodies in a world.
pub struct Arm {
    bodies: Vec<RigidBodyHandle>,
}

impl Arm {
    /// Adds the links at joints `q`.
    pub fn add(world: &mut World, q: &Joints) -> Self {
        let w = &mut world.physics;
        let bodies = links(q)
            .into_iter()
            .map(|(pose, half, r)| {
                let b = w
                    .insert_body(RigidBodyBuilder::kinematic_position_based().pose(to_pose(&pose)));
                w.insert_collider(
                    ColliderBuilder::capsule_y(half as f32, r as f32).collision_groups(groups()),
                    Some(b),
                );
                b
            })
            .collect();
        Self { bodies }
    }

    /// The links' bodies, base first.
    pub fn bodies(&self) -> &[RigidBodyHandle] {
        &self.bodies
    }

    /// Moves the links to joints `q` over the next step.
    pub fn move_to(&self, world: &mut World, q: &Joints) {
        for (b, (pose, _, _)) in self.bodies.iter().zip(links(q)) {
            world.physics.bodies[*b].set_next_kinematic_position(to_pose(&pose));
        }
    }

    /// The contact force on the links, N.
    pub fn contact_force(&self, world: &World) -> f64 {
        let w = &world.physics;
        self.bodies
            .iter()
            .flat_map(|b| w.bodies[*b].colliders())
            .flat_map(|c| w.narrow_phase.contact_pairs_with(*c))
            .map(|p| f64::from(p.total_impulse_magnitude()) / DT_S)
            .sum()
    }

    /// Takes the links out of the world.
    pub fn remove(self, world: &mut World) {
        for b in self.bodies {
            world.physics.remove_body_with_colliders(b, true);
        }
    }
}

/// Whether the links at joints `q` would overlap the table or an object.
pub fn overlaps(world: &World, q: &Joints) -> bool {
    links(q).into_iter().any(|(pose, half, r)| {
        world
            .physics
            .intersect_shape(
                to_pose(&pose),
                &Capsule::new_y(half as f32, r as f32),
                QueryFilter::new().groups(groups()),
            )
            .next()
            .is_some()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::execute::HOME;

    #[test]
    fn links_follow_the_kinematics_and_stay_off_the_table_at_home() {
        let q = HOME;
        let l = links(&q);
        assert_eq!(l.len(), 5);
        // The last capsule ends at the flange.
        let flange = crate::ur5::forward(&q);
        let (pose, half, _) = l[4];
        let end = pose * nalgebra::Point3::new(0.0, half, 0.0);
        let f = Vector3::new(flange[(0, 3)], flange[(1, 3)], flange[(2, 3)]);
        assert!((end.coords - f).norm() < 1e-9, "{end:?} vs {f:?}");
        let mut world = World::new();
        world.step();
        assert!(!overlaps(&world, &q), "home is clear of the table");
        // Upper arm tilted down through the table top.
        let down = [0.0, 0.6, 0.0, 0.0, 0.0, 0.0];
        let down = if frame_origins(&down)[2].z < 0.0 {
            down
        } else {
            [0.0, -0.6, 0.0, 0.0, 0.0, 0.0]
        };
        assert!(frame_origins(&down)[2].z < -0.1);
        assert!(overlaps(&world, &down));
    }
}
