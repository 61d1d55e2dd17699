//! The parallel-jaw gripper in a rapier world: a kinematic palm (driven along a planned path by the
//! arm's controller) and two dynamic fingers on force-limited prismatic motors, with the contact
//! settings that hold a grip (measured here with rapier 0.36, see `specs/sim-benchmark.md`): 240 Hz
//! steps, stiff critically damped contacts (natural frequency 240 Hz, damping ratio 1), length unit
//! 0.1 m, 4 solver iterations. With rapier's defaults the fingers sink into or pass through objects.
//!
//! Gripper frame (GraspNet's): x = approach (out of the palm), y = closing axis, z = x × y. The
//! fingertips' centre is [`FINGER_LENGTH_M`] ahead of the palm along x.

use mmgrasp_geometry::{Isometry3, Point3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;

/// Physics step, s (the reference environment's 240 Hz).
pub const DT_S: f64 = 1.0 / 240.0;
/// Contact natural frequency, Hz, and damping ratio (the stiffness that holds a grip).
pub const CONTACT_FREQUENCY_HZ: f32 = 240.0;
pub const CONTACT_DAMPING_RATIO: f32 = 1.0;
/// rapier's length unit for its tolerances, m.
pub const LENGTH_UNIT_M: f32 = 0.1;
/// Solver iterations per step.
pub const SOLVER_ITERATIONS: usize = 4;
/// A contact holds the upper body up when its normal's upward component is at least this (cos 45°).
pub const SUPPORT_NORMAL_Z: f32 = std::f32::consts::FRAC_1_SQRT_2;
/// Largest opening (GraspNet's gripper), m.
pub const MAX_WIDTH_M: f64 = 0.1;
/// Finger length along the approach, m; the fingertips' centre is this far ahead of the palm.
/// GraspNet's gripper model keeps the palm `depth_base` = 2 cm behind the grasp point and the
/// fingertips up to 4 cm ahead of it (the deepest label), so 6 cm of finger never puts the palm in
/// front of the region the labels checked. (With 4 cm, a 4 cm-deep grasp put the palm on the grasp
/// point, on the object's surface, and pushed a lemon through the table.)
pub const FINGER_LENGTH_M: f64 = 0.06;
/// Finger thickness along the closing axis and height along z, m.
pub const FINGER_THICKNESS_M: f64 = 0.01;
pub const FINGER_HEIGHT_M: f64 = 0.02;
/// Finger mass, kg.
pub const FINGER_MASS_KG: f32 = 0.05;
/// The finger motors' force limit, N (5 N holds a 0.3 kg box at μ 0.5; 2 N drops it).
pub const GRIP_FORCE_N: f32 = 20.0;
/// Closing speed, m/s (faster made the grip jitter and slip).
pub const CLOSING_SPEED_M_S: f32 = 0.1;
/// The finger motors' velocity gain, N·s/m: high, so that a stalled finger presses with the full
/// [`GRIP_FORCE_N`] (force = gain × speed error, clamped).
pub const MOTOR_GAIN_N_S_M: f32 = 1000.0;
/// Friction of the finger pads (the reference's 0.9).
pub const PAD_FRICTION: f32 = 0.9;
/// Friction of the table (the reference's 1.1).
pub const TABLE_FRICTION: f32 = 1.1;
/// Half size of the table collider, m (its top at z = 0), and its centre (base frame): under the
/// workspace, and under the arm's base.
pub const TABLE_HALF_M: f32 = 0.6;
pub const TABLE_CENTRE_X_M: f32 = 0.5;

/// Collision groups: the gripper's bodies never collide with each other or with the arm.
pub(crate) const GRIPPER_GROUP: Group = Group::GROUP_1;
pub(crate) const WORLD_GROUP: Group = Group::GROUP_2;
/// The arm's links: they touch the world, never each other or the gripper (adjacent links overlap
/// at their joints, and the wrist overlaps the palm).
pub(crate) const ARM_GROUP: Group = Group::GROUP_3;

fn v(p: &Vector3<f64>) -> Vector {
    Vector::new(p.x as f32, p.y as f32, p.z as f32)
}

/// An isometry as rapier's pose.
pub fn to_pose(t: &Isometry3<f64>) -> Pose {
    let q = t.rotation;
    Pose::from_parts(
        v(&t.translation.vector),
        Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32),
    )
}

/// rapier's pose as an isometry.
pub fn from_pose(p: &Pose) -> Isometry3<f64> {
    let (t, r) = (p.translation, p.rotation);
    Isometry3::from_parts(
        nalgebra::Translation3::new(f64::from(t.x), f64::from(t.y), f64::from(t.z)),
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            f64::from(r.w),
            f64::from(r.x),
            f64::from(r.y),
            f64::from(r.z),
        )),
    )
}

/// A physics world with a table, set up for grasping.
pub struct World {
    pub physics: PhysicsWorld,
    pub table: ColliderHandle,
    /// Steps taken so far.
    pub steps: u64,
}

impl World {
    /// An empty table (top at z = 0, base frame: z up), gravity −9.8 m/s².
    pub fn new() -> Self {
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::new(0.0, 0.0, -9.8);
        let p = &mut physics.integration_parameters;
        p.dt = DT_S as f32;
        p.contact_softness = SpringCoefficients::new(CONTACT_FREQUENCY_HZ, CONTACT_DAMPING_RATIO);
        p.static_contact_softness =
            SpringCoefficients::new(CONTACT_FREQUENCY_HZ, CONTACT_DAMPING_RATIO);
        p.length_unit = LENGTH_UNIT_M;
        p.num_solver_iterations = SOLVER_ITERATIONS;
        let table = physics.insert_collider(
            ColliderBuilder::cuboid(TABLE_HALF_M, TABLE_HALF_M, 0.05)
                .translation(Vector::new(TABLE_CENTRE_X_M, 0.0, -0.05))
                .friction(TABLE_FRICTION)
                .collision_groups(InteractionGroups::new(
                    WORLD_GROUP,
                    Group::ALL,
                    InteractionTestMode::And,
                )),
            None,
        );
        Self {
            physics,
            table,
            steps: 0,
        }
    }

    /// Adds a dynamic object made of convex parts (vertices in the object frame, m) at `pose`.
    pub fn add_object(
        &mut self,
        parts: &[Vec<Point3<f64>>],
        pose: &Isometry3<f64>,
        density: f32,
        friction: f32,
    ) -> RigidBodyHandle {
        let h = self.physics.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(to_pose(pose))
                .ccd_enabled(true)
                // A sleeping object squeezed by the fingers did not wake and stayed put while the
                // fingers slid off it.
                .can_sleep(false),
        );
        for part in parts {
            let pts: Vec<Vector> = part.iter().map(|p| v(&p.coords)).collect();
            if let Some(c) = ColliderBuilder::convex_hull(&pts) {
                self.physics.insert_collider(
                    c.density(density)
                        .friction(friction)
                        .collision_groups(InteractionGroups::new(
                            WORLD_GROUP,
                            Group::ALL,
                            InteractionTestMode::And,
                        )),
                    Some(h),
                );
            }
        }
        h
    }

    /// One physics step.
    pub fn step(&mut self) {
        self.physics.step();
        self.steps += 1;
    }

    /// Simulated time so far, s.
    pub fn time_s(&self) -> f64 {
        self.steps as f64 * DT_S
    }

    /// The colliders in active contact with any collider of `body` (as of the last step; a
    /// collider removed since then is still listed, its handle no longer in the set).
    pub fn touching(&self, body: RigidBodyHandle) -> Vec<ColliderHandle> {
        let own = self.physics.bodies[body].colliders();
        own.iter()
            .flat_map(|&c| self.physics.narrow_phase.contact_pairs_with(c))
            .filter(|p| p.has_any_active_contact())
            .map(|p| {
                if own.contains(&p.collider1) {
                    p.collider2
                } else {
                    p.collider1
                }
            })
            .collect()
    }

    /// Whether body `below` holds body `above` up: some active contact between them whose normal,
    /// from `below` towards `above`, points upwards within 45 degrees ([`SUPPORT_NORMAL_Z`]).
    pub fn supports(&self, below: RigidBodyHandle, above: RigidBodyHandle) -> bool {
        let (lower, upper) = (
            self.physics.bodies[below].colliders(),
            self.physics.bodies[above].colliders(),
        );
        lower.iter().any(|&c| {
            self.physics
                .narrow_phase
                .contact_pairs_with(c)
                .filter(|p| p.has_any_active_contact())
                .any(|p| {
                    // A manifold's normal points from the pair's first collider to its second.
                    let sign = if upper.contains(&p.collider2) {
                        1.0
                    } else if upper.contains(&p.collider1) {
                        -1.0
                    } else {
                        return false;
                    };
                    p.solver_manifolds()
                        .iter()
                        .filter(|m| !m.data.solver_contacts.is_empty())
                        .any(|m| sign * m.data.normal.z >= SUPPORT_NORMAL_Z)
                })
        })
    }

    /// A copy of the world to try something in (what moves if a body is taken away) without
    /// touching this one. The pipelines are workspaces and start afresh; the sets, the broad and
    /// narrow phases (contacts with their warm-start impulses) and the islands are copied.
    pub fn fork(&self) -> Self {
        let w = &self.physics;
        Self {
            physics: PhysicsWorld {
                gravity: w.gravity,
                integration_parameters: w.integration_parameters,
                physics_pipeline: PhysicsPipeline::new(),
                collision_pipeline: CollisionPipeline::new(),
                islands: w.islands.clone(),
                broad_phase: w.broad_phase.clone(),
                narrow_phase: w.narrow_phase.clone(),
                bodies: w.bodies.clone(),
                colliders: w.colliders.clone(),
                impulse_joints: w.impulse_joints.clone(),
                multibody_joints: w.multibody_joints.clone(),
                soft_bodies: w.soft_bodies.clone(),
                ccd_solver: CCDSolver::new(),
            },
            table: self.table,
            steps: self.steps,
        }
    }

    /// The body a collider belongs to, if it is still in the world and has one.
    pub fn body_of(&self, c: ColliderHandle) -> Option<RigidBodyHandle> {
        self.physics.colliders.get(c).and_then(|c| c.parent())
    }

    /// The pose of a body.
    pub fn pose(&self, h: RigidBodyHandle) -> Isometry3<f64> {
        from_pose(self.physics.bodies[h].position())
    }
}

impl Default for World {
    fn default() -> Self {
        Self::new()
    }
}

/// The palm's box: half extents and centre in the gripper frame, m (behind the fingers' base,
/// as wide as the widest opening).
pub fn palm_box() -> (Vector3<f64>, Vector3<f64>) {
    (
        Vector3::new(0.01, MAX_WIDTH_M / 2.0 + FINGER_THICKNESS_M, 0.01),
        Vector3::new(-0.01, 0.0, 0.0),
    )
}

/// The gripper's bodies in a [`World`].
pub struct Gripper {
    pub palm: RigidBodyHandle,
    pub fingers: [RigidBodyHandle; 2],
    joints: [ImpulseJointHandle; 2],
}

impl Gripper {
    /// Adds a gripper open to `opening` (m, at most [`MAX_WIDTH_M`]) with its palm at `palm`
    /// (gripper frame → base frame).
    pub fn add(world: &mut World, palm: &Isometry3<f64>, opening: f64) -> Self {
        let w = &mut world.physics;
        let groups = InteractionGroups::new(GRIPPER_GROUP, WORLD_GROUP, InteractionTestMode::And);
        let palm_h =
            w.insert_body(RigidBodyBuilder::kinematic_position_based().pose(to_pose(palm)));
        let (half, offset) = palm_box();
        w.insert_collider(
            ColliderBuilder::cuboid(half.x as f32, half.y as f32, half.z as f32)
                .translation(v(&offset))
                .collision_groups(groups),
            Some(palm_h),
        );
        let opening = opening.clamp(0.0, MAX_WIDTH_M);
        let half = (opening + FINGER_THICKNESS_M) / 2.0;
        let mut fingers = Vec::new();
        let mut joints = Vec::new();
        for side in [-1.0f64, 1.0] {
            // Finger centre in the palm frame: half the finger length ahead, at the open width.
            let local = Vector3::new(FINGER_LENGTH_M / 2.0, side * half, 0.0);
            let pose = palm * nalgebra::Translation3::from(local);
            let f = w.insert_body(
                RigidBodyBuilder::dynamic()
                    .pose(to_pose(&pose))
                    .ccd_enabled(true),
            );
            w.insert_collider(
                ColliderBuilder::cuboid(
                    (FINGER_LENGTH_M / 2.0) as f32,
                    (FINGER_THICKNESS_M / 2.0) as f32,
                    (FINGER_HEIGHT_M / 2.0) as f32,
                )
                .mass(FINGER_MASS_KG)
                .friction(PAD_FRICTION)
                .collision_groups(groups),
                Some(f),
            );
            // Slides along the closing axis from the open position: 0 = as opened, opening/2 =
            // closed on the centre (negative: wider, up to the largest opening).
            let axis = Vector::new(0.0, -side as f32, 0.0);
            let joint = PrismaticJointBuilder::new(axis)
                .local_anchor1(v(&local))
                .local_anchor2(Vector::ZERO)
                .limits([
                    ((opening - MAX_WIDTH_M) / 2.0) as f32,
                    (opening / 2.0) as f32,
                ])
                .motor_model(MotorModel::ForceBased)
                .motor_velocity(0.0, MOTOR_GAIN_N_S_M)
                .motor_max_force(GRIP_FORCE_N)
                .contacts_enabled(false);
            joints.push(w.insert_impulse_joint(palm_h, f, joint));
            fingers.push(f);
        }
        Self {
            palm: palm_h,
            fingers: [fingers[0], fingers[1]],
            joints: [joints[0], joints[1]],
        }
    }

    /// Drives both fingers inwards (`close`) or outwards at [`CLOSING_SPEED_M_S`], force-limited.
    pub fn command(&self, world: &mut World, close: bool) {
        let speed = if close {
            CLOSING_SPEED_M_S
        } else {
            -CLOSING_SPEED_M_S
        };
        for (j, f) in self.joints.iter().zip(&self.fingers) {
            if let Some(joint) = world.physics.impulse_joints.get_mut(*j, true) {
                joint
                    .data
                    .set_motor_velocity(JointAxis::LinX, speed, MOTOR_GAIN_N_S_M)
                    .set_motor_max_force(JointAxis::LinX, GRIP_FORCE_N);
            }
            // Editing a motor does not wake its island.
            world.physics.wake_up(*f, true);
        }
    }

    /// Moves the palm to `palm` over the next step (kinematic: no force limit, the controller
    /// watches contacts itself).
    pub fn move_palm(&self, world: &mut World, palm: &Isometry3<f64>) {
        world.physics.bodies[self.palm].set_next_kinematic_position(to_pose(palm));
    }

    /// The current opening between the fingers' inner faces, m.
    pub fn width(&self, world: &World) -> f64 {
        let a = world.pose(self.fingers[0]).translation.vector;
        let b = world.pose(self.fingers[1]).translation.vector;
        (a - b).norm() - FINGER_THICKNESS_M
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 4 x 4 x 6 cm box of 0.2 kg on the table.
    fn boxed(world: &mut World) -> RigidBodyHandle {
        let (hx, hy, hz) = (0.02, 0.02, 0.03);
        let mut pts = Vec::new();
        for sx in [-1.0, 1.0] {
            for sy in [-1.0, 1.0] {
                for sz in [-1.0, 1.0] {
                    pts.push(Point3::new(sx * hx, sy * hy, sz * hz));
                }
            }
        }
        let density = 0.2 / (8.0 * hx * hy * hz) as f32;
        world.add_object(
            &[pts],
            &Isometry3::translation(0.0, 0.0, hz + 0.0005),
            density,
            0.5,
        )
    }

    #[test]
    fn a_top_grasp_lifts_a_box_and_holds_it_two_seconds() {
        let mut world = World::new();
        let obj = boxed(&mut world);
        for _ in 0..120 {
            world.step();
        }
        let start = world.pose(obj).translation.vector;
        // Approach straight down (x = -z of the base), closing along the base y, fingertips' centre
        // at the box's centre height.
        let rot = UnitQuaternion::from_basis_unchecked(&[
            Vector3::new(0.0, 0.0, -1.0),
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
        ]);
        let at = |z: f64| Isometry3::from_parts(Vector3::new(0.0, 0.0, z).into(), rot);
        let grasp_z = start.z + FINGER_LENGTH_M;
        let gripper = Gripper::add(&mut world, &at(grasp_z), MAX_WIDTH_M);
        gripper.command(&mut world, true);
        for _ in 0..240 {
            world.step();
        }
        let width = gripper.width(&world);
        assert!(
            (width - 0.04).abs() < 0.004,
            "closed on the 4 cm box: {width}"
        );
        // Lift 20 cm in 1 s, hold 2 s.
        let steps = 240;
        for i in 1..=steps {
            gripper.move_palm(&mut world, &at(grasp_z + 0.2 * i as f64 / steps as f64));
            world.step();
        }
        let lifted = world.pose(obj).translation.vector;
        for _ in 0..480 {
            world.step();
        }
        let held = world.pose(obj).translation.vector;
        assert!(lifted.z - start.z > 0.19, "lifted {}", lifted.z - start.z);
        assert!(
            (held - lifted).norm() < 0.002,
            "slipped {} m in 2 s",
            (held - lifted).norm()
        );
    }
}
