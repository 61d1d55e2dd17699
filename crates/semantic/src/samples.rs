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
use mmgrasp_data::image::{read_depth, read_label, read_rgb};
use mmgrasp_data::{Camera, GraspNetRoot};
use mmgrasp_geometry::Point3;
use mmgrasp_net::input::workspace_and_input;
use mmgrasp_net::model::GeometricBranch;
use mmgrasp_synth::instructions::{instructions_for, Instruction, ObjectFacts, Phrasing};
use mmgrasp_synth::objects::ObjectLibrary;

use crate::boxes::{object_boxes, BOX_FEATURES};
use crate::error::{Error, Result};
use crate::image_encoder::ImageEncoder;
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
    /// Box features `[N_b, 10]`.
    pub boxes: Tensor,
    /// Candidate features `[K, C]` and geometry `[K, 7]`.
    pub candidates: Tensor,
    pub geometry: Tensor,
    /// The object (library id) under each candidate's grasp point, None on the table.
    pub candidate_objects: Vec<Option<u32>>,
    /// The candidates' grasps (camera frame), best first.
    pub grasps: mmgrasp_geometry::GraspGroup,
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
    pub seed: u64,
}

/// The frozen encoders and the geometric branch.
pub struct Encoders<'a> {
    pub geometric: &'a GeometricBranch,
    pub text: &'a TextEncoder,
    pub image: &'a ImageEncoder,
    pub device: &'a Device,
}

fn data_err(e: mmgrasp_data::DataError) -> Error {
    Error::Dataset(e.to_string())
}

/// Builds the samples of `spec`; `progress` is called after each frame with (done, total).
pub fn build(
    spec: &SampleSpec,
    enc: &Encoders,
    mut progress: impl FnMut(usize, usize),
) -> Result<Stage2Data> {
    let ds = GraspNetRoot::new(spec.root);
    let lib_path = spec.root.join("library.json");
    let library: ObjectLibrary = serde_json::from_slice(
        &std::fs::read(&lib_path)
            .map_err(|e| Error::Dataset(format!("{}: {e}", lib_path.display())))?,
    )
    .map_err(|e| Error::Dataset(format!("{}: {e}", lib_path.display())))?;
    let mut jobs = Vec::new();
    for &s in spec.scenes {
        let n = ds.frame_count(s, spec.camera).map_err(data_err)?;
        jobs.extend((0..n).step_by(spec.frame_stride.max(1)).map(|f| (s, f)));
    }
    let mut out = Stage2Data::default();
    let mut text_cache: HashMap<String, Tensor> = HashMap::new();
    for (done, &(scene, frame)) in jobs.iter().enumerate() {
        let (features, facts) = frame_features(&ds, &library, spec, enc, scene, frame)?;
        let fi = out.frames.len();
        for (pi, &ph) in spec.phrasings.iter().enumerate() {
            let seed = spec.seed ^ (u64::from(scene) << 20) ^ ((frame as u64) << 4) ^ pi as u64;
            for ins in instructions_for(&facts, ph, seed) {
                let text = match text_cache.get(&ins.text) {
                    Some(t) => t.clone(),
                    None => {
                        let t = enc.text.encode(&[ins.text.as_str()])?.tokens.squeeze(0)?;
                        text_cache.insert(ins.text.clone(), t.clone());
                        t
                    }
                };
                let expert = features
                    .candidate_objects
                    .iter()
                    .position(|o| o.is_some_and(|o| ins.satisfied_by.contains(&o)));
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

fn frame_features(
    ds: &GraspNetRoot,
    library: &ObjectLibrary,
    spec: &SampleSpec,
    enc: &Encoders,
    scene: u32,
    frame: usize,
) -> Result<(FrameFeatures, Vec<ObjectFacts>)> {
    let cam = spec.camera;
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
    let frame_seed = spec.seed ^ (u64::from(scene) << 16) ^ frame as u64;
    let (workspace, input) = workspace_and_input(&cloud, spec.points, frame_seed);
    let fwd = enc.geometric.forward(&input, None, enc.device)?;
    let cands = enc
        .geometric
        .candidates(&input, &fwd, spec.candidates, Some(&workspace))?;
    let (w, h) = (depth.width, depth.height);
    let mut geometry = Vec::with_capacity(cands.grasps.len() * 7);
    let mut objects = Vec::with_capacity(cands.grasps.len());
    for g in &cands.grasps.grasps {
        let t = g.translation;
        let (u, v) = k.project(&t).unwrap_or((0.0, 0.0));
        let (ui, vi) = (u.round() as i64, v.round() as i64);
        let id = (ui >= 0 && vi >= 0 && (ui as u32) < w && (vi as u32) < h)
            .then(|| label.data[vi as usize * w as usize + ui as usize])
            .filter(|&l| l > 0)
            .map(|l| u32::from(l) - 1);
        objects.push(id);
        geometry.extend([
            (u / f64::from(w)) as f32,
            (v / f64::from(h)) as f32,
            t.x as f32,
            t.y as f32,
            t.z as f32,
            g.score as f32,
            g.width as f32,
        ]);
    }
    let n = cands.grasps.len();
    let boxes = object_boxes(&workspace, &k, frame_seed);
    let box_rows: Vec<f32> = boxes.iter().flat_map(|b| b.features((w, h))).collect();
    let x = enc
        .image
        .input_resized(&rgb, spec.image_size.0, spec.image_size.1)?;
    let f = enc.image.features(&x)?;
    let (_, _, gh, gw) = f.map.dims4()?;
    // Object positions in the table frame: table ← camera 0 ← this camera ← object.
    let cam0 = ds.cam0_wrt_table(scene, cam).map_err(data_err)?;
    let poses = ds.camera_poses(scene, cam).map_err(data_err)?;
    let to_table = cam0 * poses[frame];
    let facts = ds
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
        .collect();
    let dev = enc.device;
    Ok((
        FrameFeatures {
            scene,
            frame,
            image: f.tokens.squeeze(0)?,
            grid: (gh, gw),
            boxes: Tensor::from_vec(box_rows, (boxes.len(), BOX_FEATURES), dev)?,
            candidates: cands.features,
            geometry: Tensor::from_vec(geometry, (n, 7), dev)?,
            candidate_objects: objects,
            grasps: cands.grasps,
        },
        facts,
    ))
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
}

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct SampleIndex {
    frame: usize,
    instruction: Instruction,
    expert: Option<usize>,
}

impl Stage2Data {
    /// Writes the features to `stem.safetensors` and `stem.json` (so that training runs can share
    /// one feature build).
    pub fn save(&self, stem: &Path) -> Result<()> {
        let mut tensors: HashMap<String, Tensor> = HashMap::new();
        for (i, f) in self.frames.iter().enumerate() {
            tensors.insert(format!("f{i}.image"), f.image.clone());
            tensors.insert(format!("f{i}.boxes"), f.boxes.clone());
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
        let json = stem.with_extension("json");
        candle_core::safetensors::save(&tensors, stem.with_extension("safetensors"))?;
        std::fs::write(
            &json,
            serde_json::to_vec(&index).map_err(|e| Error::Dataset(e.to_string()))?,
        )
        .map_err(|e| Error::Dataset(format!("{}: {e}", json.display())))
    }

    /// Reads what [`Stage2Data::save`] wrote.
    pub fn load(stem: &Path, device: &Device) -> Result<Self> {
        let json = stem.with_extension("json");
        let index: Index = serde_json::from_slice(
            &std::fs::read(&json)
                .map_err(|e| Error::Dataset(format!("{}: {e}", json.display())))?,
        )
        .map_err(|e| Error::Dataset(format!("{}: {e}", json.display())))?;
        let mut t = candle_core::safetensors::load(stem.with_extension("safetensors"), device)?;
        let mut take = |name: String| {
            t.remove(&name)
                .ok_or_else(|| Error::Dataset(format!("{}: no tensor {name}", stem.display())))
        };
        let mut frames = Vec::with_capacity(index.frames.len());
        for (i, f) in index.frames.into_iter().enumerate() {
            let g = take(format!("f{i}.grasps"))?.to_dtype(candle_core::DType::F64)?;
            let rows: Vec<Vec<f64>> = g.to_vec2()?;
            let arr = ndarray::Array2::from_shape_vec(
                (rows.len(), mmgrasp_geometry::GRASP_COLUMNS),
                rows.into_iter().flatten().collect(),
            )
            .map_err(|e| Error::Dataset(e.to_string()))?;
            frames.push(FrameFeatures {
                scene: f.scene,
                frame: f.frame,
                image: take(format!("f{i}.image"))?,
                grid: f.grid,
                boxes: take(format!("f{i}.boxes"))?,
                candidates: take(format!("f{i}.candidates"))?,
                geometry: take(format!("f{i}.geometry"))?,
                candidate_objects: f.candidate_objects,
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
