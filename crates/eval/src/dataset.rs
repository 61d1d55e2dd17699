//! Whole-dataset evaluation: scenes in the GraspNet layout, predictions in a graspnetAPI dump.
//!
//! Frames run in parallel (rayon); each finished scene is cached as JSON next to the dump, keyed by a
//! fingerprint of the options and of every prediction file's size and mtime, so an interrupted run
//! resumes and a changed dump is re-evaluated.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use indicatif::{ProgressBar, ProgressStyle};
use mmgrasp_data::layout::dump_path;
use mmgrasp_data::mesh::read_ply;
use mmgrasp_data::{Camera, DataError, GraspNetRoot};
use mmgrasp_geometry::{GraspGroup, Sdf};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::aggregate::{ApSummary, Split};
use crate::frame::{evaluate_frame, judge_each_grasp, EvalObject, FrameScene};
use crate::judged::{write_grasp_log, GraspLog, Judged, JudgedGrasp};
use crate::precision::PrecisionMatrix;
use crate::protocol::EvalOptions;
use mmgrasp_geometry::table::table_in_camera;

/// Bumped whenever cached results would no longer be valid.
const CACHE_VERSION: u32 = 1;

/// What to evaluate.
#[derive(Debug, Clone)]
pub struct EvalRequest {
    /// Dataset root (GraspNet layout).
    pub root: PathBuf,
    /// Dump folder: `scene_%04d/<camera>/%04d.npy`.
    pub dump: PathBuf,
    /// Which camera's frames.
    pub camera: Camera,
    /// Scene ids.
    pub scenes: Vec<u32>,
    /// Protocol options.
    pub options: EvalOptions,
    /// Where finished scenes are cached; `None` disables the cache.
    pub cache_dir: Option<PathBuf>,
    /// Show a progress bar on stderr.
    pub progress: bool,
    /// Write every judged grasp here (the scene cache is then not read: its files hold no grasps).
    pub grasp_log: Option<GraspLog>,
}

/// Errors of a dataset evaluation.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A dataset or prediction file is unreadable or malformed.
    #[error(transparent)]
    Data(#[from] DataError),
    /// The dataset contradicts itself.
    #[error("scene {scene}: {message}")]
    Scene {
        /// Scene id.
        scene: u32,
        /// What is wrong.
        message: String,
    },
}

/// AP of one frame.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct FrameReport {
    /// Frame index.
    pub frame: usize,
    /// Its AP figures, %.
    #[serde(flatten)]
    pub summary: ApSummary,
}

/// AP of one scene and its frames.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SceneReport {
    /// Scene id.
    pub scene: u32,
    /// Mean over its frames, %.
    #[serde(flatten)]
    pub summary: ApSummary,
    /// Per frame.
    pub frames: Vec<FrameReport>,
    /// Frames whose prediction file was missing or empty (scored zero).
    #[serde(skip)]
    pub missing_predictions: usize,
    /// Precision matrices, for aggregation.
    #[serde(skip)]
    pub precision: Vec<PrecisionMatrix>,
    /// The judged grasps, when a grasp log was asked for.
    #[serde(skip)]
    pub grasps: Vec<JudgedGrasp>,
}

/// The result of a dataset evaluation.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct DatasetEval {
    /// Per split present, and "all", %.
    pub splits: BTreeMap<String, ApSummary>,
    /// Per scene.
    pub scenes: Vec<SceneReport>,
}

#[derive(Serialize, Deserialize)]
struct SceneCache {
    version: u32,
    fingerprint: String,
    missing_predictions: usize,
    frames: Vec<PrecisionMatrix>,
}

/// Loaded object models, shared across scenes (and threads).
#[derive(Default)]
pub struct ModelCache {
    models: Mutex<HashMap<u32, Arc<EvalObject>>>,
}

impl ModelCache {
    /// Object `id` of `root`, read (PLY points, SDF) on first use.
    pub fn get(
        &self,
        root: &GraspNetRoot,
        id: u32,
        options: &EvalOptions,
    ) -> Result<Arc<EvalObject>, DataError> {
        if let Some(m) = self.models.lock().expect("model cache poisoned").get(&id) {
            return Ok(m.clone());
        }
        let dir = root.model_dir(id);
        let points = read_ply(&dir.join("nontextured.ply"))?.vertices;
        let sdf = Sdf::read_text(&dir.join("textured.sdf"), options.out_of_grid)?;
        let obj = Arc::new(EvalObject::from_model_points(id, &points, sdf));
        self.models
            .lock()
            .expect("model cache poisoned")
            .insert(id, obj.clone());
        Ok(obj)
    }
}

fn fingerprint(req: &EvalRequest, scene: u32, frames: usize) -> String {
    use std::hash::{DefaultHasher, Hash, Hasher};
    let mut h = DefaultHasher::new();
    format!("{:?}{}{}", req.options, req.camera, CACHE_VERSION).hash(&mut h);
    for f in 0..frames {
        let p = dump_path(&req.dump, scene, req.camera, f);
        if let Ok(m) = std::fs::metadata(&p) {
            m.len().hash(&mut h);
            m.modified().ok().hash(&mut h);
        }
    }
    format!("{frames}-{:016x}", h.finish())
}

fn cache_path(dir: &Path, camera: Camera, scene: u32) -> PathBuf {
    dir.join(camera.as_str())
        .join(format!("scene_{scene:04}.json"))
}

/// Reads a frame's predictions: `Ok(None)` when the file is missing or empty.
fn read_predictions(path: &Path) -> Result<Option<GraspGroup>, DataError> {
    if !path.exists() {
        tracing::warn!("{}: no prediction file, frame scores zero", path.display());
        return Ok(None);
    }
    let g = GraspGroup::read_npy(path)?;
    if g.is_empty() {
        tracing::warn!(
            "{}: empty prediction file, frame scores zero",
            path.display()
        );
        return Ok(None);
    }
    Ok(Some(g))
}

/// What frame `frame` of `scene` is evaluated against: the objects of the scene's first frame
/// (`objects`, from [`ModelCache::get`]) posed by this frame's annotation, and the table slab.
pub fn frame_scene(
    root: &GraspNetRoot,
    camera: Camera,
    scene: u32,
    frame: usize,
    objects: &[Arc<EvalObject>],
) -> Result<FrameScene, EvalError> {
    let camera_pose = root
        .camera_poses(scene, camera)?
        .get(frame)
        .copied()
        .ok_or_else(|| EvalError::Scene {
            scene,
            message: format!("frame {frame}: no camera pose"),
        })?;
    scene_of_frame(
        root,
        camera,
        scene,
        frame,
        objects,
        &camera_pose,
        &root.cam0_wrt_table(scene, camera)?,
    )
}

/// The objects of a scene (those annotated in its first frame), loaded through `models`.
pub fn scene_objects(
    root: &GraspNetRoot,
    camera: Camera,
    scene: u32,
    models: &ModelCache,
    options: &EvalOptions,
) -> Result<Vec<Arc<EvalObject>>, EvalError> {
    Ok(root
        .annotation(scene, camera, 0)?
        .par_iter()
        .map(|a| models.get(root, a.object_id, options))
        .collect::<Result<_, _>>()?)
}

fn scene_of_frame(
    root: &GraspNetRoot,
    camera: Camera,
    scene: u32,
    frame: usize,
    objects: &[Arc<EvalObject>],
    camera_pose: &mmgrasp_geometry::Matrix4<f64>,
    cam0_wrt_table: &mmgrasp_geometry::Matrix4<f64>,
) -> Result<FrameScene, EvalError> {
    let annotation = root.annotation(scene, camera, frame)?;
    let poses = objects
        .iter()
        .map(|o| {
            annotation.iter().find(|a| a.object_id == o.id).map(|a| a.pose).ok_or_else(|| EvalError::Scene {
                scene,
                message: format!("frame {frame}: object {} of frame 0 has no pose in this frame's annotation", o.id),
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let table = table_in_camera(cam0_wrt_table, camera_pose).ok_or_else(|| EvalError::Scene {
        scene,
        message: format!("frame {frame}: camera pose is singular"),
    })?;
    Ok(FrameScene {
        objects: objects.to_vec(),
        poses,
        table,
    })
}

/// What one frame gave: its precision, whether its predictions were missing, its logged grasps.
struct FrameOutcome {
    precision: PrecisionMatrix,
    missing: bool,
    grasps: Vec<JudgedGrasp>,
}

/// Evaluates one frame of a scene.
fn eval_dataset_frame(
    req: &EvalRequest,
    root: &GraspNetRoot,
    scene: u32,
    frame: usize,
    objects: &[Arc<EvalObject>],
    camera_pose: &mmgrasp_geometry::Matrix4<f64>,
    cam0_wrt_table: &mmgrasp_geometry::Matrix4<f64>,
) -> Result<FrameOutcome, EvalError> {
    let Some(predictions) = read_predictions(&dump_path(&req.dump, scene, req.camera, frame))?
    else {
        return Ok(FrameOutcome {
            precision: PrecisionMatrix::default(),
            missing: true,
            grasps: Vec::new(),
        });
    };
    let fs = scene_of_frame(
        root,
        req.camera,
        scene,
        frame,
        objects,
        camera_pose,
        cam0_wrt_table,
    )?;
    let ids: Vec<u32> = objects.iter().map(|o| o.id).collect();
    let judged = req.grasp_log.as_ref().map(|l| l.judged);
    if judged == Some(Judged::EachGrasp) {
        let grasps = judge_each_grasp(&predictions, &fs, &req.options)
            .iter()
            .enumerate()
            .map(|(row, e)| JudgedGrasp::new(scene, frame, Some(row), e, &ids))
            .collect();
        return Ok(FrameOutcome {
            precision: PrecisionMatrix::default(),
            missing: false,
            grasps,
        });
    }
    let eval = evaluate_frame(&predictions, &fs, &req.options);
    let grasps = match judged {
        Some(_) => eval
            .grasps
            .iter()
            .map(|e| JudgedGrasp::new(scene, frame, None, e, &ids))
            .collect(),
        None => Vec::new(),
    };
    Ok(FrameOutcome {
        precision: eval.precision,
        missing: false,
        grasps,
    })
}

fn eval_scene(
    req: &EvalRequest,
    root: &GraspNetRoot,
    models: &ModelCache,
    scene: u32,
    bar: &ProgressBar,
) -> Result<SceneReport, EvalError> {
    let camera_poses = root.camera_poses(scene, req.camera)?;
    let frames = camera_poses.len();
    let key = fingerprint(req, scene, frames);
    let cached = req
        .cache_dir
        .as_ref()
        .map(|d| cache_path(d, req.camera, scene));
    if let Some(path) = cached.as_ref().filter(|_| req.grasp_log.is_none()) {
        if let Some(c) = std::fs::read(path)
            .ok()
            .and_then(|b| serde_json::from_slice::<SceneCache>(&b).ok())
        {
            if c.version == CACHE_VERSION && c.fingerprint == key && c.frames.len() == frames {
                bar.inc(frames as u64);
                return Ok(report(scene, c.frames, c.missing_predictions, Vec::new()));
            }
        }
    }
    let cam0_wrt_table = root.cam0_wrt_table(scene, req.camera)?;
    let objects = scene_objects(root, req.camera, scene, models, &req.options)?;
    let results: Vec<FrameOutcome> = (0..frames)
        .into_par_iter()
        .map(|f| {
            let r = eval_dataset_frame(
                req,
                root,
                scene,
                f,
                &objects,
                &camera_poses[f],
                &cam0_wrt_table,
            );
            bar.inc(1);
            r
        })
        .collect::<Result<_, _>>()?;
    let missing = results.iter().filter(|r| r.missing).count();
    let mut precision = Vec::with_capacity(frames);
    let mut grasps = Vec::new();
    for r in results {
        precision.push(r.precision);
        grasps.extend(r.grasps);
    }
    let each_grasp = req.grasp_log.as_ref().map(|l| l.judged) == Some(Judged::EachGrasp);
    if let Some(path) = cached.as_ref().filter(|_| !each_grasp) {
        let c = SceneCache {
            version: CACHE_VERSION,
            fingerprint: key,
            missing_predictions: missing,
            frames: precision.clone(),
        };
        write_cache(path, &c).map_err(|e| DataError::io(path, e))?;
    }
    Ok(report(scene, precision, missing, grasps))
}

fn write_cache(path: &Path, c: &SceneCache) -> std::io::Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, serde_json::to_vec(c).map_err(std::io::Error::other)?)?;
    std::fs::rename(tmp, path)
}

fn report(
    scene: u32,
    precision: Vec<PrecisionMatrix>,
    missing: usize,
    grasps: Vec<JudgedGrasp>,
) -> SceneReport {
    let frames = precision
        .iter()
        .enumerate()
        .map(|(frame, m)| FrameReport {
            frame,
            summary: ApSummary::of_frames([m]),
        })
        .collect();
    SceneReport {
        scene,
        summary: ApSummary::of_frames(&precision),
        frames,
        missing_predictions: missing,
        precision,
        grasps,
    }
}

/// Evaluates every requested scene and aggregates AP per split.
pub fn evaluate_dataset(req: &EvalRequest) -> Result<DatasetEval, EvalError> {
    let root = GraspNetRoot::new(&req.root);
    let models = ModelCache::default();
    let mut total = 0u64;
    for &s in &req.scenes {
        total += root.frame_count(s, req.camera)? as u64;
    }
    let bar = if req.progress {
        ProgressBar::new(total)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} frames ({per_sec}, eta {eta}) {msg}",
        )
        .expect("static template")
        .progress_chars("=> "),
    );
    let mut scenes = Vec::with_capacity(req.scenes.len());
    for &s in &req.scenes {
        bar.set_message(format!("scene {s:04}"));
        scenes.push(eval_scene(req, &root, &models, s, &bar)?);
    }
    bar.finish_and_clear();
    if let Some(log) = &req.grasp_log {
        let grasps = scenes.iter().flat_map(|s| &s.grasps);
        write_grasp_log(&log.path, grasps).map_err(|e| DataError::io(&log.path, e))?;
    }
    Ok(aggregate(scenes))
}

/// AP per split (for the splits that have scenes) and over everything ("all").
pub fn aggregate(scenes: Vec<SceneReport>) -> DatasetEval {
    let mut splits = BTreeMap::new();
    for split in Split::ALL {
        let frames: Vec<&PrecisionMatrix> = scenes
            .iter()
            .filter(|s| Split::of_scene(s.scene) == Some(split))
            .flat_map(|s| &s.precision)
            .collect();
        if !frames.is_empty() {
            splits.insert(split.name().to_string(), ApSummary::of_frames(frames));
        }
    }
    splits.insert(
        "all".into(),
        ApSummary::of_frames(scenes.iter().flat_map(|s| &s.precision)),
    );
    DatasetEval { splits, scenes }
}

impl DatasetEval {
    /// The AP table as text.
    pub fn table(&self) -> String {
        let frames: usize = self.scenes.iter().map(|s| s.frames.len()).sum();
        let missing: usize = self.scenes.iter().map(|s| s.missing_predictions).sum();
        let mut s = format!(
            "{} scenes, {frames} frames ({missing} without predictions)\n",
            self.scenes.len()
        );
        s += &format!("{:<8} {:>8} {:>8} {:>8}\n", "split", "AP", "AP0.8", "AP0.4");
        let order = ["seen", "similar", "novel", "all"];
        for name in order {
            if let Some(a) = self.splits.get(name) {
                s += &format!(
                    "{name:<8} {:>8.3} {:>8.3} {:>8.3}\n",
                    a.ap, a.ap_08, a.ap_04
                );
            }
        }
        s
    }
}
