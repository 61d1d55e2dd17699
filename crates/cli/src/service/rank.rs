//! The ranking step of a prediction: the geometric branch's scored grasps, or, with an
//! instruction, the semantic branch's choice among its K candidates (eq. 8).

use mmgrasp_data::image::{LabelImage, RgbImage};
use mmgrasp_data::Intrinsics;
use mmgrasp_geometry::{Grasp, Point3};
use mmgrasp_net::validation::FrameOptions;
use mmgrasp_sensor::segmentation::segment_at;
use mmgrasp_sensor::{BaseFromCamera, Frame, PointCloud, SensorError};

use super::{PredictRequest, Predictor, ServiceError};
use crate::report::{FoundObjectOut, InstructionOut};

/// At or above this probability, an object the instruction means that has no candidate grasp
/// gets no grasp on another object instead ([`InstructionOut::ungraspable`]); below it, a warning
/// only (the probability may be split between boxes of one object).
pub const UNGRASPABLE_MIN_PROBABILITY: f64 = 0.5;

/// One ranked grasp and what the instruction said of it.
#[derive(Debug, Clone, Copy)]
pub(super) struct Candidate {
    /// The grasp, camera frame.
    pub grasp: Grasp,
    /// The policy's probability, with an instruction.
    pub probability: Option<f64>,
    /// The object box it lies in, with an instruction.
    pub object: Option<usize>,
}

/// Ranked grasps (camera frame), best first, with what the instruction added.
pub(super) struct Ranked {
    /// The candidates, best first.
    pub candidates: Vec<Candidate>,
    /// The instruction, its object fields left for the caller: the returned grasp 0 is the first
    /// ranked one the gripper checks keep, and its object is the one to report.
    pub instruction: Option<InstructionOut>,
    /// The objects found (with an instruction): centroid in the output frame, m, and image box, px.
    pub found: Vec<([f64; 3], [f64; 4])>,
}

impl Predictor {
    /// Ranks the grasps of `cloud` (camera frame) for `req`; warnings are appended.
    pub(super) fn rank(
        &self,
        req: &PredictRequest,
        cloud: &PointCloud,
        image: Option<&(RgbImage, Intrinsics)>,
        base: Option<BaseFromCamera>,
        segments: Option<(&LabelImage, Intrinsics)>,
        warnings: &mut Vec<String>,
    ) -> Result<Ranked, ServiceError> {
        let Some(text) = &req.instruction else {
            let g = self
                .model
                .predict(
                    &cloud.points,
                    &FrameOptions {
                        // The service runs its own check with the request's gripper.
                        collision_filter: false,
                        table_clearance_m: None,
                        max_approach_deg: None,
                        ..self.model.options(req.points, req.seed)
                    },
                )
                .map_err(|e| ServiceError::Internal(format!("{e:#}")))?;
            return Ok(Ranked {
                candidates: g
                    .grasps
                    .into_iter()
                    .map(|grasp| Candidate {
                        grasp,
                        probability: None,
                        object: None,
                    })
                    .collect(),
                instruction: None,
                found: Vec::new(),
            });
        };
        let text = text.trim();
        if text.is_empty() {
            return Err(SensorError::invalid("instruction", "is empty").into());
        }
        let Some((rgb, k)) = image else {
            return Err(SensorError::invalid(
                "instruction",
                "needs the RGB image: send an RGB-D frame with rgb (a bare cloud has no image to ground the words in)",
            )
            .into());
        };
        let g = self
            .grounder()?
            .predict(
                &cloud.points,
                rgb,
                k,
                base.map(|b| mmgrasp_semantic::reference::ReferenceFrame::from_base(b.0)),
                text,
            )
            .map_err(|e| ServiceError::Internal(e.to_string()))?;
        if !g.unknown_words.is_empty() {
            warnings.push(format!(
                "the text encoder does not know {:?} (split into word pieces)",
                g.unknown_words
            ));
        }
        let to_frame = |p: Point3<f64>| match (req.frame, base) {
            (Frame::Base, Some(t)) => t.0 * p,
            _ => p,
        };
        let segment = |b: &mmgrasp_semantic::boxes::ObjectBox| {
            let (labels, k) = segments?;
            let on = b
                .points
                .iter()
                .map(|&i| segment_at(labels, &k, &g.workspace[i]).map(u32::from));
            mmgrasp_semantic::samples::majority(on).and_then(|s| u8::try_from(s).ok())
        };
        let mut instruction = InstructionOut {
            text: text.to_string(),
            unknown_words: g.unknown_words.clone(),
            object_index: None,
            object_centroid_m: None,
            object_box_px: None,
            objects_found: g.boxes.len(),
            not_found: g.not_found,
            ungraspable: false,
            nothing_to_ground: g.nothing_to_ground,
            none_probability: g.none_probability,
            objects: g
                .boxes
                .iter()
                .enumerate()
                .map(|(i, b)| FoundObjectOut {
                    centroid_m: to_frame(b.centroid).coords.into(),
                    box_px: b.image,
                    probability: g.box_probabilities.as_ref().map(|p| p[i]),
                    candidates: g.ranked.iter().filter(|r| r.object == Some(i)).count(),
                    segment: segment(b),
                })
                .collect(),
            relation: g.relation.clone(),
            nearest_name: g.nearest_name.clone(),
            colour: g.colour.clone(),
            training_verb: g.training_verb.clone(),
        };
        if let Some((index, p)) = ungraspable_grounded_object(&instruction) {
            let o = &instruction.objects[index];
            let what = format!(
                "the object the instruction most likely means (object {index}, probability {p:.2}, box {:?} px) has no candidate grasp",
                o.box_px
            );
            if p >= UNGRASPABLE_MIN_PROBABILITY && !g.not_found {
                instruction.ungraspable = true;
                instruction.object_index = Some(index);
                instruction.object_centroid_m = Some(o.centroid_m);
                instruction.object_box_px = Some(o.box_px);
                warnings.push(format!("{what}; no grasp returned"));
            } else {
                warnings.push(format!("{what}; the grasps returned are on other objects"));
            }
        }
        if g.doubtful() {
            warnings.push(crate::instructed::doubt(&g, text));
        }
        if let Some(w) = g
            .nearest_name
            .as_ref()
            .and_then(crate::instructed::second_meaning)
        {
            warnings.push(w);
        }
        if g.nothing_to_ground {
            warnings.push(format!(
                "not found: {text:?} names no object, class, use, colour or shape the instruction models know; no grasp returned"
            ));
        } else if g.not_found {
            warnings.push(format!(
                "not found: no object in view fits {text:?} (probability of none {:.2}); no grasp returned",
                g.none_probability.unwrap_or(1.0)
            ));
        }
        Ok(Ranked {
            // "Not found" and an ungraspable object are answers, not grasps: nothing to execute.
            candidates: g
                .ranked
                .iter()
                .filter(|_| !g.not_found && !instruction.ungraspable)
                .map(|r| Candidate {
                    grasp: r.grasp,
                    probability: Some(r.probability),
                    object: r.object,
                })
                .collect(),
            instruction: Some(instruction),
            found: g
                .boxes
                .iter()
                .map(|b| (to_frame(b.centroid).coords.into(), b.image))
                .collect(),
        })
    }
}

/// The object the grounding head finds most probable and its probability, when it has no
/// candidate grasp (a plate lying flat, or out of the gripper's reach).
fn ungraspable_grounded_object(i: &InstructionOut) -> Option<(usize, f64)> {
    let (index, o, p) = i
        .objects
        .iter()
        .enumerate()
        .filter_map(|(k, o)| Some((k, o, o.probability?)))
        .max_by(|a, b| a.2.total_cmp(&b.2))?;
    (o.candidates == 0).then_some((index, p))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_grounded_object_without_candidates_is_named_in_a_warning() {
        let object = |probability: f64, candidates: usize| FoundObjectOut {
            centroid_m: [0.0; 3],
            box_px: [1.0, 2.0, 3.0, 4.0],
            probability: Some(probability),
            candidates,
            segment: None,
        };
        let mut i = InstructionOut {
            text: "give me the blue plate".into(),
            unknown_words: Vec::new(),
            object_index: Some(0),
            object_centroid_m: None,
            object_box_px: None,
            objects_found: 2,
            not_found: false,
            ungraspable: false,
            nothing_to_ground: false,
            none_probability: Some(0.01),
            objects: vec![object(0.01, 4), object(0.98, 0)],
            relation: None,
            nearest_name: None,
            colour: None,
            training_verb: None,
        };
        assert_eq!(ungraspable_grounded_object(&i), Some((1, 0.98)));
        i.objects[1].candidates = 2;
        assert_eq!(ungraspable_grounded_object(&i), None);
        i.objects.iter_mut().for_each(|o| o.probability = None);
        assert_eq!(ungraspable_grounded_object(&i), None);
    }
}
