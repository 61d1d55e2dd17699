//! Stage-2 samples from a dataset with labels: per frame the frozen features (image tokens, boxes, the
//! geometric branch's K candidates and the object each lies on), per instruction its token features,
//! its correct targets and the expert's choice (the best-scored candidate on a correct target).
//!
//! The candidate's object is read from the frame's label image at the pixel of its grasp point, the
//! instructions are generated from the scene's objects (positions from the frame's annotation, in the
//! table frame) by `mmgrasp_synth::instructions`.

use std::collections::HashMap;
use std::path::Path;

use candle_core::{Device, Tensor};
use mmgrasp_data::camera::{depth_to_cloud, GRASPNET_FACTOR_DEPTH};
use mmgrasp_data::image::{read_depth, read_label, read_rgb, LabelImage};
use mmgrasp_data::{Camera, GraspNetRoot, Intrinsics};
use mmgrasp_geometry::Point3;
use mmgrasp_net::model::GeometricBranch;
use mmgrasp_synth::instructions::{instructions_for, Instruction, ObjectFacts, Phrasing};
use mmgrasp_synth::objects::ObjectLibrary;

use crate::boxes::{ObjectBox, BOX_FEATURES};
use crate::error::{Error, Result};
use crate::image_encoder::ImageEncoder;
use crate::pipeline::{scene_inputs, FrameSettings};
use crate::text::TextEncoder;

/// Default image size the encoder sees (width, height): multiples of 32 near the cameras' 16:9; the
/// map is 1/32 of it (7 x 12 tokens). 768 x 448 (14 x 24 tokens) grounded no better (32.4 % against
/// 33.1 %) at 4x the encoder's cost.
pub const IMAGE_INPUT: (usize, usize) = (384, 224);

/// The frozen per-frame inputs of the semantic branch.
#[derive(Debug, Clone)]
pub struct FrameFeatures {
    /// Scene and frame.
    pub scene: u32,
    pub frame: usize,
    /// Image tokens `[h·w, 1280]` and the map's (rows, columns).
    pub image: Tensor,
    pub grid: (usize, usize),
    /// Box features `[N_b, BOX_FEATURES]`.
    pub boxes: Tensor,
    /// The boxes' descriptors `[N_b, OBJECT_FEATURES]` (places in the table frame) and crop
    /// appearance `[N_b, 1280]`, the object reasoner's inputs.
    pub descriptors: Tensor,
    pub appearance: Tensor,
    /// Candidate features `[K, C]` and descriptors `[K, CANDIDATE_GEOMETRY]`.
    pub candidates: Tensor,
    pub geometry: Tensor,
    /// The object (library id) under each candidate's grasp point, None on the table.
    pub candidate_objects: Vec<Option<u32>>,
    /// The box (row of `boxes`) each candidate lies in.
    pub candidate_boxes: Vec<Option<usize>>,
    /// Each candidate's quality by the labels ([`mmgrasp_eval::grasp_quality`]: smallest friction
    /// coefficient that holds, -1 on failure); empty unless [`SampleSpec::label_quality`].
    pub candidate_quality: Vec<f64>,
    /// The candidates' grasps (camera frame), best first.
    pub grasps: mmgrasp_geometry::GraspGroup,
    /// The object (library id) most of each box's points show in the label image, None for the
    /// table or clutter; the cascaded baseline's training target.
    pub box_objects: Vec<Option<u32>>,
    /// Per box, the geometric branch's best grasp on that box alone (the cascaded baseline's
    /// second stage); empty unless [`SampleSpec::cascade`].
    pub box_grasps: Vec<Option<BoxGrasp>>,
}

/// The cascaded baseline's grasp on one box, judged by the labels.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BoxGrasp {
    /// GraspNet 17-column row, camera frame.
    pub row: Vec<f64>,
    /// The object under its grasp point.
    pub object: Option<u32>,
    /// [`mmgrasp_eval::grasp_quality`].
    pub quality: f64,
}

/// One instruction on one frame.
#[derive(Debug, Clone)]
pub struct Sample {
    /// Index into the frames.
    pub frame: usize,
    /// The instruction.
    pub instruction: Instruction,
    /// Its token features `[T, 384]`.
    pub text: Tensor,
    /// The expert's candidate, None when no candidate lies on a correct target.
    pub expert: Option<usize>,
}

/// Frames and samples of a set of scenes.
#[derive(Debug, Clone, Default)]
pub struct Stage2Data {
    pub frames: Vec<FrameFeatures>,
    pub samples: Vec<Sample>,
}

/// What to build.
#[derive(Debug, Clone)]
pub struct SampleSpec<'a> {
    pub root: &'a Path,
    pub camera: Camera,
    pub scenes: &'a [u32],
    /// Every `frame_stride`-th frame of each scene.
    pub frame_stride: usize,
    /// Candidates per frame (K).
    pub candidates: usize,
    /// Points of the geometric branch's input.
    pub points: usize,
    /// Which phrasings (the test set uses both, one sample each).
    pub phrasings: &'a [Phrasing],
    /// Image size the encoder sees (width, height), multiples of 32.
    pub image_size: (usize, usize),
    /// Judge every candidate by the labels (force closure, collision): the expert then takes the
    /// best-holding candidate on a correct target.
    pub label_quality: bool,
    /// Build the cascaded baseline's per-box grasps (for test sets; needs `label_quality`).
    pub cascade: bool,
    pub seed: u64,
    /// Touching objects split by colour (the reasoner's `colour_split`).
    pub colour_split: Option<f64>,
}

/// The expert's choice (eq. 8's y): among the candidates on a correct target, the one that holds at
/// the smallest friction coefficient by the labels (the best collision-free labelled grasp), ties
/// to the better geometric score; without a holding one (or without qualities), the best-scored
/// candidate on a correct target; None when no candidate is on one.
pub fn expert_choice(
    objects: &[Option<u32>],
    quality: &[f64],
    satisfied_by: &[u32],
) -> Option<usize> {
    let on: Vec<usize> = (0..objects.len())
        .filter(|&k| objects[k].is_some_and(|o| satisfied_by.contains(&o)))
        .collect();
    on.iter()
        .copied()
        .filter(|&k| quality.get(k).is_some_and(|&q| crate::stage2::succeeds(q)))
        .min_by(|&a, &b| quality[a].total_cmp(&quality[b]).then(a.cmp(&b)))
        .or(on.first().copied())
}

/// Margin (m) around a box's points that the cascaded baseline's geometric branch sees.
pub const BOX_CROP_MARGIN_M: f64 = 0.02;

/// The frozen encoders and the geometric branch, and what judges candidates by the labels.
pub struct Encoders<'a> {
    pub geometric: &'a GeometricBranch,
    pub text: &'a TextEncoder,
    pub image: &'a ImageEncoder,
    pub device: &'a Device,
    /// Object models for [`SampleSpec::label_quality`].
    pub models: mmgrasp_eval::ModelCache,
    /// The protocol's options for it.
    pub eval: mmgrasp_eval::EvalOptions,
}

fn data_err(e: mmgrasp_data::DataError) -> Error {
    Error::Dataset(e.to_string())
}

/// The (scene, frame) pairs of `scenes`: every `stride`-th frame of each.
pub fn frame_jobs(
    ds: &GraspNetRoot,
    camera: Camera,
    scenes: &[u32],
    stride: usize,
) -> Result<Vec<(u32, usize)>> {
    let mut jobs = Vec::new();
    for &s in scenes {
        let n = ds.frame_count(s, camera).map_err(data_err)?;
        jobs.extend((0..n).step_by(stride.max(1)).map(|f| (s, f)));
    }
    Ok(jobs)
}

/// Instruction token features, each text encoded once.
#[derive(Default)]
pub(crate) struct TextCache(HashMap<String, Tensor>);

impl TextCache {
    /// The token features `[T, 384]` of `text`.
    pub(crate) fn get(&mut self, encoder: &TextEncoder, text: &str) -> Result<Tensor> {
        if let Some(t) = self.0.get(text) {
            return Ok(t.clone());
        }
        let t = encoder.encode(&[text])?.tokens.squeeze(0)?;
        self.0.insert(text.to_owned(), t.clone());
        Ok(t)
    }
}

/// One frame's files: intrinsics, label and RGB images, and the depth image's cloud (camera
/// frame, m).
pub struct FrameFiles {
    pub k: Intrinsics,
    pub label: LabelImage,
    pub rgb: mmgrasp_data::image::RgbImage,
    pub cloud: Vec<Point3<f64>>,
}

/// Reads a frame's files; an empty depth image is an error.
pub fn read_frame(ds: &GraspNetRoot, cam: Camera, scene: u32, frame: usize) -> Result<FrameFiles> {
    let k = ds.intrinsics(scene, cam).map_err(data_err)?;
    let depth = read_depth(&ds.frame_file(scene, cam, "depth", frame, "png")).map_err(data_err)?;
    let label = read_label(&ds.frame_file(scene, cam, "label", frame, "png")).map_err(data_err)?;
    let rgb = read_rgb(&ds.frame_file(scene, cam, "rgb", frame, "png")).map_err(data_err)?;
    let cloud: Vec<Point3<f64>> = depth_to_cloud(&depth, &k, GRASPNET_FACTOR_DEPTH)
        .into_iter()
        .map(|(_, p)| p)
        .collect();
    if cloud.is_empty() {
        return Err(Error::Dataset(format!(
            "scene {scene} frame {frame}: empty depth image"
        )));
    }
    Ok(FrameFiles {
        k,
        label,
        rgb,
        cloud,
    })
}

/// Builds the samples of `spec`; `progress` is called after each frame with (done, total).
pub fn build(
    spec: &SampleSpec,
    enc: &Encoders,
    mut progress: impl FnMut(usize, usize),
) -> Result<Stage2Data> {
    let ds = GraspNetRoot::new(spec.root);
    let library = read_library(spec.root)?;
    let jobs = frame_jobs(&ds, spec.camera, spec.scenes, spec.frame_stride)?;
    let mut out = Stage2Data::default();
    let mut texts = TextCache::default();
    for (done, &(scene, frame)) in jobs.iter().enumerate() {
        let (features, facts) = frame_features(&ds, &library, spec, enc, scene, frame)?;
        let fi = out.frames.len();
        for (pi, &ph) in spec.phrasings.iter().enumerate() {
            let seed = spec.seed ^ (u64::from(scene) << 20) ^ ((frame as u64) << 4) ^ pi as u64;
            for ins in instructions_for(&facts, ph, seed) {
                let text = texts.get(enc.text, &ins.text)?;
                let expert = expert_choice(
                    &features.candidate_objects,
                    &features.candidate_quality,
                    &ins.satisfied_by,
                );
                out.samples.push(Sample {
                    frame: fi,
                    instruction: ins,
                    text,
                    expert,
                });
            }
        }
        out.frames.push(features);
        progress(done + 1, jobs.len());
    }
    Ok(out)
}

/// What the instruction generator knows of a frame's objects: library facts and positions in the
/// table frame (table ← camera 0 ← this camera ← object).
pub fn frame_facts(
    ds: &GraspNetRoot,
    library: &ObjectLibrary,
    cam: Camera,
    scene: u32,
    frame: usize,
) -> Result<Vec<ObjectFacts>> {
    let to_table = crate::grounding_set::table_from_camera_matrix(ds, cam, scene, frame)?;
    Ok(ds
        .annotation(scene, cam, frame)
        .map_err(data_err)?
        .into_iter()
        .filter_map(|o| {
            let info = library.objects.get(o.object_id as usize)?;
            let p = to_table * o.pose.column(3);
            Some(ObjectFacts {
                id: o.object_id,
                category: info.category,
                colour: info.colour.clone(),
                position: [p.x, p.y, p.z],
            })
        })
        .collect())
}

/// The object (library id) a GraspNet label image shows at a camera-frame point, None for the
/// table, the background or outside the image.
pub fn label_object_at(label: &LabelImage, k: &Intrinsics, t: &Point3<f64>) -> Option<u32> {
    let (u, v) = k.project(t)?;
    let (ui, vi) = (u.round() as i64, v.round() as i64);
    let (w, h) = (label.width, label.height);
    (ui >= 0 && vi >= 0 && (ui as u32) < w && (vi as u32) < h)
        .then(|| label.data[vi as usize * w as usize + ui as usize])
        .filter(|&l| l > 0)
        .map(|l| u32::from(l) - 1)
}

/// Reads a dataset's object library (`library.json`).
pub fn read_library(root: &Path) -> Result<ObjectLibrary> {
    let lib_path = root.join("library.json");
    serde_json::from_slice(
        &std::fs::read(&lib_path)
            .map_err(|e| Error::Dataset(format!("{}: {e}", lib_path.display())))?,
    )
    .map_err(|e| Error::Dataset(format!("{}: {e}", lib_path.display())))
}

fn frame_features(
    ds: &GraspNetRoot,
    library: &ObjectLibrary,
    spec: &SampleSpec,
    enc: &Encoders,
    scene: u32,
    frame: usize,
) -> Result<(FrameFeatures, Vec<ObjectFacts>)> {
    let cam = spec.camera;
    let FrameFiles {
        k,
        label,
        rgb,
        cloud,
    } = read_frame(ds, cam, scene, frame)?;
    let frame_seed = spec.seed ^ (u64::from(scene) << 16) ^ frame as u64;
    let settings = FrameSettings {
        candidates: spec.candidates,
        points: spec.points,
        // The training's seeds: the features Stage 2 learns from are those it was validated on.
        seeds: None,
        image_size: spec.image_size,
        seed: frame_seed,
        colour_split: spec.colour_split,
        // Stage 2 learns from the geometric branch's own grasps (their labels, their features).
        square_up: false,
        execution_risks: false,
    };
    let reference = crate::grounding_set::table_from_camera(ds, cam, scene, frame)?;
    let x = scene_inputs(
        &cloud,
        &rgb,
        &k,
        Some(reference),
        None,
        enc.geometric,
        enc.image,
        &settings,
        enc.device,
    )?;
    let object_at = |t: &Point3<f64>| label_object_at(&label, &k, t);
    let (candidate_quality, box_grasps) = if spec.label_quality {
        let objects = mmgrasp_eval::scene_objects(ds, cam, scene, &enc.models, &enc.eval)
            .map_err(|e| Error::Dataset(e.to_string()))?;
        let fs = mmgrasp_eval::frame_scene(ds, cam, scene, frame, &objects)
            .map_err(|e| Error::Dataset(e.to_string()))?;
        let quality = |g: &mmgrasp_geometry::Grasp| mmgrasp_eval::grasp_quality(g, &fs, &enc.eval);
        let mut box_grasps = Vec::with_capacity(x.boxes.len());
        for b in x.boxes.iter().filter(|_| spec.cascade) {
            box_grasps.push(
                box_grasp(b, &x.workspace, spec, enc, frame_seed)?.map(|g| BoxGrasp {
                    row: g.to_row().to_vec(),
                    object: object_at(&g.translation),
                    quality: quality(&g),
                }),
            );
        }
        (x.grasps.grasps.iter().map(quality).collect(), box_grasps)
    } else {
        (Vec::new(), Vec::new())
    };
    let facts = frame_facts(ds, library, cam, scene, frame)?;
    let mut f = labelled_frame(x, (scene, frame), &label, &k);
    f.candidate_quality = candidate_quality;
    f.box_grasps = box_grasps;
    Ok((f, facts))
}

/// A frame's features from its frozen inputs, each candidate's and box's object read from the
/// frame's label image (object id + 1; `k` its camera). `at`: (scene, frame), or for the
/// simulator's demonstrations (trial, action). Without label qualities or cascade grasps.
pub fn labelled_frame(
    x: crate::pipeline::SceneInputs,
    at: (u32, usize),
    label: &LabelImage,
    k: &Intrinsics,
) -> FrameFeatures {
    let object_at = |t: &Point3<f64>| label_object_at(label, k, t);
    let candidate_objects = x
        .grasps
        .grasps
        .iter()
        .map(|g| object_at(&g.translation))
        .collect();
    let box_objects = x
        .boxes
        .iter()
        .map(|b| majority(b.points.iter().map(|&i| object_at(&x.workspace[i]))))
        .collect();
    FrameFeatures {
        scene: at.0,
        frame: at.1,
        image: x.image,
        grid: x.grid,
        boxes: x.box_features,
        descriptors: x.descriptors,
        appearance: x.appearance,
        candidates: x.candidates,
        geometry: x.geometry,
        candidate_objects,
        candidate_boxes: x.candidate_boxes,
        candidate_quality: Vec::new(),
        grasps: x.grasps,
        box_objects,
        box_grasps: Vec::new(),
    }
}

/// The most frequent `Some` value, None when there is none (ties: the smallest id).
pub fn majority(ids: impl Iterator<Item = Option<u32>>) -> Option<u32> {
    let mut counts: std::collections::BTreeMap<u32, usize> = Default::default();
    for id in ids.flatten() {
        *counts.entry(id).or_default() += 1;
    }
    counts
        .into_iter()
        .max_by(|a, b| a.1.cmp(&b.1).then(b.0.cmp(&a.0)))
        .map(|(id, _)| id)
}

/// The cascaded baseline's second stage: the geometric branch run on one box's region alone (the
/// cloud within [`BOX_CROP_MARGIN_M`] of the box's axis-aligned bounds), its best collision-free
/// grasp (checked against the whole workspace).
fn box_grasp(
    b: &ObjectBox,
    workspace: &[Point3<f64>],
    spec: &SampleSpec,
    enc: &Encoders,
    seed: u64,
) -> Result<Option<mmgrasp_geometry::Grasp>> {
    let (mut lo, mut hi) = (
        mmgrasp_geometry::Vector3::repeat(f64::INFINITY),
        mmgrasp_geometry::Vector3::repeat(f64::NEG_INFINITY),
    );
    for &i in &b.points {
        lo = lo.inf(&workspace[i].coords);
        hi = hi.sup(&workspace[i].coords);
    }
    let m = mmgrasp_geometry::Vector3::repeat(BOX_CROP_MARGIN_M);
    let (lo, hi) = (lo - m, hi + m);
    let crop: Vec<Point3<f64>> = workspace
        .iter()
        .filter(|p| (0..3).all(|j| p[j] >= lo[j] && p[j] <= hi[j]))
        .copied()
        .collect();
    if crop.len() < MIN_BOX_INPUT_POINTS {
        return Ok(None);
    }
    let input = mmgrasp_net::input::input_cloud(&crop, spec.points, seed);
    let fwd = enc.geometric.forward(&input, None, enc.device)?;
    let checks = mmgrasp_net::model::CandidateChecks {
        collision_cloud: Some(workspace),
        clearance: None,
        feasible: None,
    };
    let c = enc.geometric.candidates(&input, &fwd, 1, &checks)?;
    Ok(c.grasps.grasps.first().copied())
}

/// Fewer points than this in a box's region give the cascaded baseline no grasp there.
pub const MIN_BOX_INPUT_POINTS: usize = 32;

/// Each candidate's box, from the box features its descriptor carries (exact copies of a row).
fn recover_candidate_boxes(geometry: &Tensor, boxes: &Tensor) -> Result<Vec<Option<usize>>> {
    let g: Vec<Vec<f32>> = geometry.to_vec2()?;
    let b: Vec<Vec<f32>> = boxes.to_vec2()?;
    let col = crate::branch::CANDIDATE_GEOMETRY - BOX_FEATURES - 1;
    Ok(g.iter()
        .map(|row| {
            let own = &row[col..col + BOX_FEATURES];
            (row[col + BOX_FEATURES] > 0.5)
                .then(|| b.iter().position(|r| r.as_slice() == own))
                .flatten()
        })
        .collect())
}

/// What [`Stage2Data::save`] writes beside the tensors.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct Index {
    frames: Vec<FrameIndex>,
    samples: Vec<SampleIndex>,
}

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct FrameIndex {
    scene: u32,
    frame: usize,
    grid: (usize, usize),
    candidate_objects: Vec<Option<u32>>,
    #[serde(default)]
    candidate_quality: Vec<f64>,
    /// None in feature files written before it was stored: recovered from the descriptors.
    #[serde(default)]
    candidate_boxes: Option<Vec<Option<usize>>>,
    #[serde(default)]
    box_objects: Vec<Option<u32>>,
    #[serde(default)]
    box_grasps: Vec<Option<BoxGrasp>>,
}

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct SampleIndex {
    frame: usize,
    instruction: Instruction,
    expert: Option<usize>,
}

impl Stage2Data {
    /// Appends `other`'s frames and samples (its samples' frame indices shifted past ours).
    /// The samples on frames of the scenes `keep` accepts (all frames kept, so indices stay valid;
    /// their tensors are shared, not copied).
    pub fn on_scenes(&self, keep: impl Fn(u32) -> bool) -> Stage2Data {
        Stage2Data {
            frames: self.frames.clone(),
            samples: self
                .samples
                .iter()
                .filter(|s| keep(self.frames[s.frame].scene))
                .cloned()
                .collect(),
        }
    }

    pub fn append(&mut self, other: Stage2Data) {
        let offset = self.frames.len();
        self.frames.extend(other.frames);
        self.samples
            .extend(other.samples.into_iter().map(|s| Sample {
                frame: s.frame + offset,
                ..s
            }));
    }

    /// Writes the features to `stem.safetensors` and `stem.json` (so that training runs can share
    /// one feature build).
    pub fn save(&self, stem: &Path) -> Result<()> {
        let mut tensors: HashMap<String, Tensor> = HashMap::new();
        for (i, f) in self.frames.iter().enumerate() {
            tensors.insert(format!("f{i}.image"), f.image.clone());
            tensors.insert(format!("f{i}.boxes"), f.boxes.clone());
            tensors.insert(format!("f{i}.descriptors"), f.descriptors.clone());
            tensors.insert(format!("f{i}.appearance"), f.appearance.clone());
            tensors.insert(format!("f{i}.candidates"), f.candidates.clone());
            tensors.insert(format!("f{i}.geometry"), f.geometry.clone());
            let a = f.grasps.to_array();
            let rows = a.nrows();
            tensors.insert(
                format!("f{i}.grasps"),
                Tensor::from_vec(
                    a.into_raw_vec_and_offset().0,
                    (rows, mmgrasp_geometry::GRASP_COLUMNS),
                    &Device::Cpu,
                )?,
            );
        }
        for (i, s) in self.samples.iter().enumerate() {
            tensors.insert(format!("s{i}.text"), s.text.clone());
        }
        let index = Index {
            frames: self
                .frames
                .iter()
                .map(|f| FrameIndex {
                    scene: f.scene,
                    frame: f.frame,
                    grid: f.grid,
                    candidate_objects: f.candidate_objects.clone(),
                    candidate_quality: f.candidate_quality.clone(),
                    candidate_boxes: Some(f.candidate_boxes.clone()),
                    box_objects: f.box_objects.clone(),
                    box_grasps: f.box_grasps.clone(),
                })
                .collect(),
            samples: self
                .samples
                .iter()
                .map(|s| SampleIndex {
                    frame: s.frame,
                    instruction: s.instruction.clone(),
                    expert: s.expert,
                })
                .collect(),
        };
        crate::feature_file::save(stem, &tensors, &index)
    }

    /// Reads what [`Stage2Data::save`] wrote.
    pub fn load(stem: &Path, device: &Device) -> Result<Self> {
        let (index, mut t): (Index, _) = crate::feature_file::load(stem, device)?;
        let mut take = |name: String| t.take(name);
        let mut frames = Vec::with_capacity(index.frames.len());
        for (i, f) in index.frames.into_iter().enumerate() {
            let g = take(format!("f{i}.grasps"))?.to_dtype(candle_core::DType::F64)?;
            let rows: Vec<Vec<f64>> = g.to_vec2()?;
            let arr = ndarray::Array2::from_shape_vec(
                (rows.len(), mmgrasp_geometry::GRASP_COLUMNS),
                rows.into_iter().flatten().collect(),
            )
            .map_err(|e| Error::Dataset(e.to_string()))?;
            let boxes = take(format!("f{i}.boxes"))?;
            let geometry = take(format!("f{i}.geometry"))?;
            let candidate_boxes = match f.candidate_boxes {
                Some(b) => b,
                None => recover_candidate_boxes(&geometry, &boxes)?,
            };
            frames.push(FrameFeatures {
                scene: f.scene,
                frame: f.frame,
                image: take(format!("f{i}.image"))?,
                grid: f.grid,
                boxes,
                descriptors: take(format!("f{i}.descriptors"))?,
                appearance: take(format!("f{i}.appearance"))?,
                candidates: take(format!("f{i}.candidates"))?,
                geometry,
                candidate_objects: f.candidate_objects,
                candidate_boxes,
                candidate_quality: f.candidate_quality,
                box_objects: f.box_objects,
                box_grasps: f.box_grasps,
                grasps: mmgrasp_geometry::GraspGroup::from_array(&arr, stem)
                    .map_err(|e| Error::Dataset(e.to_string()))?,
            });
        }
        let samples = index
            .samples
            .into_iter()
            .enumerate()
            .map(|(i, s)| {
                Ok(Sample {
                    frame: s.frame,
                    instruction: s.instruction,
                    text: take(format!("s{i}.text"))?,
                    expert: s.expert,
                })
            })
            .collect::<Result<_>>()?;
        Ok(Self { frames, samples })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one_frame(scene: u32, expert: Option<usize>) -> Stage2Data {
        let t = |n: usize| Tensor::zeros((n, 2), candle_core::DType::F32, &Device::Cpu).unwrap();
        let instruction = Instruction {
            text: format!("scene {scene}"),
            target: 0,
            satisfied_by: vec![0],
            kind: mmgrasp_synth::instructions::InstructionKind::Name,
            phrasing: Phrasing::Seen,
        };
        Stage2Data {
            frames: vec![FrameFeatures {
                scene,
                frame: 0,
                image: t(1),
                grid: (1, 1),
                boxes: t(0),
                descriptors: t(0),
                appearance: t(0),
                candidates: t(0),
                geometry: t(0),
                candidate_objects: Vec::new(),
                candidate_boxes: Vec::new(),
                candidate_quality: Vec::new(),
                grasps: Default::default(),
                box_objects: Vec::new(),
                box_grasps: Vec::new(),
            }],
            samples: vec![Sample {
                frame: 0,
                instruction,
                text: t(3),
                expert,
            }],
        }
    }

    #[test]
    fn appended_samples_point_at_their_own_frames() {
        let mut d = one_frame(1, Some(4));
        d.append(one_frame(2, None));
        d.append(one_frame(3, Some(0)));
        assert_eq!(d.frames.len(), 3);
        for (i, s) in d.samples.iter().enumerate() {
            assert_eq!(s.frame, i);
            assert_eq!(d.frames[s.frame].scene, i as u32 + 1);
            assert_eq!(s.instruction.text, format!("scene {}", i + 1));
        }
        assert_eq!(d.samples[2].expert, Some(0));
    }

    #[test]
    fn the_expert_takes_the_best_holding_grasp_on_a_correct_target() {
        let objects = [Some(1), None, Some(2), Some(2), Some(3)];
        // Candidate 2 is on a target but fails; 3 holds at μ 0.4; 4 holds better but is not a target.
        let quality = [0.2, 0.2, -1.0, 0.4, 0.2];
        assert_eq!(expert_choice(&objects, &quality, &[2]), Some(3));
        // Nothing on target holds: the best-scored one on target.
        assert_eq!(expert_choice(&objects, &[-1.0; 5], &[2, 3]), Some(2));
        // Without qualities: the best-scored on target.
        assert_eq!(expert_choice(&objects, &[], &[3]), Some(4));
        assert_eq!(expert_choice(&objects, &quality, &[7]), None);
        // Ties in quality go to the better geometric score.
        assert_eq!(expert_choice(&objects, &[0.4; 5], &[2]), Some(2));
    }
}
