//! Stage-1 training samples from a dataset in the GraspNet layout: the observed cloud of a frame with
//! per-point objectness and graspness, and per-seed view / rotation / depth / width / score / tolerance
//! targets read off the object labels and the scene's collision labels.

use std::collections::HashMap;
use std::sync::Arc;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use mmgrasp_data::camera::{depth_to_cloud, GRASPNET_FACTOR_DEPTH};
use mmgrasp_data::image::{read_depth, read_label};
use mmgrasp_data::labels::{
    label_index, read_collision_labels, read_object_labels, ObjectLabels, PER_POINT,
};
use mmgrasp_data::{Camera, DataError, GraspNetRoot};
use mmgrasp_geometry::views::{
    angle_of, approach_to_rotation, ViewGrid, DEPTHS_M, NUM_ANGLES, NUM_VIEWS,
};
use mmgrasp_geometry::{Grasp, Matrix3, Point3, Vector3};

use crate::input::input_indices;

/// A seed farther than this from every label point of its object gets no grasp target, m.
pub const LABEL_MATCH_M: f64 = 0.02;
/// A predicted grasp is matched to a label when a label point lies this close to its translation, m
/// (the width metric; [`SampleReader::matched_label`]).
pub const WIDTH_MATCH_M: f64 = 0.01;
/// GraspNet's label confidence: 1.1 - μ.
pub fn label_score(mu: f32) -> f32 {
    1.1 - mu
}

/// The friction range of the labels, (smallest, largest) μ.
pub const LABEL_MU_RANGE: (f32, f32) = (0.1, 1.2);
/// A cell counts towards GSNet's view graspness when it holds at μ this low or lower.
pub const VIEW_GRASPNESS_MU: f32 = 0.6;

/// GSNet's score target: μ mapped to [0, 1] on a log scale, `ln(μ_max / μ) / ln(μ_max / μ_min)`
/// (1 at μ = 0.1, 0 at μ = 1.2), so the grasps that hold at low friction, which decide AP0.4, are
/// told apart more finely than 1.1 - μ does, and no valid label scores below an invalid one (1.1 - μ
/// is -0.1 at μ = 1.2).
pub fn log_label_score(mu: f32) -> f32 {
    let (lo, hi) = LABEL_MU_RANGE;
    ((hi / mu.clamp(lo, hi)).ln() / (hi / lo).ln()).clamp(0.0, 1.0)
}

/// One object of a frame with its labels in the camera frame.
#[derive(Debug, Clone)]
pub struct FrameObject {
    /// Library id.
    pub object_id: u32,
    /// Object → camera rotation.
    pub rotation: Matrix3<f64>,
    /// Labels (object frame).
    pub labels: Arc<ObjectLabels>,
    /// Collision-free mask of every label grasp in this scene.
    pub free: Arc<Vec<bool>>,
    /// Label points in the camera frame.
    pub points_cam: Vec<Point3<f64>>,
    /// Per label point: the quality (max label score over angles and depths) of each object-frame view.
    pub view_quality: Vec<[f32; NUM_VIEWS]>,
    /// Per label point: the fraction of the 48 (angle, depth) cells of each object-frame view that
    /// are collision-free and hold at μ ≤ [`VIEW_GRASPNESS_MU`] (GSNet's view graspness).
    pub view_fraction: Vec<[f32; NUM_VIEWS]>,
    /// Per label point: graspness, the fraction of its grasps that are good and collision-free.
    pub graspness: Vec<f32>,
}

/// A training sample.
#[derive(Debug, Clone)]
pub struct Sample {
    /// Cloud, camera frame.
    pub points: Vec<Point3<f64>>,
    /// Per point: index into `objects`, or `None` for the table / background.
    pub owner: Vec<Option<usize>>,
    /// Per point graspness target.
    pub graspness: Vec<f32>,
    /// Per point: distance to the nearest label point of its object, m (infinite for the background).
    pub label_distance: Vec<f32>,
    /// Objects of the frame.
    pub objects: Vec<FrameObject>,
}

/// Targets of one seed whose approach is fixed.
#[derive(Debug, Clone, PartialEq)]
pub struct SeedTarget {
    /// Best camera-frame view index.
    pub view: usize,
    /// Score per (angle, depth) `[12 * 4]`, 0 where no good collision-free label exists.
    pub score: Vec<f32>,
    /// Width per (angle, depth), m.
    pub width: Vec<f32>,
    /// Tolerance per (angle, depth), rad.
    pub tolerance: Vec<f32>,
}

type LabelCache = HashMap<u32, Arc<ObjectLabels>>;

/// Reads frames of a dataset as samples, caching object labels.
pub struct SampleReader {
    root: GraspNetRoot,
    camera: Camera,
    grid: ViewGrid,
    labels: std::sync::Mutex<LabelCache>,
}

impl SampleReader {
    /// Reader for a dataset root.
    pub fn new(root: &std::path::Path, camera: Camera) -> Self {
        Self {
            root: GraspNetRoot::new(root),
            camera,
            grid: ViewGrid::default(),
            labels: std::sync::Mutex::new(HashMap::new()),
        }
    }

    /// The view grid.
    pub fn grid(&self) -> &ViewGrid {
        &self.grid
    }

    fn labels(&self, id: u32) -> Result<Arc<ObjectLabels>, DataError> {
        if let Some(l) = self.labels.lock().expect("label cache").get(&id) {
            return Ok(l.clone());
        }
        let l = Arc::new(read_object_labels(self.root.root(), id)?);
        self.labels
            .lock()
            .expect("label cache")
            .insert(id, l.clone());
        Ok(l)
    }

    /// Reads frame `frame` of `scene`: the input cloud of [`input_indices`] (workspace, at most
    /// `max_points` points drawn with `seed`) with its targets.
    pub fn read(
        &self,
        scene: u32,
        frame: usize,
        max_points: usize,
        seed: u64,
    ) -> Result<Sample, DataError> {
        let cam = self.camera;
        let k = self.root.intrinsics(scene, cam)?;
        let depth = read_depth(&self.root.frame_file(scene, cam, "depth", frame, "png"))?;
        let label = read_label(&self.root.frame_file(scene, cam, "label", frame, "png"))?;
        let full = depth_to_cloud(&depth, &k, GRASPNET_FACTOR_DEPTH);
        let xyz: Vec<Point3<f64>> = full.iter().map(|(_, p)| *p).collect();
        let cloud: Vec<(usize, Point3<f64>)> = input_indices(&xyz, max_points, seed)
            .into_iter()
            .map(|i| full[i])
            .collect();
        let annotation = self.root.annotation(scene, cam, frame)?;
        let collisions = read_collision_labels(self.root.root(), scene)?;
        if collisions.len() != annotation.len() {
            return Err(DataError::format(
                self.root.collision_label_path(scene),
                format!(
                    "{} objects' collision labels for {} annotated objects",
                    collisions.len(),
                    annotation.len()
                ),
            ));
        }
        let mut objects = Vec::with_capacity(annotation.len());
        for (a, coll) in annotation.iter().zip(&collisions) {
            let labels = self.labels(a.object_id)?;
            if coll.len() != labels.mu.len() {
                return Err(DataError::format(
                    self.root.collision_label_path(scene),
                    format!(
                        "object {}: collision labels do not match its labels",
                        a.object_id
                    ),
                ));
            }
            let free: Vec<bool> = coll.iter().map(|c| !c).collect();
            let rotation = a.pose.fixed_view::<3, 3>(0, 0).into_owned();
            let t = Vector3::new(a.pose[(0, 3)], a.pose[(1, 3)], a.pose[(2, 3)]);
            let points_cam = labels
                .points
                .iter()
                .map(|p| Point3::from(rotation * p.coords + t))
                .collect();
            let np = labels.points.len();
            let mut view_quality = vec![[0f32; NUM_VIEWS]; np];
            let mut view_fraction = vec![[0f32; NUM_VIEWS]; np];
            let mut graspness = vec![0f32; np];
            let cells = (NUM_ANGLES * DEPTHS_M.len()) as f32;
            for (p, ((vq, vf), g)) in view_quality
                .iter_mut()
                .zip(view_fraction.iter_mut())
                .zip(graspness.iter_mut())
                .enumerate()
            {
                let mut good = 0usize;
                for (v, (q, f)) in vq.iter_mut().zip(vf.iter_mut()).enumerate() {
                    let mut in_view = 0usize;
                    for a in 0..NUM_ANGLES {
                        for d in 0..DEPTHS_M.len() {
                            let idx = label_index(p, v, a, d);
                            if labels.mu[idx] > 0.0 && free[idx] {
                                *q = q.max(label_score(labels.mu[idx]));
                                good += 1;
                                if labels.mu[idx] <= VIEW_GRASPNESS_MU {
                                    in_view += 1;
                                }
                            }
                        }
                    }
                    *f = in_view as f32 / cells;
                }
                *g = good as f32 / PER_POINT as f32;
            }
            // Graspness as a fraction is tiny; normalise per object so its best point reads 1.
            let max = graspness.iter().copied().fold(0.0f32, f32::max);
            if max > 0.0 {
                graspness.iter_mut().for_each(|g| *g /= max);
            }
            objects.push(FrameObject {
                object_id: a.object_id,
                rotation,
                labels,
                free: Arc::new(free),
                points_cam,
                view_quality,
                view_fraction,
                graspness,
            });
        }
        let by_id: HashMap<u32, usize> = objects
            .iter()
            .enumerate()
            .map(|(i, o)| (o.object_id, i))
            .collect();
        let trees: Vec<ImmutableKdTree<f64, 3>> = objects
            .iter()
            .map(|o| {
                ImmutableKdTree::new_from_slice(
                    &o.points_cam
                        .iter()
                        .map(|p| [p.x, p.y, p.z])
                        .collect::<Vec<_>>(),
                )
            })
            .collect();
        let mut points = Vec::with_capacity(cloud.len());
        let mut owner = Vec::with_capacity(cloud.len());
        let mut graspness = Vec::with_capacity(cloud.len());
        let mut label_distance = Vec::with_capacity(cloud.len());
        for (pix, p) in cloud {
            let l = label.data[pix];
            let o = if l > 0 {
                by_id.get(&(u32::from(l) - 1)).copied()
            } else {
                None
            };
            let (g, dist) = o.map_or((0.0, f32::INFINITY), |o| {
                let nn = trees[o].nearest_one::<SquaredEuclidean>(&[p.x, p.y, p.z]);
                let dist = nn.distance.sqrt();
                let g = if dist < LABEL_MATCH_M {
                    objects[o].graspness[nn.item as usize]
                } else {
                    0.0
                };
                (g, dist as f32)
            });
            points.push(p);
            owner.push(o);
            graspness.push(g);
            label_distance.push(dist);
        }
        Ok(Sample {
            points,
            owner,
            graspness,
            label_distance,
            objects,
        })
    }

    /// The nearest label point of a seed's object, if within [`LABEL_MATCH_M`].
    pub fn label_point(&self, sample: &Sample, seed: usize) -> Option<(usize, usize)> {
        let o = sample.owner[seed]?;
        let p = sample.points[seed];
        let obj = &sample.objects[o];
        let (i, d) = obj
            .points_cam
            .iter()
            .enumerate()
            .map(|(i, q)| (i, (q - p).norm()))
            .min_by(|a, b| a.1.total_cmp(&b.1))?;
        (d < LABEL_MATCH_M).then_some((o, i))
    }

    /// The best camera-frame view of a seed (its label point's best object view, rotated into the
    /// camera), if it has a good label at all: best by the view's quality (its best grasp) or, with
    /// `by_fraction`, by its view graspness (the fraction of its cells that hold).
    pub fn best_view(&self, sample: &Sample, seed: usize, by_fraction: bool) -> Option<usize> {
        let (o, lp) = self.label_point(sample, seed)?;
        let obj = &sample.objects[o];
        let per_view = if by_fraction {
            &obj.view_fraction[lp]
        } else {
            &obj.view_quality[lp]
        };
        let (v, q) = per_view
            .iter()
            .enumerate()
            .fold((0, 0f32), |b, (v, &q)| if q > b.1 { (v, q) } else { b });
        if q <= 0.0 {
            return None;
        }
        let dir = obj.rotation * self.grid.views()[v];
        Some(self.grid.nearest_view(&nalgebra::Unit::new_normalize(-dir)))
    }

    /// Per object of the sample: the object-frame view nearest to each camera-frame view's approach.
    pub fn view_maps(&self, sample: &Sample) -> Vec<Vec<usize>> {
        sample
            .objects
            .iter()
            .map(|o| {
                self.grid
                    .views()
                    .iter()
                    .map(|v| {
                        let a = o.rotation.transpose() * -v;
                        self.grid.nearest_view(&nalgebra::Unit::new_normalize(a))
                    })
                    .collect()
            })
            .collect()
    }

    /// View-score target of a seed `[300]`: for each camera-frame view, the quality of the best good
    /// collision-free label along it at the seed's label point (0 where none); with `by_fraction`,
    /// GSNet's view graspness instead (the fraction of the view's cells that are good and free),
    /// scaled so the seed's best view reads 1 (GSNet normalises it per point the same way). `maps`
    /// from [`Self::view_maps`].
    pub fn view_target(
        &self,
        sample: &Sample,
        maps: &[Vec<usize>],
        seed: usize,
        by_fraction: bool,
    ) -> Option<Vec<f32>> {
        let (o, lp) = self.label_point(sample, seed)?;
        let obj = &sample.objects[o];
        if !by_fraction {
            let q = &obj.view_quality[lp];
            return Some(maps[o].iter().map(|&v| q[v]).collect());
        }
        let f = &obj.view_fraction[lp];
        let max = f.iter().copied().fold(0.0f32, f32::max);
        let scale = if max > 0.0 { 1.0 / max } else { 0.0 };
        Some(maps[o].iter().map(|&v| f[v] * scale).collect())
    }

    /// The label a predicted grasp (camera frame) is matched to: the nearest label point of any
    /// object within [`WIDTH_MATCH_M`] of its translation, and there the label cell nearest to its
    /// rotation and depth, if that cell is good (valid and collision-free). Returns the label's
    /// width, m, and μ.
    pub fn matched_label(&self, objects: &[FrameObject], grasp: &Grasp) -> Option<(f32, f32)> {
        let (o, lp, d) = objects
            .iter()
            .enumerate()
            .flat_map(|(o, obj)| {
                obj.points_cam
                    .iter()
                    .enumerate()
                    .map(move |(i, q)| (o, i, (q - grasp.translation).norm()))
            })
            .min_by(|a, b| a.2.total_cmp(&b.2))?;
        if d >= WIDTH_MATCH_M {
            return None;
        }
        let obj = &objects[o];
        let cell = self
            .grid
            .nearest_param(&(obj.rotation.transpose() * grasp.rotation), grasp.depth);
        let idx = label_index(lp, cell.view, cell.angle, cell.depth);
        (obj.labels.mu[idx] > 0.0 && obj.free[idx])
            .then(|| (obj.labels.width[idx], obj.labels.mu[idx]))
    }

    /// Head targets of a seed grouped along `approach` (camera frame): each camera-frame (angle, depth)
    /// cell is mapped to the nearest object-frame label cell of the seed's label point; its score is
    /// 1.1 - μ, or with `log_scores` [`log_label_score`].
    pub fn seed_target(
        &self,
        sample: &Sample,
        seed: usize,
        approach: &Vector3<f64>,
        log_scores: bool,
    ) -> Option<SeedTarget> {
        let (o, lp) = self.label_point(sample, seed)?;
        let obj = &sample.objects[o];
        let view = self
            .grid
            .nearest_view(&nalgebra::Unit::new_normalize(*approach));
        let cells = NUM_ANGLES * DEPTHS_M.len();
        let (mut score, mut width, mut tolerance) =
            (vec![0f32; cells], vec![0f32; cells], vec![0f32; cells]);
        for a in 0..NUM_ANGLES {
            let r_obj = obj.rotation.transpose() * approach_to_rotation(approach, angle_of(a));
            for (d, &depth) in DEPTHS_M.iter().enumerate() {
                let cell = self.grid.nearest_param(&r_obj, depth);
                let idx = label_index(lp, cell.view, cell.angle, cell.depth);
                if obj.labels.mu[idx] > 0.0 && obj.free[idx] {
                    let c = a * DEPTHS_M.len() + d;
                    let mu = obj.labels.mu[idx];
                    score[c] = if log_scores {
                        log_label_score(mu)
                    } else {
                        label_score(mu)
                    };
                    width[c] = obj.labels.width[idx];
                    tolerance[c] = obj.labels.tolerance.get(idx).copied().unwrap_or(0.0);
                }
            }
        }
        Some(SeedTarget {
            view,
            score,
            width,
            tolerance,
        })
    }
}
