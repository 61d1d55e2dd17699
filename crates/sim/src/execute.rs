//! One grasp attempt, the reference environment's primitive: the arm's inverse kinematics must
//! reach the pre-grasp, grasp and lift poses without its links touching the scene; the open gripper
//! and the arm's links appear at the pre-grasp pose 20 cm back along the approach and move at
//! 0.1 m/s to the grasp, the arm solved at every step (aborted when the contact force on gripper and
//! links passes 300 N or the fingertips come within 5 mm of the table), closes, lifts 20 cm and holds
//! 2 s. The grasped object is the one lifted highest. Frames: the robot base; grasps in GraspNet's
//! convention (x approach, y closing; the fingertips `depth` ahead of the grasp point).

use mmgrasp_geometry::{Grasp, Isometry3, Matrix3, Vector3};
use nalgebra::{Rotation3, Translation3, UnitQuaternion};
use rapier3d::prelude::*;

use crate::arm::Arm;
use crate::gripper::{Gripper, World, DT_S, FINGER_LENGTH_M};
use crate::reach::Reach;
use crate::scene::SimObject;
use crate::ur5::{self, IkError, Joints};

/// Pre-grasp distance back along the approach, m.
///
/// A grasp whose open fingers would start or end within [`MIN_FINGERTIP_HEIGHT_M`] of the table is
/// rejected when planned (like an unreachable one); the approach's own check guards the path.
pub const PRE_GRASP_M: f64 = 0.2;
/// Approach step, m, and physics steps per approach step (0.1 m/s: at 0.6 m/s the kinematic palm
/// hit objects hard enough to abort twice as many approaches).
pub const APPROACH_STEP_M: f64 = 0.01;
const STEPS_PER_APPROACH_STEP: usize = 24;
/// The gripper opens this much wider than the grasp's width before the approach, m.
pub const OPENING_MARGIN_M: f64 = 0.02;
/// The approach aborts above this contact force on the gripper, N.
pub const MAX_CONTACT_FORCE_N: f64 = 300.0;
/// ... or when a fingertip comes this close to the table, m.
pub const MIN_FINGERTIP_HEIGHT_M: f64 = 0.005;
/// Closing time, s; lift height, m, and time, s; hold time, s.
pub const CLOSE_S: f64 = 1.0;
pub const LIFT_M: f64 = 0.2;
pub const LIFT_S: f64 = 1.0;
pub const HOLD_S: f64 = 2.0;
/// An object counts as lifted when it ends this much above where it started, m.
pub const LIFTED_M: f64 = 0.1;
/// The flange sits this far behind the palm along the approach (the gripper's body), m.
pub const TCP_OFFSET_M: f64 = 0.1;
/// Where the arm waits between attempts (joint angles, rad): above the workspace, out of view.
pub const HOME: Joints = [0.0, -1.9, 1.9, -1.57, -1.57, 0.0];

/// Why the arm cannot make a grasp (it is skipped; no action is spent).
#[derive(Debug, Clone, PartialEq, thiserror::Error, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Unreachable {
    /// The straight path's ends put a fingertip within [`MIN_FINGERTIP_HEIGHT_M`] of the table.
    #[error("the fingertips would end within {:.0} mm of the table", MIN_FINGERTIP_HEIGHT_M * 1e3)]
    FingertipsAtTable,
    /// No inverse kinematics solution for a pose of the primitive.
    #[error("no arm solution: {0}")]
    NoArmSolution(IkError),
    /// The arm's links would touch the scene at a pose of the primitive.
    #[error("the arm would touch the scene at the {pose} pose")]
    ArmTouchesScene {
        /// `pre-grasp`, `grasp` or `lift`.
        pose: String,
    },
}

/// Why an approach stopped before the gripper closed (an action is spent).
#[derive(Debug, Clone, PartialEq, thiserror::Error, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Abort {
    /// A fingertip came within [`MIN_FINGERTIP_HEIGHT_M`] of the table on the way.
    #[error("the fingertips would come within {:.0} mm of the table", MIN_FINGERTIP_HEIGHT_M * 1e3)]
    NearTable,
    /// The arm's inverse kinematics lost the palm's straight line.
    #[error("the arm cannot follow the approach: {0}")]
    ArmCannotFollow(IkError),
    /// The contact force on gripper and arm passed [`MAX_CONTACT_FORCE_N`].
    #[error("contact force {newtons:.0} N on the approach")]
    ContactForce {
        /// The force, N.
        newtons: f64,
    },
}

/// How an attempt ended.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Attempt {
    /// The arm cannot reach a pose of the primitive.
    Unreachable { reason: Unreachable },
    /// The approach stopped on a collision.
    Aborted { reason: Abort },
    /// Nothing came up with the gripper.
    Missed,
    /// An object (index into the trial's objects) came up; `held` when still held after the hold.
    Lifted { object: usize, held: bool },
}

impl Attempt {
    /// The kind of ending, for tallies (`"aborted: contact force"`, …).
    pub fn kind(&self) -> &'static str {
        match self {
            Self::Lifted { held: true, .. } => "lifted and held",
            Self::Lifted { held: false, .. } => "lifted, dropped in the hold",
            Self::Missed => "missed",
            Self::Aborted { reason } => match reason {
                Abort::NearTable => "aborted: near the table",
                Abort::ArmCannotFollow(_) => "aborted: arm cannot follow",
                Abort::ContactForce { .. } => "aborted: contact force",
            },
            Self::Unreachable { reason } => match reason {
                Unreachable::FingertipsAtTable => "unreachable: fingertips at the table",
                Unreachable::NoArmSolution(_) => "unreachable: no arm solution",
                Unreachable::ArmTouchesScene { .. } => "unreachable: arm touches the scene",
            },
        }
    }
}

/// The palm pose (gripper frame → base) that puts the fingertips `depth` ahead of the grasp point.
pub fn palm_pose(g: &Grasp) -> Isometry3<f64> {
    let r = Rotation3::from_matrix_unchecked(orthonormal(&g.rotation));
    let approach = r * Vector3::x();
    let origin = g.translation.coords + approach * (g.depth - FINGER_LENGTH_M);
    Isometry3::from_parts(
        Translation3::from(origin),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

fn orthonormal(m: &Matrix3<f64>) -> Matrix3<f64> {
    let svd = m.svd(true, true);
    let (u, v) = (svd.u.expect("u"), svd.v_t.expect("v"));
    u * v
}

/// The flange pose for a palm pose: flange z along the approach, `TCP_OFFSET_M` behind the palm.
pub fn flange_for(palm: &Isometry3<f64>) -> nalgebra::Matrix4<f64> {
    let r = palm.rotation.to_rotation_matrix();
    let (x, y) = (r * Vector3::x(), r * Vector3::y());
    let z_f = x;
    let x_f = y;
    let y_f = z_f.cross(&x_f);
    let p = palm.translation.vector - x * TCP_OFFSET_M;
    let mut t = nalgebra::Matrix4::identity();
    for (c, axis) in [x_f, y_f, z_f].iter().enumerate() {
        for r in 0..3 {
            t[(r, c)] = axis[r];
        }
    }
    t[(0, 3)] = p.x;
    t[(1, 3)] = p.y;
    t[(2, 3)] = p.z;
    t
}

/// Joint solutions for each palm pose in turn, each nearest the previous (from `start`).
pub fn plan(palms: &[Isometry3<f64>], start: &Joints) -> Result<Vec<Joints>, IkError> {
    let mut q = *start;
    let mut out = Vec::with_capacity(palms.len());
    for p in palms {
        q = ur5::inverse_nearest(&flange_for(p), &q)?;
        out.push(q);
    }
    Ok(out)
}

fn contact_force(world: &World, gripper: &Gripper) -> f64 {
    let w = &world.physics;
    let mut total = 0.0;
    for body in std::iter::once(gripper.palm).chain(gripper.fingers) {
        for &c in w.bodies[body].colliders() {
            for pair in w.narrow_phase.contact_pairs_with(c) {
                total += f64::from(pair.total_impulse_magnitude()) / DT_S;
            }
        }
    }
    total
}

/// Whether the gripper, opened for `grasp`, would overlap a collider of the world anywhere on its
/// straight approach from the pre-grasp pose (checked every [`APPROACH_STEP_M`]): fingers and palm
/// against the physics' convex parts (which fill what the true shapes leave open: a finger inside a
/// mug's rim is inside its convex hull). Ground truth, for the oracle.
pub fn gripper_overlaps(world: &World, grasp: &Grasp) -> bool {
    sweep_hits(world, grasp, 0.0, QueryFilter::default())
}

/// Whether the gripper's approach for `grasp`, its fingers and palm grown by `margin_m` on every
/// side, comes that close to an object other than `target` (the table is not counted): such an
/// approach brushes a neighbour and may push it. Ground truth, for the oracle.
pub fn gripper_crowds(
    world: &World,
    grasp: &Grasp,
    target: RigidBodyHandle,
    margin_m: f64,
) -> bool {
    let filter = QueryFilter::default()
        .exclude_rigid_body(target)
        .exclude_collider(world.table);
    sweep_hits(world, grasp, margin_m, filter)
}

/// The approach sweep of [`gripper_overlaps`] with shapes grown by `margin_m` and a query filter.
fn sweep_hits(world: &World, grasp: &Grasp, margin_m: f64, filter: QueryFilter) -> bool {
    use crate::gripper::{to_pose, FINGER_HEIGHT_M, FINGER_THICKNESS_M, MAX_WIDTH_M};
    let palm = palm_pose(grasp);
    let approach = palm.rotation * Vector3::x();
    let half_y = (opening(grasp) + FINGER_THICKNESS_M) / 2.0;
    let grown = |h: f64| (h + margin_m) as f32;
    let finger = Cuboid::new(Vector::new(
        grown(FINGER_LENGTH_M / 2.0),
        grown(FINGER_THICKNESS_M / 2.0),
        grown(FINGER_HEIGHT_M / 2.0),
    ));
    let (palm_half, palm_offset) = crate::gripper::palm_box();
    let palm_shape = Cuboid::new(Vector::new(
        grown(palm_half.x),
        grown(palm_half.y),
        grown(palm_half.z),
    ));
    debug_assert!(palm_half.y >= MAX_WIDTH_M / 2.0);
    let hits = |at: &Isometry3<f64>, shape: &Cuboid| {
        world
            .physics
            .intersect_shape(to_pose(at), shape, filter)
            .next()
            .is_some()
    };
    let n = (PRE_GRASP_M / APPROACH_STEP_M).round() as usize;
    (0..=n).any(|k| {
        let back = Translation3::from(-approach * (k as f64 * APPROACH_STEP_M));
        let p = back * palm;
        hits(&(p * Translation3::from(palm_offset)), &palm_shape)
            || [-half_y, half_y].iter().any(|&y| {
                hits(
                    &(p * Translation3::new(FINGER_LENGTH_M / 2.0, y, 0.0)),
                    &finger,
                )
            })
    })
}

/// How wide the gripper opens for a grasp, m.
pub fn opening(g: &Grasp) -> f64 {
    (g.width + OPENING_MARGIN_M).min(crate::gripper::MAX_WIDTH_M)
}

/// The lowest point of the fingers opened to `opening` (base frame z) with the palm at `palm`.
fn fingertip_height(palm: &Isometry3<f64>, opening: f64) -> f64 {
    use crate::gripper::{FINGER_HEIGHT_M, FINGER_THICKNESS_M};
    let r = palm.rotation;
    let half_y = (opening + FINGER_THICKNESS_M) / 2.0;
    let mut lowest = f64::INFINITY;
    for x in [0.0, FINGER_LENGTH_M] {
        for y in [
            -half_y - FINGER_THICKNESS_M / 2.0,
            half_y + FINGER_THICKNESS_M / 2.0,
        ] {
            for z in [-FINGER_HEIGHT_M / 2.0, FINGER_HEIGHT_M / 2.0] {
                lowest = lowest.min((palm.translation.vector + r * Vector3::new(x, y, z)).z);
            }
        }
    }
    lowest
}

/// The point a fraction `t` along the straight line from `a` to `b`, with `b`'s orientation (the
/// primitive's moves keep the gripper's orientation).
fn along(a: &Isometry3<f64>, b: &Isometry3<f64>, t: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(a.translation.vector * (1.0 - t) + b.translation.vector * t),
        b.rotation,
    )
}

/// `n` physics steps, the reach updated after each.
fn steps(world: &mut World, n: usize, objects: &[SimObject], reach: &mut Reach) {
    for _ in 0..n {
        world.step();
        reach.update(world, objects);
    }
}

fn removes_gripper(world: &mut World, gripper: Gripper, links: Arm) {
    for b in std::iter::once(gripper.palm).chain(gripper.fingers) {
        world.physics.remove_body_with_colliders(b, true);
    }
    links.remove(world);
}

/// The planned primitive of a grasp: palm poses (pre-grasp, grasp, lift) and the arm's joints at
/// each.
#[derive(Debug, Clone)]
pub struct PlannedGrasp {
    pub pre: Isometry3<f64>,
    pub palm: Isometry3<f64>,
    pub lift: Isometry3<f64>,
    pub joints: Vec<Joints>,
}

/// Plans a grasp from the arm's joints `arm`: the fingertips stay above the table's margin, the
/// inverse kinematics reaches all three poses and the arm's links touch nothing there. `Err` says
/// why not.
pub fn plan_grasp(world: &World, grasp: &Grasp, arm: &Joints) -> Result<PlannedGrasp, Unreachable> {
    let palm = palm_pose(grasp);
    let approach = palm.rotation * Vector3::x();
    let pre = Isometry3::from_parts(
        Translation3::from(palm.translation.vector - approach * PRE_GRASP_M),
        palm.rotation,
    );
    let lift = Isometry3::from_parts(
        Translation3::from(palm.translation.vector + Vector3::z() * LIFT_M),
        palm.rotation,
    );
    // The path is a straight line: its ends bound the fingertips' height.
    let lowest =
        fingertip_height(&palm, opening(grasp)).min(fingertip_height(&pre, opening(grasp)));
    if lowest < MIN_FINGERTIP_HEIGHT_M {
        return Err(Unreachable::FingertipsAtTable);
    }
    let joints = plan(&[pre, palm, lift], arm).map_err(Unreachable::NoArmSolution)?;
    for (q, pose) in joints.iter().zip(["pre-grasp", "grasp", "lift"]) {
        if crate::arm::overlaps(world, q) {
            return Err(Unreachable::ArmTouchesScene { pose: pose.into() });
        }
    }
    Ok(PlannedGrasp {
        pre,
        palm,
        lift,
        joints,
    })
}

/// One attempt's ending and the objects its contacts reached.
#[derive(Debug, Clone, PartialEq)]
pub struct Executed {
    pub attempt: Attempt,
    pub reach: Reach,
}

/// Runs one grasp attempt on `objects` from the arm's configuration `arm` (updated to the lift
/// pose's joints when reached).
pub fn attempt(
    world: &mut World,
    objects: &[SimObject],
    grasp: &Grasp,
    arm: &mut Joints,
) -> Executed {
    match plan_grasp(world, grasp, arm) {
        Ok(plan) => attempt_planned(world, objects, grasp, plan, arm),
        Err(reason) => Executed {
            attempt: Attempt::Unreachable { reason },
            reach: Reach::new(objects.len()),
        },
    }
}

/// [`attempt`] of a grasp already planned from `arm` ([`plan_grasp`]), for a caller that planned
/// it to choose it (the oracle's look-ahead).
pub fn attempt_planned(
    world: &mut World,
    objects: &[SimObject],
    grasp: &Grasp,
    plan: PlannedGrasp,
    arm: &mut Joints,
) -> Executed {
    let mut reach = Reach::new(objects.len());
    let attempt = run_attempt(world, objects, grasp, plan, arm, &mut reach);
    Executed { attempt, reach }
}

fn run_attempt(
    world: &mut World,
    objects: &[SimObject],
    grasp: &Grasp,
    plan: PlannedGrasp,
    arm: &mut Joints,
    reach: &mut Reach,
) -> Attempt {
    let PlannedGrasp {
        pre,
        palm,
        lift,
        joints,
    } = plan;
    let approach = palm.rotation * Vector3::x();
    let start: Vec<Vector3<f64>> = objects
        .iter()
        .map(|o| world.pose(o.body).translation.vector)
        .collect();
    let gripper = Gripper::add(world, &pre, opening(grasp));
    let links = Arm::add(world, &joints[0]);
    reach.set_robot(
        [gripper.palm]
            .into_iter()
            .chain(gripper.fingers)
            .chain(links.bodies().iter().copied()),
    );
    let mut q = joints[0];
    let n = (PRE_GRASP_M / APPROACH_STEP_M).round() as usize;
    for i in 1..=n {
        let p = along(&pre, &palm, i as f64 / n as f64);
        if fingertip_height(&p, opening(grasp)) < MIN_FINGERTIP_HEIGHT_M {
            removes_gripper(world, gripper, links);
            return Attempt::Aborted {
                reason: Abort::NearTable,
            };
        }
        // The kinematic palm moves one approach step over several physics steps; the force is
        // watched at every one (checked per approach step, an object squeezed against the table
        // was pushed through it between two checks).
        for k in 1..=STEPS_PER_APPROACH_STEP {
            let t = (i - 1) as f64 + k as f64 / STEPS_PER_APPROACH_STEP as f64;
            let p = along(&pre, &palm, t / n as f64);
            gripper.move_palm(world, &p);
            // The arm follows the palm's straight line (inverse kinematics each step).
            match ur5::inverse_nearest(&flange_for(&p), &q) {
                Ok(next) => q = next,
                Err(e) => {
                    removes_gripper(world, gripper, links);
                    return Attempt::Aborted {
                        reason: Abort::ArmCannotFollow(e),
                    };
                }
            }
            links.move_to(world, &q);
            world.step();
            reach.update(world, objects);
            let f = contact_force(world, &gripper) + links.contact_force(world);
            if f > MAX_CONTACT_FORCE_N {
                removes_gripper(world, gripper, links);
                return Attempt::Aborted {
                    reason: Abort::ContactForce { newtons: f },
                };
            }
        }
    }
    debug_moved(world, objects, &start, "approach");
    gripper.command(world, true);
    steps(world, (CLOSE_S / DT_S).round() as usize, objects, reach);
    debug_moved(world, objects, &start, "closing");
    if std::env::var("MMGRASP_SIM_DEBUG").is_ok() {
        let touching: Vec<usize> = gripper
            .fingers
            .iter()
            .map(|f| {
                world.physics.bodies[*f]
                    .colliders()
                    .iter()
                    .flat_map(|c| world.physics.narrow_phase.contact_pairs_with(*c))
                    .filter(|p| p.has_any_active_contact())
                    .count()
            })
            .collect();
        eprintln!(
            "grasp at {:?} approach {:?} width {:.3} depth {:.3}: closed to {:.3}, finger contacts {touching:?}",
            grasp.translation.coords.as_slice(),
            approach.as_slice(),
            grasp.width,
            grasp.depth,
            gripper.width(world)
        );
    }
    let lift_steps = (LIFT_S / DT_S).round() as usize;
    for i in 1..=lift_steps {
        let p = along(&palm, &lift, i as f64 / lift_steps as f64);
        gripper.move_palm(world, &p);
        if let Ok(next) = ur5::inverse_nearest(&flange_for(&p), &q) {
            q = next;
            links.move_to(world, &q);
        }
        world.step();
        reach.update(world, objects);
    }
    debug_moved(world, objects, &start, "lift");
    *arm = joints[2];
    let rise = |world: &World| -> Vec<f64> {
        objects
            .iter()
            .zip(&start)
            .map(|(o, s)| world.pose(o.body).translation.vector.z - s.z)
            .collect()
    };
    let highest = |r: &[f64]| {
        r.iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .filter(|(_, &h)| h > LIFTED_M)
            .map(|(i, _)| i)
    };
    let Some(object) = highest(&rise(world)) else {
        if std::env::var("MMGRASP_SIM_DEBUG").is_ok() {
            let r = rise(world);
            eprintln!(
                "missed: best rise {:.3} m, width after lift {:.3}",
                r.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
                gripper.width(world)
            );
        }
        removes_gripper(world, gripper, links);
        return Attempt::Missed;
    };
    steps(world, (HOLD_S / DT_S).round() as usize, objects, reach);
    debug_moved(world, objects, &start, "hold");
    let held = rise(world)[object] > LIFTED_M;
    removes_gripper(world, gripper, links);
    Attempt::Lifted { object, held }
}

/// Debug output names the objects that moved more than this, m.
const DEBUG_MOVED_M: f64 = 0.002;

/// With `MMGRASP_SIM_DEBUG` set: which objects have moved more than [`DEBUG_MOVED_M`] since `start`
/// by the end of `phase`, and what they touch (tells the approach's knocks from the lift's, and
/// an object rocking on its own from one pushed).
fn debug_moved(world: &World, objects: &[SimObject], start: &[Vector3<f64>], phase: &str) {
    if std::env::var("MMGRASP_SIM_DEBUG").is_err() {
        return;
    }
    for (o, s) in objects.iter().zip(start) {
        let d = world.pose(o.body).translation.vector - s;
        if d.norm() > DEBUG_MOVED_M {
            let name = |c: ColliderHandle| {
                let body = world.body_of(c);
                if c == world.table {
                    "table".to_owned()
                } else if let Some(x) = objects.iter().find(|x| Some(x.body) == body) {
                    format!("{:?} {}", x.info.category, x.info.id)
                } else {
                    "gripper or arm".to_owned()
                }
            };
            let touching: Vec<String> = world.touching(o.body).into_iter().map(name).collect();
            eprintln!(
                "  after {phase}: {:?} {} moved {:.3} m, touching {touching:?}",
                o.info.category,
                o.info.id,
                d.norm()
            );
        }
    }
}

/// Largest displacement (m) of the `counted` objects (by index) between two snapshots.
pub fn largest_displacement(
    before: &[Vector3<f64>],
    after: &[Vector3<f64>],
    counted: impl Fn(usize) -> bool,
) -> f64 {
    before
        .iter()
        .zip(after)
        .enumerate()
        .filter(|(i, _)| counted(*i))
        .map(|(_, (a, b))| (a - b).norm())
        .fold(0.0, f64::max)
}

/// Removes an object (grasped by mistake) from the world.
pub fn remove_object(world: &mut World, object: &SimObject) {
    world.physics.remove_body_with_colliders(object.body, true);
}

/// The bodies' current positions.
pub fn positions(world: &World, objects: &[SimObject]) -> Vec<Vector3<f64>> {
    objects
        .iter()
        .map(|o| world.pose(o.body).translation.vector)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_arm_reaches_a_top_grasp_over_the_workspace_and_not_beyond() {
        // Straight down over the workspace centre, closing along y.
        let rot = Matrix3::from_columns(&[-Vector3::z(), Vector3::y(), Vector3::x()]);
        let g = Grasp::new(rot, nalgebra::Point3::new(0.5, 0.0, 0.05), 0.05, 0.02);
        let palm = palm_pose(&g);
        assert!((palm.translation.vector.z - (0.05 + FINGER_LENGTH_M - 0.02)).abs() < 1e-9);
        let pre = Isometry3::from_parts(
            Translation3::from(palm.translation.vector + Vector3::z() * PRE_GRASP_M),
            palm.rotation,
        );
        let q = plan(&[pre, palm], &HOME).expect("reachable");
        let t = ur5::forward(&q[1]);
        assert!((t - flange_for(&palm)).abs().max() < 1e-8);
        let far = Grasp::new(rot, nalgebra::Point3::new(1.5, 0.0, 0.05), 0.05, 0.02);
        assert!(plan(&[palm_pose(&far)], &HOME).is_err());
    }

    #[test]
    fn the_pipelines_table_clearance_is_the_planners_fingertip_check() {
        use mmgrasp_geometry::table_clearance::{self, TableClearance};
        use mmgrasp_geometry::workspace::Plane;
        // What the semantic pipeline drops or deepens must be what planning rejects: the same
        // gripper, opening and margin, the table top (z = 0) as its plane.
        assert_eq!(table_clearance::OPENING_MARGIN_M, OPENING_MARGIN_M);
        assert_eq!(table_clearance::MIN_HEIGHT_M, MIN_FINGERTIP_HEIGHT_M);
        assert_eq!(table_clearance::FINGER_LENGTH_M, FINGER_LENGTH_M);
        let c = TableClearance::new(Plane {
            normal: nalgebra::Unit::new_normalize(Vector3::z()),
            offset: 0.0,
        });
        assert_eq!(c.max_opening_m, crate::gripper::MAX_WIDTH_M);
        assert_eq!(c.finger_thickness_m, crate::gripper::FINGER_THICKNESS_M);
        assert_eq!(c.finger_height_m, crate::gripper::FINGER_HEIGHT_M);
        for i in 0..50_u32 {
            let t = f64::from(i);
            let axis = Vector3::new((t * 0.7).sin(), (t * 1.3).cos(), -(t * 0.4).sin().abs());
            let rot = Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), t * 0.9);
            let g = Grasp::new(
                *rot.matrix(),
                nalgebra::Point3::new(0.5, 0.0, 0.01 + 0.002 * t),
                0.002 * t,
                [0.01, 0.02, 0.03, 0.04][i as usize % 4],
            );
            let planner = fingertip_height(&palm_pose(&g), opening(&g));
            assert!((c.lowest_height(&g) - planner).abs() < 1e-9, "grasp {i}");
        }
    }

    #[test]
    fn endings_are_typed_and_tallied_apart() {
        let out_of_reach = IkError::OutOfReach {
            distance: 1.2,
            min: 0.1,
            max: 0.9,
        };
        let all = [
            Attempt::Aborted {
                reason: Abort::NearTable,
            },
            Attempt::Aborted {
                reason: Abort::ArmCannotFollow(out_of_reach.clone()),
            },
            Attempt::Aborted {
                reason: Abort::ContactForce { newtons: 312.0 },
            },
            Attempt::Unreachable {
                reason: Unreachable::NoArmSolution(out_of_reach),
            },
            Attempt::Missed,
        ];
        let kinds: std::collections::BTreeSet<&str> = all.iter().map(Attempt::kind).collect();
        assert_eq!(kinds.len(), all.len(), "{kinds:?}");
        for a in &all {
            let json = serde_json::to_string(a).unwrap();
            assert_eq!(
                &serde_json::from_str::<Attempt>(&json).unwrap(),
                a,
                "{json}"
            );
        }
        assert!(Abort::ContactForce { newtons: 312.0 }
            .to_string()
            .contains("312 N"));
    }
}
