//! Paths of the GraspNet-1Billion layout.
//!
//! ```text
//! scenes/scene_%04d/object_id_list.txt
//! scenes/scene_%04d/{realsense,kinect}/{rgb,depth,label}/%04d.png, annotations/%04d.xml,
//!                                      camK.npy, camera_poses.npy, cam0_wrt_table.npy
//! models/%03d/{nontextured.ply, textured.obj, textured.sdf}
//! grasp_label/%03d_labels.npz, collision_label/scene_%04d/collision_labels.npz
//! dump/scene_%04d/{realsense,kinect}/%04d.npy   (predictions)
//! ```

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use mmgrasp_geometry::Matrix4;

use crate::annotation::{read_annotation, ObjectPose};
use crate::camera::Intrinsics;
use crate::error::DataError;
use crate::npy::{read_matrix3, read_matrix4, read_poses};

/// The two cameras of GraspNet-1Billion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Camera {
    /// Intel RealSense D435.
    Realsense,
    /// Azure Kinect.
    Kinect,
}

impl Camera {
    /// Folder name.
    pub fn as_str(self) -> &'static str {
        match self {
            Camera::Realsense => "realsense",
            Camera::Kinect => "kinect",
        }
    }
}

impl fmt::Display for Camera {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Camera {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "realsense" => Ok(Camera::Realsense),
            "kinect" => Ok(Camera::Kinect),
            _ => Err(format!(
                "unknown camera {s:?}: expected realsense or kinect"
            )),
        }
    }
}

/// A dataset root in the GraspNet layout.
#[derive(Debug, Clone)]
pub struct GraspNetRoot {
    root: PathBuf,
}

impl GraspNetRoot {
    /// Wraps a root folder (not checked until something is read).
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }

    /// The root folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// `scenes/scene_%04d`.
    pub fn scene_dir(&self, scene: u32) -> PathBuf {
        self.root.join("scenes").join(format!("scene_{scene:04}"))
    }

    /// `scenes/scene_%04d/<camera>`.
    pub fn camera_dir(&self, scene: u32, camera: Camera) -> PathBuf {
        self.scene_dir(scene).join(camera.as_str())
    }

    /// A per-frame file `scenes/scene_%04d/<camera>/<kind>/%04d.<ext>`.
    pub fn frame_file(
        &self,
        scene: u32,
        camera: Camera,
        kind: &str,
        frame: usize,
        ext: &str,
    ) -> PathBuf {
        self.camera_dir(scene, camera)
            .join(kind)
            .join(format!("{frame:04}.{ext}"))
    }

    /// `models/%03d`.
    pub fn model_dir(&self, object: u32) -> PathBuf {
        self.root.join("models").join(format!("{object:03}"))
    }

    /// `grasp_label/%03d_labels.npz`.
    pub fn grasp_label_path(&self, object: u32) -> PathBuf {
        self.root
            .join("grasp_label")
            .join(format!("{object:03}_labels.npz"))
    }

    /// `collision_label/scene_%04d/collision_labels.npz`.
    pub fn collision_label_path(&self, scene: u32) -> PathBuf {
        self.root
            .join("collision_label")
            .join(format!("scene_{scene:04}"))
            .join("collision_labels.npz")
    }

    /// Camera poses of every frame w.r.t. frame 0, `(F, 4, 4)`.
    pub fn camera_poses(&self, scene: u32, camera: Camera) -> Result<Vec<Matrix4<f64>>, DataError> {
        read_poses(&self.camera_dir(scene, camera).join("camera_poses.npy"))
    }

    /// Number of frames of a scene's camera (from `camera_poses.npy`).
    pub fn frame_count(&self, scene: u32, camera: Camera) -> Result<usize, DataError> {
        Ok(self.camera_poses(scene, camera)?.len())
    }

    /// The camera's intrinsics (`camK.npy`).
    pub fn intrinsics(&self, scene: u32, camera: Camera) -> Result<Intrinsics, DataError> {
        let path = self.camera_dir(scene, camera).join("camK.npy");
        Intrinsics::from_matrix(&read_matrix3(&path)?).map_err(|m| DataError::format(&path, m))
    }

    /// Camera 0 → table transform.
    pub fn cam0_wrt_table(&self, scene: u32, camera: Camera) -> Result<Matrix4<f64>, DataError> {
        read_matrix4(&self.camera_dir(scene, camera).join("cam0_wrt_table.npy"))
    }

    /// Object poses in a frame's camera coordinates.
    pub fn annotation(
        &self,
        scene: u32,
        camera: Camera,
        frame: usize,
    ) -> Result<Vec<ObjectPose>, DataError> {
        read_annotation(&self.frame_file(scene, camera, "annotations", frame, "xml"))
    }

    /// Scene ids present under `scenes/`, ascending.
    pub fn scenes(&self) -> Result<Vec<u32>, DataError> {
        let dir = self.root.join("scenes");
        let mut ids: Vec<u32> = std::fs::read_dir(&dir)
            .map_err(|e| DataError::io(&dir, e))?
            .filter_map(|e| {
                e.ok()?
                    .file_name()
                    .to_str()?
                    .strip_prefix("scene_")?
                    .parse()
                    .ok()
            })
            .collect();
        ids.sort_unstable();
        Ok(ids)
    }
}

/// `dump/scene_%04d/<camera>/%04d.npy`: where graspnetAPI looks for a frame's predictions.
pub fn dump_path(dump: &Path, scene: u32, camera: Camera, frame: usize) -> PathBuf {
    dump.join(format!("scene_{scene:04}"))
        .join(camera.as_str())
        .join(format!("{frame:04}.npy"))
}
