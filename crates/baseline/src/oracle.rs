//! The label oracle: the ground-truth grasps of a frame, from the object labels and the scene's
//! collision labels, moved into the frame's camera. The ceiling a learned detector aims at.

use mmgrasp_data::labels::{label_grasp, read_object_labels, PER_POINT};
use mmgrasp_data::{Camera, DataError, GraspNetRoot};
use mmgrasp_geometry::group::{NMS_ROTATION_DEG, NMS_TRANSLATION_M};
use mmgrasp_geometry::views::{ViewGrid, DEPTHS_M, NUM_ANGLES, NUM_VIEWS};
use mmgrasp_geometry::{GraspGroup, Isometry3};
use nalgebra::{Translation3, UnitQuaternion};
use ndarray::Array4;
use ndarray_npy::NpzReader;

/// Label candidates kept per object before NMS (best μ first).
const CANDIDATES: usize = 3000;

/// GraspNet's convention for a label's confidence: 1.1 - μ.
pub fn label_confidence(mu: f32) -> f64 {
    1.1 - f64::from(mu)
}

/// Up to `per_object` collision-free, NMS-distinct label grasps of each object in a frame.
pub fn oracle_grasps(
    root: &GraspNetRoot,
    scene: u32,
    camera: Camera,
    frame: usize,
    per_object: usize,
) -> Result<GraspGroup, DataError> {
    let grid = ViewGrid::default();
    let annotation = root.annotation(scene, camera, frame)?;
    let path = root.collision_label_path(scene);
    let f = std::fs::File::open(&path).map_err(|e| DataError::io(&path, e))?;
    let bad = |e: ndarray_npy::ReadNpzError| DataError::format(&path, e.to_string());
    let mut npz = NpzReader::new(f).map_err(bad)?;
    let mut out = Vec::new();
    for (i, obj) in annotation.iter().enumerate() {
        let labels = read_object_labels(root.root(), obj.object_id)?;
        let collision: Array4<bool> = npz.by_name(&format!("arr_{i}")).map_err(bad)?;
        if collision.len() != labels.mu.len() {
            return Err(DataError::format(
                &path,
                format!(
                    "arr_{i} has {} grasps, object {} has {}",
                    collision.len(),
                    obj.object_id,
                    labels.mu.len()
                ),
            ));
        }
        let free: Vec<bool> = collision.iter().map(|c| !c).collect();
        let mut cands: Vec<usize> = (0..labels.mu.len())
            .filter(|&k| labels.mu[k] > 0.0 && free[k])
            .collect();
        cands.sort_by(|&a, &b| labels.mu[a].total_cmp(&labels.mu[b]));
        cands.truncate(CANDIDATES);
        let pose = Isometry3::from_parts(
            Translation3::new(obj.pose[(0, 3)], obj.pose[(1, 3)], obj.pose[(2, 3)]),
            UnitQuaternion::from_matrix(&obj.pose.fixed_view::<3, 3>(0, 0).into_owned()),
        );
        let group = GraspGroup::new(
            cands
                .iter()
                .map(|&k| {
                    let (p, rest) = (k / PER_POINT, k % PER_POINT);
                    let (v, a, d) = (
                        rest / (NUM_ANGLES * DEPTHS_M.len()),
                        (rest / DEPTHS_M.len()) % NUM_ANGLES,
                        rest % DEPTHS_M.len(),
                    );
                    debug_assert!(v < NUM_VIEWS);
                    let mut g = label_grasp(&labels, &grid, p, v, a, d)
                        .transformed(&pose)
                        .with_score(label_confidence(labels.mu[k]));
                    g.object_id = obj.object_id as i32;
                    g
                })
                .collect(),
        );
        let kept = group.nms(NMS_TRANSLATION_M, NMS_ROTATION_DEG.to_radians());
        out.extend(kept.grasps.into_iter().take(per_object));
    }
    Ok(GraspGroup::new(out))
}
