//! The physics speed benchmark beside PyBullet: one scene — the table, 10 library objects standing
//! on a grid (their convex physics pieces), the two-finger gripper over the first one (a box) —
//! stepped at 240 Hz through a fixed grasp: open, close, lift, hold. [`SpeedScene`] is written as
//! JSON so `scripts/reference/pybullet_speed.py` builds the same bodies, poses, masses, frictions
//! and schedule in PyBullet 3.2.7 (DIRECT), and `mmgrasp bench --physics` prints both rates.
//!
//! The objects start where they came to rest in rapier (a settling second before the export), so
//! both engines start from the same resting poses.

use std::time::Instant;

use mmgrasp_geometry::{Isometry3, Matrix3, Point3, Rotation3, UnitQuaternion, Vector3};
use mmgrasp_synth::objects::{Category, ObjectLibrary};
use rapier3d::prelude::{ColliderBuilder, Vector};
use serde::{Deserialize, Serialize};

use crate::gripper::{
    Gripper, World, DT_S, FINGER_HEIGHT_M, FINGER_LENGTH_M, FINGER_MASS_KG, FINGER_THICKNESS_M,
    GRIP_FORCE_N, MAX_WIDTH_M, PAD_FRICTION, TABLE_CENTRE_X_M, TABLE_FRICTION, TABLE_HALF_M,
};
use crate::scene::OBJECT_FRICTION;

/// Objects in the scene (the performance anchor's count).
pub const OBJECTS: usize = 10;
/// Grid spacing of the objects, m.
pub const GRID_M: f64 = 0.13;
/// Settling before the export, s.
pub const SETTLE_S: f64 = 1.0;
/// The schedule, in steps of 1/240 s: open, closing, lifting, holding.
pub const OPEN_STEPS: usize = 120;
pub const CLOSE_STEPS: usize = 240;
pub const LIFT_STEPS: usize = 240;
pub const HOLD_STEPS: usize = 480;
/// Lift height, m.
pub const LIFT_M: f64 = 0.1;
/// How deep below the box's top the fingertips reach, m.
pub const GRIP_DEPTH_M: f64 = 0.03;
/// The grip holds when the box ends at least this much higher than it started, m.
pub const HELD_RISE_M: f64 = 0.08;

/// One object: convex parts (hull vertices in the object frame, m, and their triangles, for the
/// peer's renderer) and the mass of each, pose, friction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpeedObject {
    pub name: String,
    /// Library id (for the renderer).
    pub id: u32,
    pub parts: Vec<Vec<[f64; 3]>>,
    pub part_triangles: Vec<Vec<[u32; 3]>>,
    pub part_masses_kg: Vec<f64>,
    pub position_m: [f64; 3],
    pub quaternion_xyzw: [f64; 4],
    pub friction: f64,
}

/// Everything both engines build.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpeedScene {
    pub dt_s: f64,
    pub gravity_m_s2: f64,
    /// Table: half extents and centre, m; friction.
    pub table_half_m: [f64; 3],
    pub table_centre_m: [f64; 3],
    pub table_friction: f64,
    pub objects: Vec<SpeedObject>,
    /// Gripper: palm pose (gripper frame → base: x approach, y closing), finger box size, mass,
    /// friction, the opening, the motors' speed and force limit.
    pub palm_position_m: [f64; 3],
    pub palm_quaternion_xyzw: [f64; 4],
    pub palm_half_m: [f64; 3],
    pub palm_offset_m: [f64; 3],
    pub finger_size_m: [f64; 3],
    pub finger_mass_kg: f64,
    pub finger_friction: f64,
    pub opening_m: f64,
    pub closing_speed_m_s: f64,
    pub grip_force_n: f64,
    /// Steps of each phase and the lift height, m.
    pub schedule: [usize; 4],
    pub lift_m: f64,
    /// The box (object 0) must rise this much for the grip to hold, m.
    pub held_rise_m: f64,
    /// The front camera the render times are taken with.
    pub camera: SpeedCamera,
}

/// A pinhole camera: position, a point it looks at and its up vector (base frame, m), vertical
/// field of view, image size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpeedCamera {
    pub eye_m: [f64; 3],
    pub target_m: [f64; 3],
    pub up: [f64; 3],
    pub fov_y_deg: f64,
    pub width: u32,
    pub height: u32,
}

/// A convex hull: vertices (m) and triangles.
type Hull = (Vec<[f64; 3]>, Vec<[u32; 3]>);

/// Why the scene could not be built.
#[derive(Debug, thiserror::Error)]
pub enum SpeedError {
    #[error("no box of the library fits the gripper's opening")]
    NoBox,
    #[error(transparent)]
    Data(#[from] mmgrasp_data::DataError),
}

/// What one engine measured.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SpeedResult {
    pub steps: usize,
    pub seconds: f64,
    pub steps_per_s: f64,
    /// The box's rise, m, and whether the grip held.
    pub rise_m: f64,
    pub held: bool,
}

/// Points as rapier's single-precision vectors.
fn rapier_points(points: impl IntoIterator<Item = [f64; 3]>) -> Vec<Vector> {
    points
        .into_iter()
        .map(|q| Vector::new(q[0] as f32, q[1] as f32, q[2] as f32))
        .collect()
}

/// The mass of a convex hull of `points` at `density` (kg/m³; 0 for a degenerate hull).
fn hull_mass(points: impl IntoIterator<Item = [f64; 3]>, density: f32) -> f64 {
    ColliderBuilder::convex_hull(&rapier_points(points))
        .map_or(0.0, |c| f64::from(c.density(density).build().mass()))
}

fn xyzw(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.i, q.j, q.k, q.w]
}

/// The scene: the first box of the library that fits the gripper, then objects of other
/// categories, on a grid over the workspace, settled in rapier for [`SETTLE_S`].
pub fn speed_scene(library: &ObjectLibrary) -> Result<SpeedScene, SpeedError> {
    let fits = |o: &&mmgrasp_synth::objects::ObjectInfo| -> bool {
        o.object().is_ok_and(|ob| {
            let (lo, hi) = ob.bounds();
            hi.y - lo.y < MAX_WIDTH_M - 0.03 && hi.z - lo.z > GRIP_DEPTH_M + 0.01
        })
    };
    let target = library
        .objects
        .iter()
        .filter(|o| o.category == Category::Box)
        .find(fits)
        .ok_or(SpeedError::NoBox)?;
    let mut chosen = vec![target];
    for o in &library.objects {
        if chosen.len() == OBJECTS {
            break;
        }
        if chosen.iter().all(|c| c.category != o.category) {
            chosen.push(o);
        }
    }
    let mut world = World::new();
    let mut bodies = Vec::new();
    let mut parts_of = Vec::new();
    for (i, o) in chosen.iter().enumerate() {
        let object = o.object()?;
        let (lo, _) = object.bounds();
        let (row, col) = ((i / 5) as f64, (i % 5) as f64);
        let at = Vector3::new(
            f64::from(TABLE_CENTRE_X_M) - 0.5 * GRID_M + row * GRID_M,
            (col - 2.0) * GRID_M,
            -lo.z + 0.002,
        );
        let parts = crate::shapes::physics_pieces(o.id, &object);
        let pose = Isometry3::translation(at.x, at.y, at.z);
        let density = o.category.density() as f32;
        bodies.push(world.add_object(&parts, &pose, density, OBJECT_FRICTION));
        let masses: Vec<f64> = parts
            .iter()
            .map(|p| hull_mass(p.iter().map(|q| [q.x, q.y, q.z]), density))
            .collect();
        parts_of.push((o, parts, masses));
    }
    for _ in 0..(SETTLE_S / DT_S).round() as usize {
        world.step();
    }
    let objects: Vec<SpeedObject> = parts_of
        .iter()
        .zip(&bodies)
        .map(|((o, parts, masses), &b)| {
            let pose = world.pose(b);
            let hulls: Vec<Hull> = parts
                .iter()
                .map(|p| {
                    let pts = rapier_points(p.iter().map(|q| [q.x, q.y, q.z]));
                    let (v, t) = rapier3d::parry::transformation::convex_hull(&pts);
                    let v = v
                        .iter()
                        .map(|q| [f64::from(q.x), f64::from(q.y), f64::from(q.z)])
                        .collect();
                    (v, t)
                })
                .collect();
            SpeedObject {
                name: format!("{:?} {}", o.category, o.id),
                id: o.id,
                parts: hulls.iter().map(|h| h.0.clone()).collect(),
                part_triangles: hulls.into_iter().map(|h| h.1).collect(),
                part_masses_kg: masses.clone(),
                position_m: pose.translation.vector.into(),
                quaternion_xyzw: xyzw(&pose.rotation),
                friction: f64::from(OBJECT_FRICTION),
            }
        })
        .collect();
    // Top-down over the box: approach −z, closing along y; fingertips GRIP_DEPTH_M below its top.
    let box_pose = world.pose(bodies[0]);
    let top = parts_of[0]
        .1
        .iter()
        .flatten()
        .map(|p| (box_pose * p).z)
        .fold(f64::NEG_INFINITY, f64::max);
    let r = Matrix3::from_columns(&[-Vector3::z(), Vector3::y(), Vector3::x()]);
    let palm_q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let c = box_pose.translation.vector;
    let palm = Vector3::new(c.x, c.y, top - GRIP_DEPTH_M + FINGER_LENGTH_M);
    let (half, offset) = crate::gripper::palm_box();
    Ok(SpeedScene {
        dt_s: DT_S,
        gravity_m_s2: 9.8,
        table_half_m: [f64::from(TABLE_HALF_M), f64::from(TABLE_HALF_M), 0.05],
        table_centre_m: [f64::from(TABLE_CENTRE_X_M), 0.0, -0.05],
        table_friction: f64::from(TABLE_FRICTION),
        objects,
        palm_position_m: palm.into(),
        palm_quaternion_xyzw: xyzw(&palm_q),
        palm_half_m: half.into(),
        palm_offset_m: offset.into(),
        finger_size_m: [FINGER_LENGTH_M, FINGER_THICKNESS_M, FINGER_HEIGHT_M],
        finger_mass_kg: f64::from(FINGER_MASS_KG),
        finger_friction: f64::from(PAD_FRICTION),
        opening_m: MAX_WIDTH_M,
        closing_speed_m_s: f64::from(crate::gripper::CLOSING_SPEED_M_S),
        grip_force_n: f64::from(GRIP_FORCE_N),
        schedule: [OPEN_STEPS, CLOSE_STEPS, LIFT_STEPS, HOLD_STEPS],
        lift_m: LIFT_M,
        held_rise_m: HELD_RISE_M,
        camera: front_camera(),
    })
}

fn front_camera() -> SpeedCamera {
    use crate::cameras::{spec_cameras, FOCAL_PX, HEIGHT, WIDTH};
    let cam = &spec_cameras()[0];
    let eye = cam.pose.translation.vector;
    let r = cam.pose.rotation;
    // The camera looks along its z, with its y pointing down in the image.
    SpeedCamera {
        eye_m: eye.into(),
        target_m: (eye + r * Vector3::z()).into(),
        up: (-(r * Vector3::y())).into(),
        fov_y_deg: (2.0 * (f64::from(HEIGHT) / 2.0 / FOCAL_PX).atan()).to_degrees(),
        width: WIDTH,
        height: HEIGHT,
    }
}

/// Milliseconds to render the front camera's RGB-D and label frame of the scene as it starts
/// (mmgrasp's ray-casting renderer, with its sensor noise): the best of `repeats`.
pub fn render_mmgrasp_ms(
    scene: &SpeedScene,
    library: &ObjectLibrary,
    repeats: usize,
) -> Result<f64, SpeedError> {
    use mmgrasp_synth::render::{render_sized, RenderScene};
    use mmgrasp_synth::scene::{Placement, SettledScene};
    let to_render = Isometry3::translation(-f64::from(TABLE_CENTRE_X_M), 0.0, 0.0);
    let settled = SettledScene {
        placements: scene
            .objects
            .iter()
            .map(|o| Placement {
                object_id: o.id,
                pose: to_render * pose(o.position_m, o.quaternion_xyzw),
            })
            .collect(),
        settle_time_s: 0.0,
        settled: true,
    };
    let render_scene = RenderScene::new(&settled, &library.objects)?;
    let cam = &crate::cameras::spec_cameras()[0];
    let m = (to_render * cam.pose).to_homogeneous();
    let size = (crate::cameras::WIDTH, crate::cameras::HEIGHT);
    let mut best = f64::INFINITY;
    for i in 0..repeats.max(1) {
        let t0 = Instant::now();
        let frame = render_sized(
            &render_scene,
            &m,
            &crate::observe::INTRINSICS,
            size,
            i as u64,
        );
        best = best.min(t0.elapsed().as_secs_f64() * 1e3);
        std::hint::black_box(frame);
    }
    Ok(best)
}

fn pose(p: [f64; 3], q: [f64; 4]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Vector3::from(p).into(),
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[3], q[0], q[1], q[2])),
    )
}

/// Builds the scene in a rapier [`World`] and times the schedule's steps (building excluded).
pub fn run_rapier(scene: &SpeedScene) -> SpeedResult {
    let mut world = World::new();
    let bodies: Vec<_> = scene
        .objects
        .iter()
        .map(|o| {
            let parts: Vec<Vec<Point3<f64>>> = o
                .parts
                .iter()
                .map(|p| p.iter().map(|&q| Point3::from(q)).collect())
                .collect();
            let total: f64 = o.part_masses_kg.iter().sum();
            // The density that gives the exported masses back (one density per object).
            let volume: f64 = o
                .parts
                .iter()
                .map(|p| hull_mass(p.iter().copied(), 1.0))
                .sum();
            world.add_object(
                &parts,
                &pose(o.position_m, o.quaternion_xyzw),
                (total / volume.max(1e-12)) as f32,
                o.friction as f32,
            )
        })
        .collect();
    let start_palm = pose(scene.palm_position_m, scene.palm_quaternion_xyzw);
    let gripper = Gripper::add(&mut world, &start_palm, scene.opening_m);
    let z0 = world.pose(bodies[0]).translation.vector.z;
    let [open, close, lift, hold] = scene.schedule;
    let steps = open + close + lift + hold;
    let t0 = Instant::now();
    for i in 0..steps {
        if i == open {
            gripper.command(&mut world, true);
        }
        if (open + close..open + close + lift).contains(&i) {
            let up = scene.lift_m * (i + 1 - open - close) as f64 / lift as f64;
            let palm = Isometry3::translation(0.0, 0.0, up) * start_palm;
            gripper.move_palm(&mut world, &palm);
        }
        world.step();
    }
    let seconds = t0.elapsed().as_secs_f64();
    let rise = world.pose(bodies[0]).translation.vector.z - z0;
    SpeedResult {
        steps,
        seconds,
        steps_per_s: steps as f64 / seconds,
        rise_m: rise,
        held: rise >= scene.held_rise_m,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mmgrasp_synth::objects::LibraryConfig;

    #[test]
    fn the_benchmark_grip_holds_its_box_in_rapier() {
        let lib = ObjectLibrary::generate(&LibraryConfig::quick(), 0);
        let scene = speed_scene(&lib).unwrap();
        assert_eq!(scene.objects.len(), OBJECTS.min(scene.objects.len()));
        assert!(scene.objects.len() >= 8, "{} objects", scene.objects.len());
        let json = serde_json::to_string(&scene).unwrap();
        let back: SpeedScene = serde_json::from_str(&json).unwrap();
        assert_eq!(back, scene);
        let r = run_rapier(&scene);
        assert!(r.held, "{r:?}");
        assert!((r.rise_m - LIFT_M).abs() < 0.02, "{r:?}");
    }
}
