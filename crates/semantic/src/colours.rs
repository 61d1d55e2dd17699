//! A colour asked by itself: "pick up the white can" is also asked as "grasp a white object", and
//! each box's probability is weighted by that answer (a relation's target and anchor alike, in
//! [`crate::composition`]).
//!
//! Why: the reasoner reads a colour alone far better than inside a name. Training names carry no
//! colour; only a relation's anchor does ("left of the red box"). On docs/sample (2026-12-24),
//! "grasp a white object" and "grasp a pink object" each put 1.00 on their can. "Pick up the white
//! can" gave the pink can 0.70, and "pick up the pink cylinder" went to the grey spray bottle,
//! its noun asked again as "bottle".

use mmgrasp_synth::instructions::target_colour;
use serde::{Deserialize, Serialize};

use crate::asking::{reweighted, Asking};
use crate::Result;

/// The training template a colour is asked by ("grasp a red object").
pub const COLOUR_TEMPLATE: &str = "grasp a";

/// Added to every box's weight, so that a colour the reasoner finds on no box (its answer all
/// "none") leaves the name's answer as it was, and a box the colour answer misses can still win
/// on its name when that is very much surer. 1e-4 since 2026-12-25 (0.001 before): "the pink
/// cylinder" ("cylinder" asked again as "bottle", similarity 0.47) put 2 000 times more on the
/// grey spray bottle than on the pink can, which outweighed 0.001 but not 1e-4; on the test scenes
/// the change moved 5 of 27 711 answers, 4 of them to the right object.
pub const OFF_COLOUR_FLOOR: f32 = 1e-4;

/// The rule as applied to one answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ColourPart {
    /// The target's colour word ("white").
    pub colour: String,
    /// The instruction it was asked by ("grasp a white object").
    pub asked: String,
}

/// The colour question of `instruction`, when it names its target with a palette colour before a
/// noun ([`target_colour`]).
pub fn question(instruction: &str) -> Option<ColourPart> {
    let colour = target_colour(instruction)?;
    Some(ColourPart {
        colour: colour.to_owned(),
        asked: format!("{COLOUR_TEMPLATE} {colour} object"),
    })
}

/// `p` over "none" and the boxes `[1 + N_b]` with each box weighted by its probability in the
/// colour's answer `colour` `[1 + N_b]` plus [`OFF_COLOUR_FLOOR`]; the boxes' total and "none" kept
/// ([`reweighted`]).
pub fn with_colour(p: &[f32], colour: &[f32]) -> Vec<f32> {
    let weight: Vec<f32> = colour[1..].iter().map(|c| c + OFF_COLOUR_FLOOR).collect();
    reweighted(p, &weight)
}

/// `p`, the answer to `instruction` over "none" and the boxes, weighted by the answer to its
/// colour question ([`with_colour`]); None when the instruction names no colour, there are no
/// boxes or the branch has no object reasoner.
pub fn resolve(
    frame: &Asking,
    instruction: &str,
    p: &[f32],
) -> Result<Option<(ColourPart, Vec<f32>)>> {
    let (Some(part), true) = (question(instruction), frame.boxes()? > 0) else {
        return Ok(None);
    };
    let Some(colour) = frame.ask(&part.asked)? else {
        return Ok(None);
    };
    let joined = with_colour(p, &colour);
    Ok(Some((part, joined)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_colours_answer_decides_between_boxes_of_one_name() {
        assert_eq!(
            question("pick up the white can").map(|q| q.asked),
            Some("grasp a white object".to_owned())
        );
        assert_eq!(question("grasp a white object"), None);
        // The name gives the pink can 0.7 and the white can 0.3; the colour knows the white one.
        let q = with_colour(&[0.0, 0.7, 0.3], &[0.0, 0.0, 1.0]);
        assert!(q[2] > 5.0 * q[1], "{q:?}");
        assert!((q[1] + q[2] - 1.0).abs() < 1e-6);
        // A colour found on no box leaves the name's answer, "none" included.
        let q = with_colour(&[0.2, 0.5, 0.3], &[1.0, 0.0, 0.0]);
        assert!(
            (q[0] - 0.2).abs() < 1e-6 && (q[1] - 0.5).abs() < 1e-6,
            "{q:?}"
        );
    }
}
