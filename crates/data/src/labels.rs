//! The label files of the GraspNet-1Billion layout, as mmgrasp's synthetic benchmark writes them:
//! per object `grasp_label/%03d_labels.npz` (label points, and per 300 views × 12 angles × 4 depths
//! the jaw width, the friction coefficient μ of force closure and the tolerance T), per scene
//! `collision_label/scene_%04d/collision_labels.npz`. The format lives here, beside the rest of the
//! layout, so that readers (training, the oracle) need not depend on the generator.

use std::path::Path;

use mmgrasp_geometry::views::{ViewGrid, DEPTHS_M, NUM_ANGLES, NUM_VIEWS};
use mmgrasp_geometry::{Grasp, Point3};
use ndarray::{Array2, Array4, Array5};
use ndarray_npy::NpzWriter;

use crate::DataError;

/// Widest jaw opening, m (the evaluator clips predictions to it).
pub const MAX_WIDTH_M: f64 = 0.1;
/// Added to the contact distance so the fingers clear the surface, m.
pub const WIDTH_MARGIN_M: f64 = 0.01;
/// Friction coefficients a label can take, ascending.
pub const LABEL_FRICTIONS: [f64; 12] = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2];
/// Score of an invalid label grasp.
pub const INVALID: f32 = -1.0;
/// Labels of one object; grasp arrays are `[Np, 300, 12, 4]` flattened in that order.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectLabels {
    /// Label points, object frame.
    pub points: Vec<Point3<f64>>,
    /// Jaw width, m (0 when invalid).
    pub width: Vec<f32>,
    /// Minimum friction coefficient of force closure; [`INVALID`] when none holds or the grasp
    /// collides with the object itself.
    pub mu: Vec<f32>,
    /// Largest view perturbation (rad) that keeps μ below the generator's tolerance threshold (0.6);
    /// 0 when it does not hold.
    pub tolerance: Vec<f32>,
}

/// Flat index of a label grasp.
pub fn label_index(point: usize, view: usize, angle: usize, depth: usize) -> usize {
    ((point * NUM_VIEWS + view) * NUM_ANGLES + angle) * DEPTHS_M.len() + depth
}

/// Grasps per label point.
pub const PER_POINT: usize = NUM_VIEWS * NUM_ANGLES * 4;

/// The label grasp of a cell, in the object frame.
pub fn label_grasp(
    labels: &ObjectLabels,
    grid: &ViewGrid,
    point: usize,
    view: usize,
    angle: usize,
    depth: usize,
) -> Grasp {
    let i = label_index(point, view, angle, depth);
    Grasp::new(
        *grid.rotation(view, angle),
        labels.points[point],
        f64::from(labels.width[i]),
        DEPTHS_M[depth],
    )
}

/// Writes `grasp_label/%03d_labels.npz`, compressed, float32 as GraspNet's: `points`, `offsets` =
/// [angle, depth, width], `scores` = μ, and `tolerance` (rad; GraspNet's tolerance labels travel in a
/// separate `.npy`, which here would be ~5 MB an object uncompressed).
pub fn write_object_labels(root: &Path, id: u32, labels: &ObjectLabels) -> Result<(), DataError> {
    let np = labels.points.len();
    let points = Array2::from_shape_fn((np, 3), |(i, c)| labels.points[i][c] as f32);
    let shape = (np, NUM_VIEWS, NUM_ANGLES, DEPTHS_M.len());
    let offsets = Array5::from_shape_fn(
        (np, NUM_VIEWS, NUM_ANGLES, DEPTHS_M.len(), 3),
        |(p, v, a, d, c)| match c {
            0 => mmgrasp_geometry::views::angle_of(a) as f32,
            1 => DEPTHS_M[d] as f32,
            _ => labels.width[label_index(p, v, a, d)],
        },
    );
    let scores = Array4::from_shape_vec(shape, labels.mu.clone()).expect("label sizes");
    let tolerance = Array4::from_shape_vec(shape, labels.tolerance.clone()).expect("label sizes");
    let dir = root.join("grasp_label");
    std::fs::create_dir_all(&dir).map_err(|e| DataError::io(&dir, e))?;
    let path = dir.join(format!("{id:03}_labels.npz"));
    crate::atomic::write_with(&path, |w| {
        let mut npz = NpzWriter::new_compressed(w);
        npz.add_array("points", &points)?;
        npz.add_array("offsets", &offsets)?;
        npz.add_array("scores", &scores)?;
        npz.add_array("tolerance", &tolerance)?;
        npz.finish()?;
        Ok(())
    })?;
    Ok(())
}

/// Reads `grasp_label/%03d_labels.npz` back: points, widths, μ and, where the file has it, the
/// tolerance (empty otherwise, e.g. for GraspNet's own files, whose tolerance is a separate `.npy`).
pub fn read_object_labels(root: &Path, id: u32) -> Result<ObjectLabels, DataError> {
    read_label_file(&root.join("grasp_label").join(format!("{id:03}_labels.npz")))
}

/// Reads one object's label file (the `%03d_labels.npz` format of [`write_object_labels`]) wherever
/// it lies, e.g. in a label cache.
pub fn read_label_file(path: &Path) -> Result<ObjectLabels, DataError> {
    let path = path.to_path_buf();
    let f = std::fs::File::open(&path).map_err(|e| DataError::io(&path, e))?;
    let bad = |e: ndarray_npy::ReadNpzError| DataError::format(&path, e.to_string());
    let mut npz = ndarray_npy::NpzReader::new(f).map_err(bad)?;
    let points: Array2<f32> = npz.by_name("points").map_err(bad)?;
    let offsets: Array5<f32> = npz.by_name("offsets").map_err(bad)?;
    let scores: Array4<f32> = npz.by_name("scores").map_err(bad)?;
    let has_tolerance = npz
        .names()
        .map_err(bad)?
        .iter()
        .any(|n| n.trim_end_matches(".npy") == "tolerance");
    let tolerance: Option<Array4<f32>> = if has_tolerance {
        Some(npz.by_name("tolerance").map_err(bad)?)
    } else {
        None
    };
    let np = points.nrows();
    if offsets.shape() != [np, NUM_VIEWS, NUM_ANGLES, DEPTHS_M.len(), 3]
        || scores.shape() != [np, NUM_VIEWS, NUM_ANGLES, DEPTHS_M.len()]
    {
        return Err(DataError::format(
            &path,
            format!("label arrays do not match {np} points x 300 x 12 x 4"),
        ));
    }
    if tolerance
        .as_ref()
        .is_some_and(|t| t.shape() != scores.shape())
    {
        return Err(DataError::format(
            &path,
            "the tolerance array does not match the scores",
        ));
    }
    Ok(ObjectLabels {
        points: points
            .rows()
            .into_iter()
            .map(|r| Point3::new(f64::from(r[0]), f64::from(r[1]), f64::from(r[2])))
            .collect(),
        width: offsets.iter().skip(2).step_by(3).copied().collect(),
        mu: scores.iter().copied().collect(),
        tolerance: tolerance.map_or_else(Vec::new, |t| t.iter().copied().collect()),
    })
}

/// Reads `collision_label/scene_%04d/collision_labels.npz`: per object of the scene's annotation
/// order, whether each of its label grasps `[Np * 300 * 12 * 4]` collides in the scene.
pub fn read_collision_labels(root: &Path, scene: u32) -> Result<Vec<Vec<bool>>, DataError> {
    let path = root
        .join("collision_label")
        .join(format!("scene_{scene:04}"))
        .join("collision_labels.npz");
    let f = std::fs::File::open(&path).map_err(|e| DataError::io(&path, e))?;
    let bad = |e: ndarray_npy::ReadNpzError| DataError::format(&path, e.to_string());
    let mut npz = ndarray_npy::NpzReader::new(f).map_err(bad)?;
    let n = npz.names().map_err(bad)?.len();
    (0..n)
        .map(|i| {
            let a: Array4<bool> = npz.by_name(&format!("arr_{i}")).map_err(bad)?;
            Ok(a.iter().copied().collect())
        })
        .collect()
}

/// Writes `collision_label/scene_%04d/collision_labels.npz` with one `arr_i` `[Np_i, 300, 12, 4]` bool
/// array per object, in annotation order.
pub fn write_collision_labels(
    root: &Path,
    scene: u32,
    labels: &[(usize, Vec<bool>)],
) -> Result<(), DataError> {
    let dir = root
        .join("collision_label")
        .join(format!("scene_{scene:04}"));
    std::fs::create_dir_all(&dir).map_err(|e| DataError::io(&dir, e))?;
    crate::atomic::write_with(&dir.join("collision_labels.npz"), |w| {
        let mut npz = NpzWriter::new_compressed(w);
        for (i, (np, l)) in labels.iter().enumerate() {
            let a = Array4::from_shape_vec((*np, NUM_VIEWS, NUM_ANGLES, DEPTHS_M.len()), l.clone())
                .expect("collision sizes");
            npz.add_array(format!("arr_{i}"), &a)?;
        }
        npz.finish()?;
        Ok(())
    })
}
