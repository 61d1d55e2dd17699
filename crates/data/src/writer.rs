//! Writing a dataset in the GraspNet layout (synthetic scenes, test fixtures, the built-in example).

use std::path::Path;

use mmgrasp_geometry::{Matrix4, Point3, Sdf};

use crate::annotation::{write_annotation, ObjectPose};
use crate::camera::Intrinsics;
use crate::error::DataError;
use crate::layout::{Camera, GraspNetRoot};
use crate::mesh::{write_obj, write_ply, TriMesh};
use crate::npy::{write_matrix3, write_matrix4, write_poses};

/// Everything the evaluator reads of one scene and camera.
#[derive(Debug, Clone)]
pub struct SceneFiles<'a> {
    /// Which camera folder.
    pub camera: Camera,
    /// Intrinsics (`camK.npy`).
    pub intrinsics: Intrinsics,
    /// Camera 0 → table.
    pub cam0_wrt_table: Matrix4<f64>,
    /// Camera f → camera 0, one per frame.
    pub camera_poses: &'a [Matrix4<f64>],
    /// Object poses in each frame's camera.
    pub annotations: &'a [Vec<ObjectPose>],
}

fn mkdir(p: &Path) -> Result<(), DataError> {
    std::fs::create_dir_all(p).map_err(|e| DataError::io(p, e))
}

impl GraspNetRoot {
    /// Writes `models/%03d/`: `textured.obj` (the mesh), `nontextured.ply` (the mesh with `points` as
    /// vertices when given, as GraspNet's dense model clouds) and `textured.sdf`.
    pub fn write_model(
        &self,
        id: u32,
        mesh: &TriMesh,
        points: Option<&[Point3<f64>]>,
        sdf: &Sdf,
    ) -> Result<(), DataError> {
        let dir = self.model_dir(id);
        mkdir(&dir)?;
        write_obj(&dir.join("textured.obj"), mesh)?;
        let cloud = match points {
            Some(p) => TriMesh {
                vertices: p.to_vec(),
                faces: Vec::new(),
            },
            None => mesh.clone(),
        };
        write_ply(&dir.join("nontextured.ply"), &cloud)?;
        sdf.write_text(&dir.join("textured.sdf"))?;
        Ok(())
    }

    /// Writes a scene's camera folder: `camK.npy`, `cam0_wrt_table.npy`, `camera_poses.npy`, one
    /// annotation per frame, and `object_id_list.txt` from frame 0.
    pub fn write_scene(&self, scene: u32, files: &SceneFiles<'_>) -> Result<(), DataError> {
        if files.camera_poses.len() != files.annotations.len() {
            return Err(DataError::format(
                self.camera_dir(scene, files.camera),
                format!(
                    "{} camera poses but {} annotations",
                    files.camera_poses.len(),
                    files.annotations.len()
                ),
            ));
        }
        let dir = self.camera_dir(scene, files.camera);
        mkdir(&dir.join("annotations"))?;
        write_matrix3(&dir.join("camK.npy"), &files.intrinsics.matrix())?;
        write_matrix4(&dir.join("cam0_wrt_table.npy"), &files.cam0_wrt_table)?;
        write_poses(&dir.join("camera_poses.npy"), files.camera_poses)?;
        for (f, objects) in files.annotations.iter().enumerate() {
            write_annotation(
                &self.frame_file(scene, files.camera, "annotations", f, "xml"),
                objects,
            )?;
        }
        let ids: String = files
            .annotations
            .first()
            .into_iter()
            .flatten()
            .map(|o| format!("{}\n", o.object_id))
            .collect();
        let list = self.scene_dir(scene).join("object_id_list.txt");
        std::fs::write(&list, ids).map_err(|e| DataError::io(&list, e))
    }
}
