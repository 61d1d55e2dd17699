//! The built-in example: a small tabletop scene of boxes written in the GraspNet layout, with predictions
//! from an analytic top-down box-grasp generator, so that `mmgrasp demo` runs the whole evaluator with
//! nothing downloaded. Every file is a pure function of the seed.

use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use mmgrasp_data::camera::look_at;
use mmgrasp_data::layout::dump_path;
use mmgrasp_data::writer::SceneFiles;
use mmgrasp_data::{Camera, DataError, GraspNetRoot, Intrinsics, ObjectPose, TriMesh};
use mmgrasp_geometry::views::approach_to_rotation;
use mmgrasp_geometry::{Grasp, GraspGroup, Matrix3, Matrix4, OutOfGrid, Point3, Rotation3, Sdf, Vector3};
use rand::{Rng, SeedableRng};

/// Scene id of the example (the first Seen test scene, so it reports under "seen").
pub const EXAMPLE_SCENE: u32 = 100;
/// SDF voxel size of the example objects, m.
const SDF_RESOLUTION_M: f64 = 0.002;
/// SDF grid margin around each box, m.
const SDF_MARGIN_M: f64 = 0.02;
/// SDF noise, m: enough to avoid the official planar zero-crossing quirk.
const SDF_NOISE_M: f64 = 1e-6;
/// Surface samples per model (`nontextured.ply`).
const MODEL_POINTS: usize = 8000;
/// Camera distance to the look-at point, m.
const CAMERA_DISTANCE_M: f64 = 0.6;
/// Camera elevation above the table, degrees.
const CAMERA_ELEVATION_DEG: f64 = 55.0;
/// In-plane grasp angles tried per box.
const GRASP_ANGLES: usize = 12;
/// Gripper opening of the generated grasps, m.
const GRASP_WIDTH_M: f64 = 0.085;
/// Finger insertion of the generated grasps, m.
const GRASP_DEPTH_M: f64 = 0.02;
/// Standard deviation of the position noise of generated grasps, m.
const GRASP_NOISE_M: f64 = 0.004;
/// RealSense-like intrinsics at 1280 x 720.
pub const REALSENSE: Intrinsics = Intrinsics { fx: 631.5, fy: 631.2, cx: 638.4, cy: 366.5 };

/// One box of the example: half extents and placement on the table.
#[derive(Debug, Clone, Copy)]
struct ExampleBox {
    half: Vector3<f64>,
    xy: [f64; 2],
    yaw_deg: f64,
}

const BOXES: [ExampleBox; 3] = [
    ExampleBox { half: Vector3::new(0.03, 0.02, 0.05), xy: [-0.10, 0.05], yaw_deg: 0.0 },
    ExampleBox { half: Vector3::new(0.025, 0.025, 0.025), xy: [0.05, -0.08], yaw_deg: 30.0 },
    ExampleBox { half: Vector3::new(0.06, 0.015, 0.02), xy: [0.10, 0.10], yaw_deg: -50.0 },
];

impl ExampleBox {
    /// Object → table pose.
    fn pose(&self) -> Matrix4<f64> {
        let r = Rotation3::from_axis_angle(&Vector3::z_axis(), self.yaw_deg.to_radians());
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(r.matrix());
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&Vector3::new(self.xy[0], self.xy[1], self.half.z));
        m
    }
}

/// Where the example was written.
#[derive(Debug, Clone)]
pub struct Example {
    /// Dataset root.
    pub root: PathBuf,
    /// Prediction dump.
    pub dump: PathBuf,
    /// Its scene.
    pub scene: u32,
    /// Its camera.
    pub camera: Camera,
    /// Number of frames.
    pub frames: usize,
}

/// Camera f → table pose on a circle around the boxes.
fn camera_pose(frame: usize, frames: usize) -> Matrix4<f64> {
    let az = 2.0 * PI * frame as f64 / frames as f64 + 0.3;
    let el = CAMERA_ELEVATION_DEG.to_radians();
    let target = Point3::new(0.0, 0.0, 0.03);
    let eye = target + CAMERA_DISTANCE_M * Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
    look_at(&eye, &target, &Vector3::z()).expect("elevation below 90° is never degenerate")
}

/// Top-down grasps on each box at several closing angles, in the table frame, scored by how squarely
/// the closing axis meets a pair of faces; position noise drawn from `rng`.
fn table_grasps(rng: &mut impl Rng) -> Vec<Grasp> {
    let down = -Vector3::z();
    let mut out = Vec::new();
    for b in &BOXES {
        let pose = b.pose();
        let r_obj: Matrix3<f64> = pose.fixed_view::<3, 3>(0, 0).into_owned();
        let top = pose.transform_point(&Point3::new(0.0, 0.0, b.half.z));
        for a in 0..GRASP_ANGLES {
            let angle = PI * a as f64 / GRASP_ANGLES as f64;
            let rot = approach_to_rotation(&down, angle);
            // Alignment of the closing axis with the box's x or y face normal.
            let closing_obj = r_obj.transpose() * rot.column(1);
            let squareness = closing_obj.x.abs().max(closing_obj.y.abs());
            let noise = Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), 0.0) * GRASP_NOISE_M;
            let t = top + noise;
            let score = squareness + rng.random_range(0.0..0.05);
            out.push(Grasp::new(rot, t, GRASP_WIDTH_M, GRASP_DEPTH_M).with_score(score));
        }
    }
    out
}

/// Writes the example under `dir` (`dir/dataset`, `dir/dump`) with `frames` camera views.
pub fn write_example(dir: &Path, frames: usize, seed: u64) -> Result<Example, DataError> {
    let root = dir.join("dataset");
    let dump = dir.join("dump");
    let ds = GraspNetRoot::new(&root);
    for (id, b) in BOXES.iter().enumerate() {
        let mesh = TriMesh::cuboid(b.half);
        let points = mesh.sample_surface(MODEL_POINTS, seed ^ id as u64);
        let sdf = Sdf::cuboid(b.half, SDF_RESOLUTION_M, SDF_MARGIN_M, SDF_NOISE_M, seed.wrapping_add(id as u64), OutOfGrid::AllSurface)
            .map_err(|m| DataError::format(ds.model_dir(id as u32), m))?;
        ds.write_model(id as u32, &mesh, Some(&points), &sdf)?;
    }
    let table_from_cam: Vec<Matrix4<f64>> = (0..frames).map(|f| camera_pose(f, frames)).collect();
    let cam0_wrt_table = table_from_cam[0];
    let cam0_inv = cam0_wrt_table.try_inverse().expect("rigid");
    let camera_poses: Vec<Matrix4<f64>> = table_from_cam.iter().map(|t| cam0_inv * t).collect();
    let mut annotations = Vec::with_capacity(frames);
    for t in &table_from_cam {
        let cam_from_table = t.try_inverse().expect("rigid");
        annotations.push(
            BOXES.iter().enumerate().map(|(id, b)| ObjectPose { object_id: id as u32, pose: cam_from_table * b.pose() }).collect::<Vec<_>>(),
        );
    }
    let camera = Camera::Realsense;
    let files = SceneFiles { camera, intrinsics: REALSENSE, cam0_wrt_table, camera_poses: &camera_poses, annotations: &annotations };
    ds.write_scene(EXAMPLE_SCENE, &files)?;
    for (f, t) in table_from_cam.iter().enumerate() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed.wrapping_mul(1_000_003).wrapping_add(f as u64));
        let cam_from_table = t.try_inverse().expect("rigid");
        let iso = nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::new(cam_from_table[(0, 3)], cam_from_table[(1, 3)], cam_from_table[(2, 3)]),
            nalgebra::UnitQuaternion::from_matrix(&cam_from_table.fixed_view::<3, 3>(0, 0).into_owned()),
        );
        let grasps: Vec<Grasp> = table_grasps(&mut rng).iter().map(|g| g.transformed(&iso)).collect();
        let p = dump_path(&dump, EXAMPLE_SCENE, camera, f);
        let parent = p.parent().expect("dump path has a parent");
        std::fs::create_dir_all(parent).map_err(|e| DataError::io(parent, e))?;
        GraspGroup::new(grasps).write_npy(&p)?;
    }
    Ok(Example { root, dump, scene: EXAMPLE_SCENE, camera, frames })
}
