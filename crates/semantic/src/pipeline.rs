//! Instruction-conditioned grasping on one RGB-D frame, what `mmgrasp predict --text` runs: the
//! geometric branch proposes K candidates, the semantic branch grounds the instruction in the image
//! and its policy ranks them (eq. 8). [`scene_inputs`] is also what the Stage-2 samples are made of,
//! so training and prediction see the same inputs.

use std::sync::Arc;

use candle_core::{Device, Tensor};
use mmgrasp_data::image::RgbImage;
use mmgrasp_data::Intrinsics;
use mmgrasp_geometry::table_clearance::TableClearance;
use mmgrasp_geometry::workspace::Plane;
use mmgrasp_geometry::{Grasp, GraspGroup, Point3};
use mmgrasp_net::input::workspace_and_input;
use mmgrasp_net::model::{CandidateChecks, Feasible, GeometricBranch};

use crate::boxes::{patch_colour, ObjectBox, BOX_FEATURES};
use crate::branch::{SemanticBranch, SemanticInput, CANDIDATE_GEOMETRY};
use crate::colours::ColourPart;
use crate::composition::RelationParts;
use crate::error::{Error, Result};
use crate::exclusivity::Exclusivity;
use crate::execution::ExecutionRisk;
use crate::image_encoder::ImageEncoder;
use crate::nearest_name::NearestName;
use crate::objects::object_inputs;
use crate::reference::ReferenceFrame;
use crate::text::TextEncoder;
use mmgrasp_geometry::grip::GripFeatures;

/// Half-size (pixels) of the square patch whose mean colour describes a candidate.
pub const PATCH_RADIUS_PX: i64 = 6;
/// A candidate lies in an object box when a point of the box is this close to its grasp centre.
pub const IN_BOX_M: f64 = 0.02;

/// The geometric branch's best candidates on each found object that join the policy's choice
/// (besides the scene's best up to K in all).
pub const CANDIDATES_PER_OBJECT: usize = 4;

/// How a frame is turned into the branch's inputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameSettings {
    /// Candidates per frame (K).
    pub candidates: usize,
    /// Points of the geometric branch's input.
    pub points: usize,
    /// Seeds the geometric branch chooses per frame (`None`: its own, the training's); an
    /// inference setting, no parameter depends on it ([`GeometricBranch::with_seeds`]).
    pub seeds: Option<usize>,
    /// Image size the encoder sees (width, height), multiples of 32.
    pub image_size: (usize, usize),
    /// Seed of the point sampling and the table-plane fit.
    pub seed: u64,
    /// Touching objects split by colour (the reasoner's [`crate::reasoner::ReasonerConfig`]).
    pub colour_split: Option<f64>,
    /// Each candidate squared up to its object's points before it is offered
    /// ([`crate::square_up`]); the policy's inputs stay the geometric branch's grasps.
    pub square_up: bool,
    /// Within each group of the order, the candidates whose gripper would not come down on another
    /// object's points on its way in first, then those squared up ([`crate::execution`]).
    pub execution_risks: bool,
}

/// The frozen inputs of one frame.
#[derive(Debug, Clone)]
pub struct SceneInputs {
    /// The cloud's workspace (table-plane crop), camera frame, m; shared with each
    /// [`GroundedGrasps`] ranked from it, so ranking copies no points.
    pub workspace: Arc<Vec<Point3<f64>>>,
    /// Object boxes from the cloud, largest first.
    pub boxes: Vec<ObjectBox>,
    /// Their features `[N_b, BOX_FEATURES]`.
    pub box_features: Tensor,
    /// Their descriptors `[N_b, OBJECT_FEATURES]` and crop appearance `[N_b, 1280]` (the object
    /// reasoner's inputs, [`crate::objects`]).
    pub descriptors: Tensor,
    pub appearance: Tensor,
    /// The K candidates (camera frame), best-scored first (squared up to their objects with
    /// [`FrameSettings::square_up`]), and their features `[K, C]` (the unrefined grasps').
    pub grasps: GraspGroup,
    pub candidates: Tensor,
    /// Candidate descriptors `[K, CANDIDATE_GEOMETRY]`.
    pub geometry: Tensor,
    /// The box each candidate lies in.
    pub candidate_boxes: Vec<Option<usize>>,
    /// With [`FrameSettings::execution_risks`], each candidate's ([`crate::execution`]); else
    /// empty.
    pub risks: Vec<ExecutionRisk>,
    /// With [`FrameSettings::execution_risks`] and a table found, what the camera shows between
    /// each candidate's fingers ([`mmgrasp_geometry::grip`]); else empty.
    pub grips: Vec<GripFeatures>,
    /// The table plane the workspace was cropped by (camera frame), if one was found.
    pub table: Option<Plane>,
    /// Image tokens `[h·w, 1280]` and the map's (rows, columns).
    pub image: Tensor,
    pub grid: (usize, usize),
}

/// The box (index) with a point within [`IN_BOX_M`] of `p`, the nearest such.
fn box_of(p: &Point3<f64>, boxes: &[ObjectBox], cloud: &[Point3<f64>]) -> Option<usize> {
    boxes
        .iter()
        .enumerate()
        .filter_map(|(i, b)| {
            let d = b
                .points
                .iter()
                .map(|&j| (cloud[j] - p).norm())
                .fold(f64::INFINITY, f64::min);
            (d < IN_BOX_M).then_some((i, d))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

/// Indices of the points of `input` that [`box_of`] puts in box `b`.
fn points_in_box(
    input: &[Point3<f64>],
    b: usize,
    boxes: &[ObjectBox],
    cloud: &[Point3<f64>],
) -> Vec<usize> {
    let own: Vec<&Point3<f64>> = boxes[b].points.iter().map(|&j| &cloud[j]).collect();
    let (lo, hi) = own.iter().fold(
        (
            Point3::from([f64::INFINITY; 3]),
            Point3::from([f64::NEG_INFINITY; 3]),
        ),
        |(lo, hi), p| (lo.inf(p), hi.sup(p)),
    );
    // Only the points near the box's bounds can be nearest to it.
    let near = |p: &Point3<f64>| (0..3).all(|a| p[a] > lo[a] - IN_BOX_M && p[a] < hi[a] + IN_BOX_M);
    (0..input.len())
        .filter(|&i| near(&input[i]) && box_of(&input[i], boxes, cloud) == Some(b))
        .collect()
}

/// Checks that a cloud can be used: not empty, every coordinate finite.
pub fn check_cloud(cloud: &[Point3<f64>]) -> Result<()> {
    if cloud.is_empty() {
        return Err(Error::BadInput("the cloud has no points".into()));
    }
    if let Some(i) = cloud
        .iter()
        .position(|p| !p.coords.iter().all(|c| c.is_finite()))
    {
        return Err(Error::BadInput(format!(
            "point {i} of the cloud is not finite: {:?}",
            cloud[i].coords.as_slice()
        )));
    }
    Ok(())
}

/// The branch's inputs for a cloud (camera frame, m) and the RGB image the intrinsics project into;
/// `reference` is the robot's base frame for spatial words (None: the camera's view of the table);
/// `feasible`, the robot's own test of a candidate (camera frame), e.g. its motion planner: each
/// object's candidates are then its best that pass.
#[allow(clippy::too_many_arguments)]
pub fn scene_inputs(
    cloud: &[Point3<f64>],
    rgb: &RgbImage,
    k: &Intrinsics,
    reference: Option<ReferenceFrame>,
    feasible: Option<Feasible>,
    geometric: &GeometricBranch,
    image: &ImageEncoder,
    settings: &FrameSettings,
    device: &Device,
) -> Result<SceneInputs> {
    check_cloud(cloud)?;
    let frame = workspace_and_input(cloud, settings.points, settings.seed);
    let (workspace, input) = (frame.workspace, frame.input);
    let reseeded = settings.seeds.map(|m| geometric.with_seeds(m));
    let geometric = reseeded.as_ref().unwrap_or(geometric);
    let fwd = geometric.forward(&input, None, device)?;
    let size = (rgb.width, rgb.height);
    let objects = object_inputs(
        &workspace,
        rgb,
        k,
        reference,
        image,
        frame.table.as_ref(),
        settings.colour_split,
        device,
    )?;
    let boxes = objects.boxes;
    // Every object gets candidates, so the target always has some to choose. The gripper is
    // checked against everything the camera saw, the table included, and its fingers opened for
    // the approach must clear the table: a grasp whose fingertips reach the table (the depth head's
    // favourite 3 cm on a lying marker or a bowl's rim) takes its best cell that clears. In
    // the simulation most of a grounded object's candidates had been rejected at planning as
    // "fingertips at the table", and the robot moved on to another object.
    let checks = CandidateChecks {
        collision_cloud: Some(cloud),
        clearance: frame.table.map(TableClearance::new),
        feasible,
    };
    // An object left without a candidate gets a second look on its own points.
    let every_box: Vec<usize> = (0..boxes.len()).collect();
    let cands = geometric.candidates_on_every_group(
        &input,
        &fwd,
        settings.candidates,
        CANDIDATES_PER_OBJECT,
        |g| box_of(&g.translation, &boxes, &workspace),
        &every_box,
        |b| points_in_box(&input, b, &boxes, &workspace),
        &checks,
    )?;
    let mut geometry = Vec::with_capacity(cands.grasps.len() * CANDIDATE_GEOMETRY);
    let mut candidate_boxes = Vec::with_capacity(cands.grasps.len());
    for g in &cands.grasps.grasps {
        let t = g.translation;
        let (u, v) = k.project(&t).unwrap_or((0.0, 0.0));
        geometry.extend([
            (u / f64::from(size.0)) as f32,
            (v / f64::from(size.1)) as f32,
            t.x as f32,
            t.y as f32,
            t.z as f32,
            g.score as f32,
            g.width as f32,
        ]);
        let colour = patch_colour(rgb, u, v, PATCH_RADIUS_PX).unwrap_or([0.0; 3]);
        geometry.extend(colour.map(|c| c as f32));
        let b = box_of(&t, &boxes, &workspace);
        match b {
            Some(b) => {
                geometry.extend(boxes[b].features(size));
                geometry.push(1.0);
            }
            None => geometry.extend([0.0; BOX_FEATURES + 1]),
        }
        candidate_boxes.push(b);
    }
    let n = cands.grasps.len();
    let mut grasps = cands.grasps;
    let squared_up = if settings.square_up {
        crate::square_up::square_up_candidates(
            &mut grasps,
            &candidate_boxes,
            &boxes,
            &workspace,
            cloud,
            frame.table,
            feasible,
        )
    } else {
        Vec::new()
    };
    let risks = if settings.execution_risks {
        crate::execution::execution_risks(
            &grasps,
            &candidate_boxes,
            &boxes,
            &workspace,
            &squared_up,
        )
    } else {
        Vec::new()
    };
    let grips = match frame.table {
        Some(table) if settings.execution_risks => {
            crate::execution::grip_features(&grasps, &boxes, &workspace, &table)
        }
        _ => Vec::new(),
    };
    let box_rows: Vec<f32> = boxes.iter().flat_map(|b| b.features(size)).collect();
    let x = image.input_resized(rgb, settings.image_size.0, settings.image_size.1)?;
    let f = image.features(&x)?;
    let (_, _, gh, gw) = f.map.dims4()?;
    Ok(SceneInputs {
        box_features: Tensor::from_vec(box_rows, (boxes.len(), BOX_FEATURES), device)?,
        descriptors: objects.descriptors,
        appearance: objects.appearance,
        boxes,
        workspace: Arc::new(workspace),
        grasps,
        candidates: cands.features,
        geometry: Tensor::from_vec(geometry, (n, CANDIDATE_GEOMETRY), device)?,
        candidate_boxes,
        risks,
        grips,
        table: frame.table,
        image: f.tokens.squeeze(0)?,
        grid: (gh, gw),
    })
}

/// One ranked candidate.
#[derive(Debug, Clone, PartialEq)]
pub struct RankedGrasp {
    /// The grasp, camera frame.
    pub grasp: Grasp,
    /// The policy's probability ω_k (eq. 8).
    pub probability: f64,
    /// Its rank by the geometric branch's score (0 = best).
    pub geometric_rank: usize,
    /// The object box it lies in.
    pub object: Option<usize>,
    /// With [`FrameSettings::execution_risks`], its risk in execution ([`crate::execution`]).
    pub risk: Option<ExecutionRisk>,
    /// With [`SceneInputs::grips`], what the camera shows between its fingers.
    pub grip: Option<GripFeatures>,
}

/// What an instruction-conditioned prediction returns.
#[derive(Debug, Clone, Default)]
pub struct GroundedGrasps {
    /// The candidates in [`Grounder::order`] (by default the grounded object's first, each
    /// object's most probable first): the first is the chosen grasp.
    pub ranked: Vec<RankedGrasp>,
    /// The object boxes found in the cloud (camera frame, pixels).
    pub boxes: Vec<ObjectBox>,
    /// The workspace the boxes' point indices refer to (camera frame, m).
    pub workspace: Arc<Vec<Point3<f64>>>,
    /// The table plane (camera frame), if the frame showed one.
    pub table: Option<Plane>,
    /// Words of the instruction the text encoder's vocabulary splits into pieces or does not know.
    pub unknown_words: Vec<String>,
    /// With a grounding head: its probability per box of [`Self::boxes`] (without "none"),
    /// the object it grounds the instruction in being the most probable.
    pub box_probabilities: Option<Vec<f64>>,
    /// With the object reasoner: its probability that no object fits the instruction.
    pub none_probability: Option<f64>,
    /// "Not found": the probability of none reached the model's threshold, or the instruction
    /// gives nothing to ground ([`Self::nothing_to_ground`]); the ranking is kept for
    /// inspection, but no grasp should be executed.
    pub not_found: bool,
    /// No noun phrase and no word of any property the instruction models read ("xyzzy
    /// frobnicate"; [`mmgrasp_synth::instructions::nothing_to_ground`]): "not found" whatever
    /// the threshold, since no object can be meant.
    pub nothing_to_ground: bool,
    /// With [`Grounder::exclusivity`]: the rule as applied, when the target's noun is no training
    /// name ([`crate::exclusivity`]); [`Self::box_probabilities`] are then the weighted ones.
    pub exclusivity: Option<Exclusivity>,
    /// With [`Grounder::relations_by_parts`]: the parts a spatial relation was grounded by
    /// ([`crate::composition`]); [`Self::box_probabilities`] are then the joined ones.
    pub relation: Option<RelationParts>,
    /// With [`Grounder::nearest_names`]: the training name an unfamiliar name was asked again by
    /// ([`crate::nearest_name`]); [`Self::box_probabilities`] are then the joined ones.
    pub nearest_name: Option<NearestName>,
    /// With [`Grounder::colours`]: the target's colour as asked by itself ([`crate::colours`]; a
    /// relation's parts are weighted by their colours without it being reported here).
    pub colour: Option<ColourPart>,
    /// With [`Grounder::training_verbs`]: the instruction as also asked with a training verb, when
    /// its request verb was a held-out one ([`crate::request`]); [`Self::box_probabilities`] and
    /// [`Self::none_probability`] are then the joined ones.
    pub training_verb: Option<String>,
}

/// At or above this probability of none, an answer that is not refused carries a warning: the
/// reasoner doubts that any object fits. It speaks for models whose threshold is off or above it;
/// the shipped model's (0.201654 since the thirty-third session) refuses every answer it would
/// mark.
pub const DOUBTFUL_NONE_PROBABILITY: f64 = 0.5;

impl GroundedGrasps {
    /// Answered, but the reasoner thinks no object fits as likely as not.
    pub fn doubtful(&self) -> bool {
        !self.not_found
            && self
                .none_probability
                .is_some_and(|p| p >= DOUBTFUL_NONE_PROBABILITY)
    }

    /// The chosen grasp (None when the geometric branch found no candidate).
    pub fn chosen(&self) -> Option<&RankedGrasp> {
        self.ranked.first()
    }

    /// The object box the chosen grasp lies in.
    pub fn grounded_object(&self) -> Option<&ObjectBox> {
        self.chosen()?.object.map(|b| &self.boxes[b])
    }
}

/// The whole pipeline, loaded once.
pub struct Grounder {
    pub geometric: GeometricBranch,
    pub text: TextEncoder,
    pub image: ImageEncoder,
    pub policy: SemanticBranch,
    pub settings: FrameSettings,
    pub device: Device,
    /// The order of the ranked grasps.
    pub order: CandidateOrder,
    /// Whether a target noun that is no training name is resolved by mutual exclusivity
    /// ([`crate::exclusivity`]).
    pub exclusivity: bool,
    /// Whether a spatial relation ("the cup left of the red box") is grounded by its parts, the
    /// target's name and the anchor's, joined by where the boxes stand ([`crate::composition`]).
    pub relations_by_parts: bool,
    /// Whether a name that is no training name ("saucer") is also asked by the nearest training
    /// category's label ("plate"), the answers joined ([`crate::nearest_name::with_nearest`]).
    pub nearest_names: bool,
    /// The training names' embeddings for [`Self::nearest_names`], computed on first use.
    pub name_vectors: crate::nearest_name::NameVectors,
    /// Whether a colour named with the target or a relation's anchor ("the white can") is also
    /// asked by itself ("grasp a white object"), the boxes weighted by that answer
    /// ([`crate::colours`]).
    pub colours: bool,
    /// Whether an instruction whose request verb no training instruction used ("hand me the
    /// drill") is also asked with a training verb ("give me the drill"), "none" as that answer
    /// says ([`crate::request`]), when no nearest name was asked.
    pub training_verbs: bool,
}

/// How [`Grounder::rank`] orders the candidates.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CandidateOrder {
    /// Every candidate on the grounding head's most probable object first, each object's in the
    /// policy's order ([`crate::ranking::box_first`]; the policy's order without a grounding head).
    #[default]
    BoxFirst,
    /// By eq. 8's probability alone ([`crate::ranking::by_policy`]).
    Policy,
    /// Every candidate on a box at least [`crate::ranking::LIKELY_BOX_FRACTION`] as probable as the
    /// most probable one, best geometric score first, then box first
    /// ([`crate::ranking::likely_boxes_by_score`]; box first without a grounding head).
    LikelyBoxesByScore,
    /// As [`Self::LikelyBoxesByScore`], the likely boxes' candidates by the hold model's
    /// probability ([`crate::hold`]) instead of the geometric score, when the frame has their
    /// grip measures ([`SceneInputs::grips`]).
    LikelyBoxesByHold,
}

impl Grounder {
    /// What the likely boxes' pool is ranked by: the hold model's log-odds with
    /// [`CandidateOrder::LikelyBoxesByHold`] when the frame has every candidate's grip measures,
    /// else the geometric score.
    fn pool_scores(&self, x: &SceneInputs) -> Vec<f64> {
        if self.order == CandidateOrder::LikelyBoxesByHold && x.grips.len() == x.grasps.len() {
            x.grips
                .iter()
                .map(|f| crate::hold::FITTED.logit(f))
                .collect()
        } else {
            x.grasps.grasps.iter().map(|g| g.score).collect()
        }
    }

    /// Grasps for `instruction` on a cloud (camera frame, m) and its RGB image; `reference` is the
    /// robot's base frame that "left of" refers to (None: the camera's view).
    pub fn predict(
        &self,
        cloud: &[Point3<f64>],
        rgb: &RgbImage,
        k: &Intrinsics,
        reference: Option<ReferenceFrame>,
        instruction: &str,
    ) -> Result<GroundedGrasps> {
        self.predict_for_robot(cloud, rgb, k, reference, None, instruction)
    }

    /// [`Self::predict`] for a robot that may test candidates itself ([`scene_inputs`]'s
    /// `feasible`): every object's candidates are then ones it can execute.
    pub fn predict_for_robot(
        &self,
        cloud: &[Point3<f64>],
        rgb: &RgbImage,
        k: &Intrinsics,
        reference: Option<ReferenceFrame>,
        feasible: Option<Feasible>,
        instruction: &str,
    ) -> Result<GroundedGrasps> {
        let x = self.prepare_with(cloud, rgb, k, reference, feasible)?;
        self.rank(&x, instruction)
    }

    /// The instruction-independent part: candidates, boxes and image tokens of a frame (to rank
    /// several instructions on one frame without repeating it).
    pub fn prepare(
        &self,
        cloud: &[Point3<f64>],
        rgb: &RgbImage,
        k: &Intrinsics,
        reference: Option<ReferenceFrame>,
    ) -> Result<SceneInputs> {
        self.prepare_with(cloud, rgb, k, reference, None)
    }

    fn prepare_with(
        &self,
        cloud: &[Point3<f64>],
        rgb: &RgbImage,
        k: &Intrinsics,
        reference: Option<ReferenceFrame>,
        feasible: Option<Feasible>,
    ) -> Result<SceneInputs> {
        scene_inputs(
            cloud,
            rgb,
            k,
            reference,
            feasible,
            &self.geometric,
            &self.image,
            &self.settings,
            &self.device,
        )
    }

    /// Ranks a prepared frame's candidates for `instruction` (eq. 1-8).
    pub fn rank(&self, x: &SceneInputs, instruction: &str) -> Result<GroundedGrasps> {
        let unknown_words = self.text.unknown_words(instruction)?;
        let text = self.text.encode(&[instruction])?.tokens.squeeze(0)?;
        if x.grasps.is_empty() {
            return Ok(GroundedGrasps {
                ranked: Vec::new(),
                boxes: x.boxes.clone(),
                workspace: Arc::clone(&x.workspace),
                table: x.table,
                unknown_words,
                box_probabilities: None,
                none_probability: None,
                not_found: false,
                nothing_to_ground: false,
                exclusivity: None,
                relation: None,
                nearest_name: None,
                colour: None,
                training_verb: None,
            });
        }
        let out = self.policy.forward_all(&SemanticInput {
            text,
            image: x.image.clone(),
            grid: x.grid,
            boxes: x.box_features.clone(),
            objects: x.descriptors.clone(),
            appearance: x.appearance.clone(),
            candidates: x.candidates.clone(),
            geometry: x.geometry.clone(),
            candidate_boxes: x.candidate_boxes.clone(),
        })?;
        let cfg = self.policy.config();
        let mut box_probability: Option<Vec<f32>> = out
            .boxes
            .as_ref()
            .map(|b| candle_nn::ops::softmax(b, 0)?.to_vec1())
            .transpose()?;
        let frame = crate::asking::Asking {
            branch: &self.policy,
            text: &self.text,
            objects: &x.descriptors,
            appearance: &x.appearance,
        };
        let exclusivity = match (&mut box_probability, self.exclusivity) {
            (Some(p), true) => {
                let rule = crate::exclusivity::resolve(&frame, instruction)?;
                if let Some(e) = &rule {
                    *p = crate::exclusivity::exclusive(p, &e.unnamed);
                }
                rule
            }
            _ => None,
        };
        let relation = match (&mut box_probability, self.relations_by_parts) {
            (Some(p), true) => crate::composition::resolve(
                &frame,
                instruction,
                p,
                self.nearest_names.then_some(&self.name_vectors),
                self.colours,
            )?
            .map(|(parts, joined)| {
                *p = joined;
                parts
            }),
            _ => None,
        };
        let nearest_name = match (&mut box_probability, self.nearest_names, &relation) {
            (Some(p), true, None) => {
                crate::nearest_name::resolve(&frame, &self.name_vectors, instruction, p)?.map(
                    |(name, joined)| {
                        *p = joined;
                        name
                    },
                )
            }
            _ => None,
        };
        let training_verb = match (
            &mut box_probability,
            self.training_verbs,
            &relation,
            &nearest_name,
        ) {
            (Some(p), true, None, None) => {
                crate::request::resolve(&frame, instruction, p)?.map(|(asked, joined)| {
                    *p = joined;
                    asked
                })
            }
            _ => None,
        };
        let colour = match (&mut box_probability, self.colours, &relation) {
            (Some(p), true, None) => {
                crate::colours::resolve(&frame, instruction, p)?.map(|(part, joined)| {
                    *p = joined;
                    part
                })
            }
            _ => None,
        };
        let none_probability = match (&box_probability, &cfg.reasoner) {
            (Some(p), Some(_)) => Some(f64::from(p[0])),
            _ => None,
        };
        let nothing_to_ground = cfg.reasoner.is_some()
            && mmgrasp_synth::instructions::nothing_to_ground(instruction, cfg.named_categories());
        let not_found = nothing_to_ground
            || none_probability
                .zip(cfg.not_found_threshold)
                .is_some_and(|(p, t)| p >= t);
        let p: Vec<f32> = candle_nn::ops::softmax(&out.logits, 0)?.to_vec1()?;
        let order = match self.order {
            CandidateOrder::BoxFirst => crate::ranking::box_first_or_policy(
                &p,
                box_probability.as_deref(),
                &x.candidate_boxes,
                &x.risks,
            ),
            CandidateOrder::Policy => crate::ranking::by_policy(&p),
            CandidateOrder::LikelyBoxesByScore | CandidateOrder::LikelyBoxesByHold => {
                match box_probability.as_deref() {
                    Some(b) => crate::ranking::likely_boxes_by_score(
                        &p,
                        b,
                        &x.candidate_boxes,
                        &self.pool_scores(x),
                        &x.risks,
                        crate::ranking::LIKELY_BOX_FRACTION,
                    ),
                    None => crate::ranking::by_policy(&p),
                }
            }
        };
        let ranked: Vec<RankedGrasp> = order
            .into_iter()
            .map(|i| RankedGrasp {
                grasp: x.grasps.grasps[i],
                probability: f64::from(p[i]),
                geometric_rank: i,
                object: x.candidate_boxes[i],
                risk: x.risks.get(i).copied(),
                grip: x.grips.get(i).copied(),
            })
            .collect();
        // Row 0 of the head's softmax is "none"; the boxes follow.
        let box_probabilities = box_probability
            .as_ref()
            .map(|p| p.iter().skip(1).map(|&v| f64::from(v)).collect());
        Ok(GroundedGrasps {
            ranked,
            boxes: x.boxes.clone(),
            workspace: Arc::clone(&x.workspace),
            table: x.table,
            unknown_words,
            box_probabilities,
            none_probability,
            not_found,
            nothing_to_ground,
            exclusivity,
            relation,
            nearest_name,
            colour,
            training_verb,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_answer_is_doubtful_from_half_a_probability_of_none_unless_refused() {
        let answer = |none: Option<f64>, not_found: bool| GroundedGrasps {
            none_probability: none,
            not_found,
            ..GroundedGrasps::default()
        };
        assert!(!answer(None, false).doubtful());
        assert!(!answer(Some(0.49), false).doubtful());
        assert!(answer(Some(DOUBTFUL_NONE_PROBABILITY), false).doubtful());
        // A refusal is an answer of its own, not a doubtful grasp.
        assert!(!answer(Some(0.99), true).doubtful());
    }

    #[test]
    fn bad_clouds_are_errors_that_name_the_problem() {
        let e = check_cloud(&[]).unwrap_err().to_string();
        assert!(e.contains("no points"), "{e}");
        let mut c = vec![Point3::new(0.0, 0.0, 0.5); 4];
        assert!(check_cloud(&c).is_ok());
        c[2].y = f64::INFINITY;
        let e = check_cloud(&c).unwrap_err().to_string();
        assert!(e.contains("point 2") && e.contains("not finite"), "{e}");
    }

    #[test]
    fn a_candidate_is_in_the_box_whose_points_are_near() {
        let cloud = vec![Point3::new(0.0, 0.0, 0.5), Point3::new(0.2, 0.0, 0.5)];
        let b = |i: usize| ObjectBox {
            points: vec![i],
            image: [0.0; 4],
            centroid: cloud[i],
            extent: mmgrasp_geometry::Vector3::zeros(),
            colour: [0.0; 3],
        };
        let boxes = [b(0), b(1)];
        assert_eq!(
            box_of(&Point3::new(0.19, 0.0, 0.5), &boxes, &cloud),
            Some(1)
        );
        assert_eq!(box_of(&Point3::new(0.1, 0.0, 0.5), &boxes, &cloud), None);
    }
}
