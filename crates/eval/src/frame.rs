//! One frame of the protocol (graspnetAPI `eval_grasp` + the precision loop of `eval_scene`).

use std::sync::Arc;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use mmgrasp_geometry::force_closure::{grasp_friction_score, FAILED_SCORE};
use mmgrasp_geometry::reference_sort::numpy_argsort;
use mmgrasp_geometry::voxel::{voxel_downsample, EVAL_VOXEL_M};
use mmgrasp_geometry::{Grasp, GraspGroup, Matrix4, Point3, Sdf, Vector3};
use nalgebra::Unit;

use crate::precision::PrecisionMatrix;
use crate::protocol::{EvalOptions, TOP_K, TOP_PER_OBJECT, WIDTH_RANGE_M, WORKSPACE_MARGIN_M};
use mmgrasp_geometry::table::{transform_point, transform_points};

/// An object as the evaluator sees it: voxel-sampled model points and the SDF, both in the object frame.
#[derive(Debug, Clone)]
pub struct EvalObject {
    /// Dataset object id (`models/%03d`).
    pub id: u32,
    /// Model points after voxel downsampling at [`EVAL_VOXEL_M`].
    pub points: Vec<Point3<f64>>,
    /// The object's signed distance field.
    pub sdf: Sdf,
}

impl EvalObject {
    /// Builds the object from its raw model points (`nontextured.ply`), downsampling them.
    pub fn from_model_points(id: u32, model_points: &[Point3<f64>], sdf: Sdf) -> Self {
        Self {
            id,
            points: voxel_downsample(model_points, EVAL_VOXEL_M),
            sdf,
        }
    }
}

/// What one frame is evaluated against.
#[derive(Debug, Clone)]
pub struct FrameScene {
    /// The scene's objects.
    pub objects: Vec<Arc<EvalObject>>,
    /// Object → camera pose of each object in this frame.
    pub poses: Vec<Matrix4<f64>>,
    /// Table slab points in this frame's camera coordinates.
    pub table: Vec<Point3<f64>>,
}

/// One evaluated grasp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvaluatedGrasp {
    /// The grasp as kept (widths clipped).
    pub grasp: Grasp,
    /// Index into [`FrameScene::objects`] of the object it was assigned to.
    pub object: usize,
    /// Smallest friction coefficient that holds, or -1.
    pub score: f64,
    /// Failed the collision or the emptiness check.
    pub collision: bool,
    /// Failed the emptiness check.
    pub empty: bool,
}

/// The result of one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameEval {
    /// Evaluated grasps, sorted by predicted score (highest first; ties in the official order).
    pub grasps: Vec<EvaluatedGrasp>,
    /// Precision@k for k = 1..50 and the six friction coefficients.
    pub precision: PrecisionMatrix,
}

/// Grasp-point × model-point pairs up to which assignment is a plain scan (numpy `argmin`, first index
/// on ties); past it a k-d tree answers, which may break exact distance ties differently.
const BRUTE_FORCE_PAIRS: usize = 200_000;

/// Index of the nearest point to each query.
fn nearest_points(points: &[Point3<f64>], queries: &[Point3<f64>]) -> Vec<usize> {
    if points.len() * queries.len() <= BRUTE_FORCE_PAIRS {
        return queries
            .iter()
            .map(|q| {
                let mut best = (f64::INFINITY, 0);
                for (i, p) in points.iter().enumerate() {
                    let d = (p - q).norm();
                    if d < best.0 {
                        best = (d, i);
                    }
                }
                best.1
            })
            .collect();
    }
    let coords: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
    let tree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(&coords);
    queries
        .iter()
        .map(|q| tree.nearest_one::<SquaredEuclidean>(&[q.x, q.y, q.z]).item as usize)
        .collect()
}

/// A frame's objects posed in the camera, with the lookups every judged grasp needs.
struct PosedFrame<'a> {
    scene: &'a FrameScene,
    /// Sampled model points of each object, camera frame.
    posed: Vec<Vec<Point3<f64>>>,
    /// All posed model points, concatenated.
    all: Vec<Point3<f64>>,
    /// Index into `posed` of each point of `all`.
    owner: Vec<usize>,
}

impl<'a> PosedFrame<'a> {
    fn new(scene: &'a FrameScene) -> Self {
        let posed: Vec<Vec<Point3<f64>>> = scene
            .objects
            .iter()
            .zip(&scene.poses)
            .map(|(o, t)| transform_points(&o.points, t))
            .collect();
        let all: Vec<Point3<f64>> = posed.iter().flatten().copied().collect();
        let owner: Vec<usize> = posed
            .iter()
            .enumerate()
            .flat_map(|(i, p)| std::iter::repeat_n(i, p.len()))
            .collect();
        Self {
            scene,
            posed,
            all,
            owner,
        }
    }

    /// Rows of `grasps` per object: each goes to the object owning the nearest model point to its
    /// grasp point (no distance cap); rows stay in order.
    fn assign(&self, grasps: &[Grasp]) -> Vec<Vec<usize>> {
        let mut per_object: Vec<Vec<usize>> = vec![Vec::new(); self.posed.len()];
        if self.all.is_empty() {
            return per_object;
        }
        let queries: Vec<Point3<f64>> = grasps.iter().map(|g| g.translation).collect();
        for (row, i) in nearest_points(&self.all, &queries).into_iter().enumerate() {
            per_object[self.owner[i]].push(row);
        }
        per_object
    }

    /// Collision / emptiness check against the scene around object `i`, then force closure.
    fn judge(&self, i: usize, grasps: &[Grasp], options: &EvalOptions) -> Vec<EvaluatedGrasp> {
        if grasps.is_empty() {
            return Vec::new();
        }
        let scene_points = self.all.iter().chain(&self.scene.table);
        let workspace = crop_to_box(scene_points, &self.posed[i], WORKSPACE_MARGIN_M);
        let object = &self.scene.objects[i];
        let pose = &self.scene.poses[i];
        // graspnetAPI inverts the float32 pose with `np.linalg.inv`, which stays float32: the f64
        // inverse rounded to f32 (identical on 2000 random poses), so the jaw centre moves into the
        // object frame as it does there (a difference of ~2e-8 m flips edge contacts).
        let inverse = pose
            .try_inverse()
            .unwrap_or_else(Matrix4::identity)
            .map(|v| f64::from(v as f32));
        grasps
            .iter()
            .map(|g| {
                let check = options.gripper.check(g, &workspace);
                let score = if check.failed() {
                    FAILED_SCORE
                } else {
                    object_frame_score(g, object, pose, &inverse, options)
                };
                EvaluatedGrasp {
                    grasp: *g,
                    object: i,
                    score,
                    collision: check.failed(),
                    empty: check.empty,
                }
            })
            .collect()
    }
}

/// Evaluates one frame's predictions.
pub fn evaluate_frame(
    predictions: &GraspGroup,
    scene: &FrameScene,
    options: &EvalOptions,
) -> FrameEval {
    let mut group = predictions.clone();
    group.clip_widths(WIDTH_RANGE_M.0, WIDTH_RANGE_M.1);
    let group = group.nms(
        mmgrasp_geometry::group::NMS_TRANSLATION_M,
        mmgrasp_geometry::group::NMS_ROTATION_DEG.to_radians(),
    );
    let frame = PosedFrame::new(scene);

    // Assign, keep each object's ten best, then pool: keep those scoring at least the 50th best.
    let mut per_object: Vec<Vec<Grasp>> = frame
        .assign(&group.grasps)
        .into_iter()
        .map(|rows| rows.into_iter().map(|r| group.grasps[r]).collect())
        .collect();
    for list in &mut per_object {
        // graspnetAPI's `sort_by_score`: numpy's (unstable) argsort, reversed.
        let scores: Vec<f64> = list.iter().map(|g| g.score).collect();
        *list = numpy_argsort(&scores)
            .into_iter()
            .rev()
            .take(TOP_PER_OBJECT)
            .map(|i| list[i])
            .collect();
    }
    let mut pooled: Vec<f64> = per_object.iter().flatten().map(|g| g.score).collect();
    if pooled.is_empty() {
        return FrameEval {
            grasps: Vec::new(),
            precision: PrecisionMatrix::default(),
        };
    }
    pooled.sort_by(|a, b| b.total_cmp(a));
    let min_score = pooled[(TOP_K - 1).min(pooled.len() - 1)];
    for list in &mut per_object {
        list.retain(|g| g.score >= min_score);
    }

    let evaluated: Vec<EvaluatedGrasp> = per_object
        .iter()
        .enumerate()
        .flat_map(|(i, grasps)| frame.judge(i, grasps, options))
        .collect();
    // `eval_scene` ranks the frame's grasps with `np.argsort(-confidence)`.
    let negated: Vec<f64> = evaluated.iter().map(|e| -e.grasp.score).collect();
    let evaluated: Vec<EvaluatedGrasp> = numpy_argsort(&negated)
        .into_iter()
        .map(|i| evaluated[i])
        .collect();
    let scores: Vec<f64> = evaluated.iter().map(|e| e.score).collect();
    FrameEval {
        grasps: evaluated,
        precision: PrecisionMatrix::from_ranked_scores(&scores),
    }
}

/// Every grasp judged on its own, in input order: widths clipped, assigned to its nearest object,
/// collision and emptiness check, force closure, with no NMS and no top-K, so that no grasp is left
/// out. Each result is what [`grasp_quality`] gives for that grasp.
pub fn judge_each_grasp(
    predictions: &GraspGroup,
    scene: &FrameScene,
    options: &EvalOptions,
) -> Vec<EvaluatedGrasp> {
    let mut group = predictions.clone();
    group.clip_widths(WIDTH_RANGE_M.0, WIDTH_RANGE_M.1);
    let frame = PosedFrame::new(scene);
    let mut out: Vec<Option<EvaluatedGrasp>> = vec![None; group.len()];
    for (i, rows) in frame.assign(&group.grasps).into_iter().enumerate() {
        let grasps: Vec<Grasp> = rows.iter().map(|&r| group.grasps[r]).collect();
        for (row, e) in rows.into_iter().zip(frame.judge(i, &grasps, options)) {
            out[row] = Some(e);
        }
    }
    out.into_iter().flatten().collect()
}

/// One grasp judged alone by the protocol (assigned to its nearest object, collision and emptiness
/// check, force closure): the smallest friction coefficient that holds it, or -1 when it collides,
/// is empty or holds at no coefficient. A grasp "succeeds at μ" when `0 < quality ≤ μ`.
pub fn grasp_quality(grasp: &Grasp, scene: &FrameScene, options: &EvalOptions) -> f64 {
    judge_each_grasp(&GraspGroup::new(vec![*grasp]), scene, options)
        .first()
        .map_or(FAILED_SCORE, |e| e.score)
}

/// Scene points strictly inside the box of `model` grown by `margin`.
fn crop_to_box<'p>(
    points: impl Iterator<Item = &'p Point3<f64>>,
    model: &[Point3<f64>],
    margin: f64,
) -> Vec<Point3<f64>> {
    let Some(first) = model.first() else {
        return Vec::new();
    };
    let (mut lo, mut hi) = (first.coords, first.coords);
    for p in model {
        lo = lo.inf(&p.coords);
        hi = hi.sup(&p.coords);
    }
    let lo = lo - Vector3::repeat(margin);
    let hi = hi + Vector3::repeat(margin);
    points
        .filter(|p| (0..3).all(|a| p[a] > lo[a] && p[a] < hi[a]))
        .copied()
        .collect()
}

/// Force-closure score of a camera-frame grasp on its object: the jaw centre and closing axis are moved
/// into the object frame as graspnetAPI does before handing them to dex-net.
fn object_frame_score(
    g: &Grasp,
    object: &EvalObject,
    pose: &Matrix4<f64>,
    inverse: &Matrix4<f64>,
    options: &EvalOptions,
) -> f64 {
    let center = transform_point(&g.jaw_center(), inverse);
    let r_obj = pose.fixed_view::<3, 3>(0, 0).transpose() * g.rotation;
    let Some(axis) = Unit::try_new(r_obj.column(1).into_owned(), 0.0) else {
        return FAILED_SCORE;
    };
    grasp_friction_score(&object.sdf, &center, &axis, g.width, options.contact)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kd_tree_and_scan_agree() {
        let pts: Vec<Point3<f64>> = (0..700)
            .map(|i| {
                let t = i as f64 * 0.37;
                Point3::new(t.sin() * 0.2, (1.3 * t).cos() * 0.2, (0.7 * t).sin() * 0.1)
            })
            .collect();
        let queries: Vec<Point3<f64>> = (0..400)
            .map(|i| {
                let t = i as f64 * 1.11;
                Point3::new(t.cos() * 0.25, t.sin() * 0.25, (0.3 * t).cos() * 0.1)
            })
            .collect();
        assert!(pts.len() * queries.len() > BRUTE_FORCE_PAIRS);
        let tree = nearest_points(&pts, &queries);
        let scan: Vec<usize> = queries
            .iter()
            .map(|q| nearest_points(&pts, std::slice::from_ref(q))[0])
            .collect();
        assert_eq!(tree, scan);
    }
}
