//! Spatial relations by their parts: "grasp the cup left of the red box" grounded as "grasp the
//! cup" and "give me the red box" apart, by the reasoner, then joined by where the boxes stand.
//!
//! Why: the reasoner grounds names far better than relations (test scenes, held-out phrasings,
//! 2026-12-22: names 75 / 56 / 57 %, relations 71 / 57 / 49 % by split, and in the simulation 6 of
//! seeds 0-99's 10 wrong first choices on training categories were relations), although a relation
//! is two names and a comparison of two centroids the descriptors hold exactly.

use mmgrasp_synth::instructions::{split_relation, SIDES, SPATIAL_MARGIN_M};
use serde::{Deserialize, Serialize};

use crate::asking::{reweighted, Asking};
use crate::nearest_name::{self, NameVectors, NearestName};
use crate::objects::{CENTROID_COLUMN, SHAPE_UNITS_PER_M};
use crate::Result;

/// The template an anchor is asked for by ("give me the red box").
pub const ANCHOR_TEMPLATE: &str = "give me the";

/// Weight of a box that stands on no anchor's side, so that a relation whose anchor was not found
/// falls back to the target's name.
pub const OFF_SIDE_FLOOR: f32 = 0.02;

/// +1 for "left of" (larger y in the reference frame), −1 for "right of".
pub fn side_sign(side: &str) -> Option<f32> {
    match SIDES.iter().position(|s| *s == side)? {
        0 => Some(1.0),
        _ => Some(-1.0),
    }
}

/// The answer over "none" and the boxes `[1 + N_b]` for a relation: the target's answer `target`
/// times, per box, the anchor answer's probability (`anchor`, boxes renormalised) of the boxes it
/// stands on the `sign` side of by at least the generator's margin (`lateral`: each box's y in the
/// reference frame, descriptor units), plus [`OFF_SIDE_FLOOR`]; the boxes' total of `target` kept,
/// "none" as `target` has it.
pub fn by_parts(target: &[f32], anchor: &[f32], lateral: &[f32], sign: f32) -> Vec<f32> {
    let margin = (SPATIAL_MARGIN_M * SHAPE_UNITS_PER_M) as f32;
    let anchors: f32 = anchor[1..].iter().sum::<f32>().max(f32::MIN_POSITIVE);
    let on_side: Vec<f32> = lateral
        .iter()
        .map(|&y| {
            lateral
                .iter()
                .zip(&anchor[1..])
                .filter(|(&ya, _)| sign * (y - ya) >= margin)
                .map(|(_, &p)| p / anchors)
                .sum::<f32>()
        })
        .collect();
    let weight: Vec<f32> = on_side.iter().map(|s| s + OFF_SIDE_FLOOR).collect();
    reweighted(target, &weight)
}

/// A relation as grounded by its parts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RelationParts {
    /// The target's part as asked for ("grasp the cup").
    pub target: String,
    /// "left of" or "right of".
    pub side: String,
    /// The anchor's part as asked for ("give me the red box").
    pub anchor: String,
    /// With nearest names ([`crate::nearest_name`]): the training name an unfamiliar target or
    /// anchor name was also asked by.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_name: Option<NearestName>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub anchor_name: Option<NearestName>,
}

/// Words people put between a relation's target and its side ("the cup to the left of the box").
const SIDE_LEADS: [&str; 3] = [" to the", " on the", " just"];

/// The two parts of a relation instruction, as the reasoner is asked them: "grasp the cup to the
/// left of the red box" → "grasp the cup", "left of", "give me the red box".
pub fn parts(instruction: &str) -> Option<RelationParts> {
    let (target, side, anchor) = split_relation(instruction)?;
    let target = SIDE_LEADS
        .iter()
        .fold(target, |t, lead| t.strip_suffix(lead).unwrap_or(t));
    Some(RelationParts {
        target: target.to_owned(),
        side: side.to_owned(),
        anchor: format!("{ANCHOR_TEMPLATE} {anchor}"),
        target_name: None,
        anchor_name: None,
    })
}

/// The answer over "none" and the boxes `[1 + N_b]` for a relation `instruction` on a frame's
/// boxes by its parts ([`by_parts`]), `own` (the reasoner's answer to the whole instruction)
/// multiplied in; with `names`, each part's unfamiliar name also asked by its nearest training
/// name ([`crate::nearest_name`]: "the saucer left of the tin can" → "give me the plate" and "give
/// me the can"); with `colours`, each part weighted by the answer to its colour
/// ([`crate::colours`]: "the cup left of the red box" → "grasp a red object" for the anchor). None
/// when the instruction is no "… left of / right of the …" relation, there are no boxes or the
/// branch has no object reasoner.
pub fn resolve(
    frame: &Asking,
    instruction: &str,
    own: &[f32],
    names: Option<&NameVectors>,
    colours: bool,
) -> Result<Option<(RelationParts, Vec<f32>)>> {
    let (Some(mut parts), true) = (parts(instruction), frame.boxes()? > 0) else {
        return Ok(None);
    };
    let Some(sign) = side_sign(&parts.side) else {
        return Ok(None);
    };
    let (Some(mut target), Some(mut anchor)) =
        (frame.ask(&parts.target)?, frame.ask(&parts.anchor)?)
    else {
        return Ok(None);
    };
    let RelationParts {
        target: target_text,
        anchor: anchor_text,
        target_name,
        anchor_name,
        ..
    } = &mut parts;
    for (text, answer, nearest) in [
        (&*target_text, &mut target, target_name),
        (&*anchor_text, &mut anchor, anchor_name),
    ] {
        if let Some(names) = names {
            if let Some((name, joined)) = nearest_name::resolve(frame, names, text, answer)? {
                (*nearest, *answer) = (Some(name), joined);
            }
        }
        if colours {
            if let Some((_, joined)) = crate::colours::resolve(frame, text, answer)? {
                *answer = joined;
            }
        }
    }
    let lateral: Vec<f32> = frame
        .objects
        .narrow(1, CENTROID_COLUMN + 1, 1)?
        .flatten_all()?
        .to_vec1()?;
    let joined = by_parts(&with_own(&target, own), &anchor, &lateral, sign);
    Ok(Some((parts, joined)))
}

/// `target` times `own`, row by row, renormalised (`target` itself when the product vanishes).
pub fn with_own(target: &[f32], own: &[f32]) -> Vec<f32> {
    let product: Vec<f32> = target.iter().zip(own).map(|(a, b)| a * b).collect();
    let total: f32 = product.iter().sum();
    if total > 0.0 {
        product.iter().map(|v| v / total).collect()
    } else {
        target.to_vec()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_target_on_the_anchors_side_wins() {
        // Boxes: cup A at y = 2 dm, cup B at y = −2, the red box at 0; "the cup left of the red box".
        let target = [0.1, 0.45, 0.44, 0.01];
        let anchor = [0.1, 0.05, 0.05, 0.8];
        let y = [2.0, -2.0, 0.0];
        let left = by_parts(&target, &anchor, &y, side_sign("left of").unwrap());
        assert!(left[1] > 10.0 * left[2], "{left:?}");
        let right = by_parts(&target, &anchor, &y, side_sign("right of").unwrap());
        assert!(right[2] > 10.0 * right[1], "{right:?}");
        assert_eq!(left[0], target[0]);
        assert!((left[1..].iter().sum::<f32>() - 0.9).abs() < 1e-5);
        // Within the margin is on no side.
        let near = by_parts(&target, &anchor, &[0.3, 0.1, 0.0], 1.0);
        assert!((near[1] / near[2] - 0.45 / 0.44).abs() < 1e-4, "{near:?}");
        assert_eq!(side_sign("next to"), None);
    }

    #[test]
    fn a_relation_splits_into_the_targets_and_the_anchors_names() {
        let p = parts("grasp the cup left of the red box").unwrap();
        assert_eq!(
            (p.target.as_str(), p.side.as_str(), p.anchor.as_str()),
            ("grasp the cup", "left of", "give me the red box")
        );
        let p = parts("pick up the mug to the right of the green bowl").unwrap();
        assert_eq!(p.target, "pick up the mug");
        assert_eq!(p.side, "right of");
        assert_eq!(parts("give me the cup"), None);
    }

    #[test]
    fn the_whole_relations_answer_multiplies_in_unless_it_vanishes() {
        let joined = with_own(&[0.2, 0.4, 0.4], &[0.5, 0.5, 0.0]);
        assert!(
            (joined[0] - 1.0 / 3.0).abs() < 1e-6 && joined[2] == 0.0,
            "{joined:?}"
        );
        assert_eq!(with_own(&[0.2, 0.8], &[1.0, 0.0]), vec![1.0, 0.0]);
        assert_eq!(
            with_own(&[0.0, 1.0], &[1.0, 0.0]),
            vec![0.0, 1.0],
            "no product: target"
        );
    }
}
