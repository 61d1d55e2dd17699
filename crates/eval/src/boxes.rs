//! A procedural tabletop of boxes in the GraspNet layout, with generated predictions: the built-in
//! example of `mmgrasp demo`, and the workload of the evaluator's benchmarks and end-to-end tests.
//! Nothing is downloaded and every file is a pure function of the seed.

use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mmgrasp_data::camera::look_at;
use mmgrasp_data::layout::dump_path;
use mmgrasp_data::writer::SceneFiles;
use mmgrasp_data::{Camera, DataError, GraspNetRoot, Intrinsics, ObjectPose, TriMesh};
use mmgrasp_geometry::views::approach_to_rotation;
use mmgrasp_geometry::{
    Grasp, GraspGroup, Isometry3, Matrix3, Matrix4, OutOfGrid, Point3, Rotation3, Sdf, Vector3,
};
use nalgebra::{Translation3, UnitQuaternion};
use rand::{Rng, SeedableRng};

use crate::frame::{EvalObject, FrameScene};
use mmgrasp_geometry::table::table_in_camera;

/// Scene id of the example (the first Seen test scene, so it reports under "seen").
pub const BOX_SCENE: u32 = 100;
/// SDF voxel size of the boxes, m.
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
/// In-plane angles of the analytic generator.
const ANALYTIC_ANGLES: usize = 12;
/// Gripper opening of generated grasps, m.
const GRASP_WIDTH_M: f64 = 0.085;
/// Finger insertion of generated grasps, m.
const GRASP_DEPTH_M: f64 = 0.02;
/// Position noise of the analytic generator, m.
const GRASP_NOISE_M: f64 = 0.004;
/// Rotation step between the collision-free set's grasps, degrees (just over NMS's 30°).
const DISTINCT_STEP_DEG: f64 = 31.0;
/// RealSense-like intrinsics at 1280 x 720.
pub const REALSENSE: Intrinsics = Intrinsics {
    fx: 631.5,
    fy: 631.2,
    cx: 638.4,
    cy: 366.5,
};

/// A box standing on the table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlacedBox {
    /// Half extents, m.
    pub half: Vector3<f64>,
    /// Centre on the table, m.
    pub xy: [f64; 2],
    /// Rotation about the table normal, degrees.
    pub yaw_deg: f64,
}

impl PlacedBox {
    /// Object → table pose.
    pub fn pose(&self) -> Matrix4<f64> {
        let r = Rotation3::from_axis_angle(&Vector3::z_axis(), self.yaw_deg.to_radians());
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(r.matrix());
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&Vector3::new(
            self.xy[0],
            self.xy[1],
            self.half.z,
        ));
        m
    }
}

/// Which predictions to generate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoxGrasps {
    /// Top-down grasps at 12 closing angles per box with position noise, scored by how squarely the
    /// jaws meet the faces: a mix of good, poor and failing grasps (the demo).
    Analytic,
    /// Ten collision-free top-down grasps per box, pairwise distinct for NMS (rotations ≥ 31° apart):
    /// the benchmark workload ("50 collision-free grasps over 5 objects").
    CollisionFree,
}

/// A box scene: boxes, camera views and predictions.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxScene {
    /// The boxes (object ids are their indices).
    pub boxes: Vec<PlacedBox>,
    /// Prediction generator.
    pub grasps: BoxGrasps,
    /// Camera views.
    pub frames: usize,
    /// Seed of every random choice.
    pub seed: u64,
}

/// Where a box scene was written.
#[derive(Debug, Clone)]
pub struct WrittenScene {
    /// Dataset root.
    pub root: PathBuf,
    /// Prediction dump.
    pub dump: PathBuf,
    /// Scene id.
    pub scene: u32,
    /// Camera folder.
    pub camera: Camera,
}

fn rigid(m: &Matrix4<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
        UnitQuaternion::from_matrix(&m.fixed_view::<3, 3>(0, 0).into_owned()),
    )
}

impl BoxScene {
    /// The demo: three boxes of different shapes, analytic grasps.
    pub fn demo(frames: usize, seed: u64) -> Self {
        let boxes = vec![
            PlacedBox {
                half: Vector3::new(0.03, 0.02, 0.05),
                xy: [-0.10, 0.05],
                yaw_deg: 0.0,
            },
            PlacedBox {
                half: Vector3::new(0.025, 0.025, 0.025),
                xy: [0.05, -0.08],
                yaw_deg: 30.0,
            },
            PlacedBox {
                half: Vector3::new(0.06, 0.015, 0.02),
                xy: [0.10, 0.10],
                yaw_deg: -50.0,
            },
        ];
        Self {
            boxes,
            grasps: BoxGrasps::Analytic,
            frames,
            seed,
        }
    }

    /// The benchmark: five 5 x 5 x 8 cm boxes in a row, fifty collision-free grasps a frame.
    pub fn benchmark(frames: usize, seed: u64) -> Self {
        let boxes = (0..5)
            .map(|i| PlacedBox {
                half: Vector3::new(0.025, 0.025, 0.04),
                xy: [-0.24 + 0.12 * i as f64, 0.0],
                yaw_deg: 17.0 * i as f64,
            })
            .collect();
        Self {
            boxes,
            grasps: BoxGrasps::CollisionFree,
            frames,
            seed,
        }
    }

    /// Camera f → table pose, on a circle around the boxes.
    pub fn camera_to_table(&self, frame: usize) -> Matrix4<f64> {
        let az = 2.0 * PI * frame as f64 / self.frames.max(1) as f64 + 0.3;
        let el = CAMERA_ELEVATION_DEG.to_radians();
        let target = Point3::new(0.0, 0.0, 0.03);
        let eye = target
            + CAMERA_DISTANCE_M * Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
        look_at(&eye, &target, &Vector3::z()).expect("elevation below 90° is never degenerate")
    }

    /// Mesh, model points and SDF of box `id`.
    pub fn model(&self, id: usize) -> Result<(TriMesh, Vec<Point3<f64>>, Sdf), String> {
        let b = &self.boxes[id];
        let mesh = TriMesh::cuboid(b.half);
        let points = mesh.sample_surface(MODEL_POINTS, self.seed ^ id as u64);
        let sdf = Sdf::cuboid(
            b.half,
            SDF_RESOLUTION_M,
            SDF_MARGIN_M,
            SDF_NOISE_M,
            self.seed.wrapping_add(id as u64),
            OutOfGrid::AllSurface,
        )?;
        Ok((mesh, points, sdf))
    }

    /// Predictions of a frame, in its camera frame.
    pub fn predictions(&self, frame: usize) -> GraspGroup {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(
            self.seed.wrapping_mul(1_000_003).wrapping_add(frame as u64),
        );
        let to_camera = rigid(&self.camera_to_table(frame).try_inverse().expect("rigid"));
        let table = match self.grasps {
            BoxGrasps::Analytic => self.analytic_grasps(&mut rng),
            BoxGrasps::CollisionFree => self.collision_free_grasps(&mut rng),
        };
        GraspGroup::new(table.iter().map(|g| g.transformed(&to_camera)).collect())
    }

    fn analytic_grasps(&self, rng: &mut impl Rng) -> Vec<Grasp> {
        let mut out = Vec::new();
        for b in &self.boxes {
            let pose = b.pose();
            let r_obj: Matrix3<f64> = pose.fixed_view::<3, 3>(0, 0).into_owned();
            let top = pose.transform_point(&Point3::new(0.0, 0.0, b.half.z));
            for a in 0..ANALYTIC_ANGLES {
                let rot =
                    approach_to_rotation(&-Vector3::z(), PI * a as f64 / ANALYTIC_ANGLES as f64);
                let closing_obj = r_obj.transpose() * rot.column(1);
                let squareness = closing_obj.x.abs().max(closing_obj.y.abs());
                let noise = Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    0.0,
                ) * GRASP_NOISE_M;
                let score = squareness + rng.random_range(0.0..0.05);
                out.push(
                    Grasp::new(rot, top + noise, GRASP_WIDTH_M, GRASP_DEPTH_M).with_score(score),
                );
            }
        }
        out
    }

    /// Six closing angles with a vertical approach and four with the approach tilted ±31° about the
    /// closing axis, all at the box's top centre.
    fn collision_free_grasps(&self, rng: &mut impl Rng) -> Vec<Grasp> {
        let step = DISTINCT_STEP_DEG.to_radians();
        let vertical = (0..6).map(|k| (k as f64 * step, 0.0));
        let tilted = [
            (0.0, step),
            (2.0 * step, step),
            (4.0 * step, step),
            (3.0 * step, -step),
        ];
        let mut out = Vec::new();
        for b in &self.boxes {
            let pose = b.pose();
            let top = pose.transform_point(&Point3::new(0.0, 0.0, b.half.z));
            for (angle, tilt) in vertical.clone().chain(tilted) {
                let base = approach_to_rotation(&-Vector3::z(), angle);
                let spin = Rotation3::from_axis_angle(&Vector3::y_axis(), tilt);
                let rot = base * spin.matrix();
                out.push(
                    Grasp::new(rot, top, GRASP_WIDTH_M, GRASP_DEPTH_M)
                        .with_score(rng.random_range(0.1..1.0)),
                );
            }
        }
        out
    }

    /// Object → camera poses of a frame.
    pub fn object_poses(&self, frame: usize) -> Vec<ObjectPose> {
        let cam_from_table = self.camera_to_table(frame).try_inverse().expect("rigid");
        self.boxes
            .iter()
            .enumerate()
            .map(|(id, b)| ObjectPose {
                object_id: id as u32,
                pose: cam_from_table * b.pose(),
            })
            .collect()
    }

    /// One frame as the evaluator sees it, built in memory (no files).
    pub fn frame_scene(&self, frame: usize) -> Result<FrameScene, String> {
        let objects = (0..self.boxes.len())
            .map(|id| {
                self.model(id).map(|(_, points, sdf)| {
                    Arc::new(EvalObject::from_model_points(id as u32, &points, sdf))
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let poses = self
            .object_poses(frame)
            .into_iter()
            .map(|o| o.pose)
            .collect();
        let table = table_in_camera(&self.camera_to_table(frame), &Matrix4::identity())
            .ok_or("singular camera")?;
        Ok(FrameScene {
            objects,
            poses,
            table,
        })
    }

    /// Writes `dir/dataset` (GraspNet layout) and `dir/dump` (predictions).
    pub fn write(&self, dir: &Path) -> Result<WrittenScene, DataError> {
        let root = dir.join("dataset");
        let dump = dir.join("dump");
        let ds = GraspNetRoot::new(&root);
        for id in 0..self.boxes.len() {
            let (mesh, points, sdf) = self
                .model(id)
                .map_err(|m| DataError::format(ds.model_dir(id as u32), m))?;
            ds.write_model(id as u32, &mesh, Some(&points), &sdf)?;
        }
        let cam0_wrt_table = self.camera_to_table(0);
        let cam0_inv = cam0_wrt_table.try_inverse().expect("rigid");
        let camera_poses: Vec<Matrix4<f64>> = (0..self.frames)
            .map(|f| cam0_inv * self.camera_to_table(f))
            .collect();
        let annotations: Vec<Vec<ObjectPose>> =
            (0..self.frames).map(|f| self.object_poses(f)).collect();
        let camera = Camera::Realsense;
        let files = SceneFiles {
            camera,
            intrinsics: REALSENSE,
            cam0_wrt_table,
            camera_poses: &camera_poses,
            annotations: &annotations,
        };
        ds.write_scene(BOX_SCENE, &files)?;
        for f in 0..self.frames {
            let p = dump_path(&dump, BOX_SCENE, camera, f);
            let parent = p.parent().expect("dump path has a parent");
            std::fs::create_dir_all(parent).map_err(|e| DataError::io(parent, e))?;
            self.predictions(f).write_npy(&p)?;
        }
        Ok(WrittenScene {
            root,
            dump,
            scene: BOX_SCENE,
            camera,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::evaluate_frame;
    use crate::protocol::EvalOptions;

    #[test]
    fn benchmark_frames_keep_fifty_collision_free_grasps() {
        let scene = BoxScene::benchmark(4, 0);
        for f in 0..4 {
            let fs = scene.frame_scene(f).unwrap();
            let eval = evaluate_frame(&scene.predictions(f), &fs, &EvalOptions::default());
            assert_eq!(eval.grasps.len(), 50, "frame {f}");
            let failed: Vec<_> = eval.grasps.iter().filter(|g| g.collision).collect();
            assert!(
                failed.is_empty(),
                "frame {f}: {} collide or are empty",
                failed.len()
            );
            // They all reach the force-closure test; most hold (the rest meet the faces too obliquely).
            let holding = eval.grasps.iter().filter(|g| g.score > 0.0).count();
            assert!(
                holding >= 35,
                "frame {f}: only {holding} of 50 in force closure"
            );
        }
    }

    #[test]
    fn same_seed_same_predictions() {
        assert_eq!(
            BoxScene::demo(3, 5).predictions(2),
            BoxScene::demo(3, 5).predictions(2)
        );
        assert_ne!(
            BoxScene::demo(3, 5).predictions(2),
            BoxScene::demo(3, 6).predictions(2)
        );
    }
}
