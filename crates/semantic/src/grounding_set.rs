//! The object reasoner's training and test data: per frame the object boxes' descriptors and
//! appearance (no geometric branch, so every frame of a dataset is affordable), per instruction its
//! token features and the correct boxes; with instructions that fit no object ("not found").
//!
//! The boxes' places are in the frame's table frame (the frame the instructions' spatial words
//! use, as a robot's base frame would be given); their object is the one most of their points show
//! in the frame's label image.

use std::collections::HashMap;
use std::path::Path;

use candle_core::{Device, Tensor};
use mmgrasp_data::{Camera, GraspNetRoot};
use mmgrasp_geometry::{Isometry3, Point3, Rotation3, UnitQuaternion};
use mmgrasp_synth::instructions::{absent_instructions, instructions_for, Instruction, Phrasing};
use mmgrasp_synth::objects::category::Category;

use crate::error::{Error, Result};
use crate::image_encoder::ImageEncoder;
use crate::objects::object_inputs;
use crate::reference::ReferenceFrame;
use crate::samples::{
    frame_facts, frame_jobs, label_object_at, read_frame, read_library, FrameFiles, TextCache,
};
use crate::text::TextEncoder;

/// One frame's objects.
#[derive(Debug, Clone)]
pub struct ObjectFrame {
    pub scene: u32,
    pub frame: usize,
    /// Descriptors `[N_b, OBJECT_FEATURES]` and crop appearance `[N_b, 1280]`.
    pub descriptors: Tensor,
    pub appearance: Tensor,
    /// The object (library id) most of each box's points show, None for the table or clutter.
    pub box_objects: Vec<Option<u32>>,
    /// Every object of the frame's annotation (library id, category); empty in sets saved before
    /// it was kept and in the simulator's demonstrations.
    pub objects: Vec<(u32, Category)>,
}

/// One instruction on one frame.
#[derive(Debug, Clone)]
pub struct GroundingSample {
    /// Index into the frames.
    pub frame: usize,
    /// The instruction (`satisfied_by` empty when it fits no object).
    pub instruction: Instruction,
    /// Its token features `[T, 384]`.
    pub text: Tensor,
}

impl GroundingSample {
    /// Whether the instruction fits no object of the scene.
    pub fn absent(&self) -> bool {
        self.instruction.satisfied_by.is_empty()
    }
}

/// Frames and samples of a set of scenes.
#[derive(Debug, Clone, Default)]
pub struct GroundingSet {
    pub frames: Vec<ObjectFrame>,
    pub samples: Vec<GroundingSample>,
    /// How it was built (`None` for a set saved before this was kept, or assembled by hand).
    pub recipe: Option<SetRecipe>,
}

impl GroundingSet {
    /// The reasoner's correct rows for a sample (row 0 = none, box `b` = row `b + 1`): the boxes of
    /// a correct object, or none for an absent one; empty when no box shows a correct object.
    pub fn correct_rows(&self, s: &GroundingSample) -> Vec<usize> {
        if s.absent() {
            return vec![0];
        }
        self.frames[s.frame]
            .box_objects
            .iter()
            .enumerate()
            .filter(|(_, o)| o.is_some_and(|o| s.instruction.satisfied_by.contains(&o)))
            .map(|(b, _)| b + 1)
            .collect()
    }

    /// Appends another set's frames and samples (e.g. of another dataset root: its boxes' object
    /// ids are its own library's, which only its own samples' correct objects refer to).
    /// The recipes must agree; a set of no recipe takes the other's.
    pub fn extend(&mut self, other: GroundingSet) -> Result<()> {
        match (&self.recipe, &other.recipe) {
            (Some(a), Some(b)) if a != b => {
                return Err(Error::Dataset(format!(
                    "grounding sets built different ways cannot be joined: {a:?} and {b:?}"
                )))
            }
            (None, Some(_)) if self.frames.is_empty() => self.recipe = other.recipe.clone(),
            _ => {}
        }
        let offset = self.frames.len();
        self.frames.extend(other.frames);
        self.samples
            .extend(other.samples.into_iter().map(|s| GroundingSample {
                frame: s.frame + offset,
                ..s
            }));
        Ok(())
    }

    /// The reasoner's view of Stage-2 samples (e.g. the simulator's decision frames,
    /// `mmgrasp sim --policy oracle --demonstrations`): each frame's boxes and their label-image
    /// objects, each instruction with its token features.
    pub fn from_stage2(data: &crate::samples::Stage2Data) -> Self {
        Self {
            frames: data
                .frames
                .iter()
                .map(|f| ObjectFrame {
                    scene: f.scene,
                    frame: f.frame,
                    descriptors: f.descriptors.clone(),
                    appearance: f.appearance.clone(),
                    box_objects: f.box_objects.clone(),
                    objects: Vec::new(),
                })
                .collect(),
            samples: data
                .samples
                .iter()
                .map(|s| GroundingSample {
                    frame: s.frame,
                    instruction: s.instruction.clone(),
                    text: s.text.clone(),
                })
                .collect(),
            recipe: None,
        }
    }
}

/// What to build.
#[derive(Debug, Clone)]
pub struct GroundingSpec<'a> {
    pub root: &'a Path,
    pub camera: Camera,
    pub scenes: &'a [u32],
    /// Every `frame_stride`-th frame of each scene.
    pub frame_stride: usize,
    /// Which phrasings (one set of instructions each).
    pub phrasings: &'a [Phrasing],
    /// Instructions that fit no object, per kind (name, colour, class) and frame.
    pub absent_per_kind: usize,
    pub seed: u64,
    /// Touching objects split by colour (the reasoner's `colour_split`).
    pub colour_split: Option<f64>,
    /// The categories and classes absent-object instructions may name
    /// (see [`absent_instructions`]).
    pub absent_vocabulary: &'a [Category],
}

impl GroundingSpec<'_> {
    /// What of the spec shapes the set's content beyond its scenes (kept in the saved set, so a
    /// cached set built another way is not reused).
    pub fn recipe(&self) -> SetRecipe {
        SetRecipe {
            colour_split: self.colour_split,
            absent_vocabulary: self.absent_vocabulary.to_vec(),
        }
    }
}

/// How a set's boxes and absent-object instructions were made.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SetRecipe {
    pub colour_split: Option<f64>,
    pub absent_vocabulary: Vec<Category>,
}

fn data_err(e: mmgrasp_data::DataError) -> Error {
    Error::Dataset(e.to_string())
}

/// The 4x4 map from a frame's camera into its scene's table frame (table ← camera 0 ← this camera).
pub fn table_from_camera_matrix(
    ds: &GraspNetRoot,
    cam: Camera,
    scene: u32,
    frame: usize,
) -> Result<mmgrasp_geometry::Matrix4<f64>> {
    let cam0 = ds.cam0_wrt_table(scene, cam).map_err(data_err)?;
    let poses = ds.camera_poses(scene, cam).map_err(data_err)?;
    let pose = poses.get(frame).ok_or_else(|| {
        Error::Dataset(format!("scene {scene}: no camera pose for frame {frame}"))
    })?;
    Ok(cam0 * pose)
}

/// The frame's table frame as seen from its camera, as the reference of spatial words.
pub fn table_from_camera(
    ds: &GraspNetRoot,
    cam: Camera,
    scene: u32,
    frame: usize,
) -> Result<ReferenceFrame> {
    let m = table_from_camera_matrix(ds, cam, scene, frame)?;
    let r = Rotation3::from_matrix_unchecked(m.fixed_view::<3, 3>(0, 0).into_owned());
    Ok(ReferenceFrame::from_base(Isometry3::from_parts(
        nalgebra::Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
        UnitQuaternion::from_rotation_matrix(&r),
    )))
}

/// Builds the set of `spec`; `progress` is called after each frame with (done, total).
pub fn build(
    spec: &GroundingSpec,
    text: &TextEncoder,
    image: &ImageEncoder,
    device: &Device,
    mut progress: impl FnMut(usize, usize),
) -> Result<GroundingSet> {
    let ds = GraspNetRoot::new(spec.root);
    let library = read_library(spec.root)?;
    let jobs = frame_jobs(&ds, spec.camera, spec.scenes, spec.frame_stride)?;
    let mut out = GroundingSet {
        recipe: Some(spec.recipe()),
        ..GroundingSet::default()
    };
    let mut texts = TextCache::default();
    for (done, &(scene, frame)) in jobs.iter().enumerate() {
        let cam = spec.camera;
        let FrameFiles {
            k,
            label,
            rgb,
            cloud,
        } = read_frame(&ds, cam, scene, frame)?;
        let seed = spec.seed ^ (u64::from(scene) << 16) ^ frame as u64;
        let (indices, table) = mmgrasp_geometry::workspace::workspace_and_table(&cloud, seed);
        let workspace: Vec<Point3<f64>> = indices.into_iter().map(|i| cloud[i]).collect();
        let reference = table_from_camera(&ds, cam, scene, frame)?;
        let x = object_inputs(
            &workspace,
            &rgb,
            &k,
            Some(reference),
            image,
            table.as_ref(),
            spec.colour_split,
            device,
        )?;
        let box_objects = x
            .boxes
            .iter()
            .map(|b| {
                crate::samples::majority(
                    b.points
                        .iter()
                        .map(|&i| label_object_at(&label, &k, &workspace[i])),
                )
            })
            .collect();
        let facts = frame_facts(&ds, &library, cam, scene, frame)?;
        let fi = out.frames.len();
        for (pi, &ph) in spec.phrasings.iter().enumerate() {
            let seed = spec.seed ^ (u64::from(scene) << 20) ^ ((frame as u64) << 4) ^ pi as u64;
            let mut ins = instructions_for(&facts, ph, seed);
            ins.extend(absent_instructions(
                &facts,
                ph,
                spec.absent_per_kind,
                seed,
                spec.absent_vocabulary,
            ));
            for i in ins {
                let t = texts.get(text, &i.text)?;
                out.samples.push(GroundingSample {
                    frame: fi,
                    instruction: i,
                    text: t,
                });
            }
        }
        out.frames.push(ObjectFrame {
            scene,
            frame,
            descriptors: x.descriptors,
            appearance: x.appearance,
            box_objects,
            objects: facts.iter().map(|o| (o.id, o.category)).collect(),
        });
        progress(done + 1, jobs.len());
    }
    Ok(out)
}

impl GroundingSet {
    /// Draws each training-phrasing instruction's verb again
    /// ([`mmgrasp_synth::instructions::rephrased`], seeded per sample) and encodes the new texts;
    /// returns how many texts changed. For training sets only: the held-out phrasings stay unseen.
    pub fn rephrase(&mut self, text: &TextEncoder, seed: u64) -> Result<usize> {
        self.rephrase_with(text, seed, mmgrasp_synth::instructions::rephrased)
    }

    /// [`Self::rephrase`] by another rephrasing (e.g. [`rephrased`] then
    /// [`mmgrasp_synth::instructions::with_modifier`]).
    ///
    /// [`rephrased`]: mmgrasp_synth::instructions::rephrased
    pub fn rephrase_with(
        &mut self,
        text: &TextEncoder,
        seed: u64,
        rephrased: impl Fn(&Instruction, &mut rand_chacha::ChaCha8Rng) -> Instruction,
    ) -> Result<usize> {
        use rand::SeedableRng;
        let mut texts = TextCache::default();
        let mut changed = 0;
        for (i, s) in self.samples.iter_mut().enumerate() {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ ((i as u64) << 8));
            let r = rephrased(&s.instruction, &mut rng);
            if r.text != s.instruction.text {
                s.text = texts.get(text, &r.text)?;
                s.instruction = r;
                changed += 1;
            }
        }
        Ok(changed)
    }
}

impl GroundingSet {
    /// Takes the `held` training categories' names away from the training-phrasing instructions,
    /// frame by frame ([`mmgrasp_synth::instructions::with_novel_words`]: their names become
    /// nouns of no category, dropped where a relation or an absent-object name used them), and
    /// encodes the new texts; returns how many samples there were and are. Errors on a set whose
    /// frames do not know their objects (saved before they were kept: build it again).
    pub fn with_novel_words(
        &mut self,
        text: &TextEncoder,
        seed: u64,
        held: &[Category],
    ) -> Result<(usize, usize)> {
        use rand::SeedableRng;
        if let Some(f) = self.frames.iter().find(|f| f.objects.is_empty()) {
            return Err(Error::Dataset(format!(
                "scene {} frame {}: the set does not know the frame's objects (built before they \
                 were kept, or from demonstrations); build it again",
                f.scene, f.frame
            )));
        }
        let before = self.samples.len();
        let mut by_frame: Vec<Vec<GroundingSample>> = vec![Vec::new(); self.frames.len()];
        for s in std::mem::take(&mut self.samples) {
            by_frame[s.frame].push(s);
        }
        let mut texts = TextCache::default();
        for (fi, samples) in by_frame.into_iter().enumerate() {
            let f = &self.frames[fi];
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(
                seed ^ (u64::from(f.scene) << 20) ^ ((f.frame as u64) << 4),
            );
            let ins: Vec<Instruction> = samples.iter().map(|s| s.instruction.clone()).collect();
            for i in mmgrasp_synth::instructions::with_novel_words(&ins, &f.objects, held, &mut rng)
            {
                let kept = samples.iter().find(|s| s.instruction == i);
                let text = match kept {
                    Some(s) => s.text.clone(),
                    None => texts.get(text, &i.text)?,
                };
                self.samples.push(GroundingSample {
                    frame: fi,
                    instruction: i,
                    text,
                });
            }
        }
        Ok((before, self.samples.len()))
    }
}

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct Index {
    frames: Vec<FrameIndex>,
    samples: Vec<SampleIndex>,
    /// Absent in sets saved before it was kept (`None`: unknown).
    #[serde(default)]
    recipe: Option<SetRecipe>,
}

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct FrameIndex {
    scene: u32,
    frame: usize,
    box_objects: Vec<Option<u32>>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    objects: Vec<(u32, Category)>,
}

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct SampleIndex {
    frame: usize,
    instruction: Instruction,
    /// Index of its text in the distinct texts.
    text: usize,
}

impl GroundingSet {
    /// Writes the set to `stem.safetensors` and `stem.json` (texts stored once each).
    pub fn save(&self, stem: &Path) -> Result<()> {
        let mut tensors: HashMap<String, Tensor> = HashMap::new();
        for (i, f) in self.frames.iter().enumerate() {
            tensors.insert(format!("f{i}.descriptors"), f.descriptors.clone());
            tensors.insert(format!("f{i}.appearance"), f.appearance.clone());
        }
        let mut texts: HashMap<&str, usize> = HashMap::new();
        let mut samples = Vec::with_capacity(self.samples.len());
        for s in &self.samples {
            let n = texts.len();
            let t = *texts.entry(s.instruction.text.as_str()).or_insert_with(|| {
                tensors.insert(format!("t{n}"), s.text.clone());
                n
            });
            samples.push(SampleIndex {
                frame: s.frame,
                instruction: s.instruction.clone(),
                text: t,
            });
        }
        let index = Index {
            frames: self
                .frames
                .iter()
                .map(|f| FrameIndex {
                    scene: f.scene,
                    frame: f.frame,
                    box_objects: f.box_objects.clone(),
                    objects: f.objects.clone(),
                })
                .collect(),
            samples,
            recipe: self.recipe.clone(),
        };
        crate::feature_file::save(stem, &tensors, &index)
    }

    /// Reads what [`GroundingSet::save`] wrote.
    pub fn load(stem: &Path, device: &Device) -> Result<Self> {
        let (index, mut t): (Index, _) = crate::feature_file::load(stem, device)?;
        let mut take = |name: String| t.take(name);
        let mut frames = Vec::with_capacity(index.frames.len());
        for (i, f) in index.frames.into_iter().enumerate() {
            frames.push(ObjectFrame {
                scene: f.scene,
                frame: f.frame,
                descriptors: take(format!("f{i}.descriptors"))?,
                appearance: take(format!("f{i}.appearance"))?,
                box_objects: f.box_objects,
                objects: f.objects,
            });
        }
        let mut texts: HashMap<usize, Tensor> = HashMap::new();
        let mut samples = Vec::with_capacity(index.samples.len());
        for s in index.samples {
            let text = match texts.get(&s.text) {
                Some(t) => t.clone(),
                None => {
                    let t = take(format!("t{}", s.text))?;
                    texts.insert(s.text, t.clone());
                    t
                }
            };
            samples.push(GroundingSample {
                frame: s.frame,
                instruction: s.instruction,
                text,
            });
        }
        Ok(Self {
            frames,
            samples,
            recipe: index.recipe,
        })
    }
}
