//! Mutual exclusivity at answer time: a name the reasoner never read means an object it cannot
//! name. "Give me the hammer" in a scene of a bowl, a can and a hammer: a child who knows "bowl"
//! and "can" takes the hammer. The reasoner has no such rule (trained on training names only, it
//! sends an unfamiliar word wherever the text encoder's space puts it: 11 of the simulation's 21
//! wrong first choices on seeds 0-99 named a category never trained on, 2026-12-23), and training
//! one in failed (`train --stage 2 --novel-words`, docs/semantic-branch.md). Here the rule is
//! applied to the trained reasoner's own answers: when the instruction's target noun is no
//! training name ([`mmgrasp_synth::instructions::unfamiliar_name`]), the reasoner is asked for
//! every category it read the name of by its label ("give me the bowl", ...;
//! [`crate::branch::SemanticConfig::named_categories`]), and each box's probability is weighted by
//! how little any of them claims it.

use crate::asking::{reweighted, Asking};
use crate::Result;

/// The training template each category is asked for by ("give me the {label}").
pub const NAME_TEMPLATE: &str = "give me the";

/// Added to every box's weight, so that a scene whose objects all have names (every weight near 0)
/// keeps the reasoner's own order instead of amplifying noise.
pub const UNNAMED_FLOOR: f32 = 0.05;

/// The rule applied to one answer.
#[derive(Debug, Clone, PartialEq)]
pub struct Exclusivity {
    /// The unfamiliar target noun ("hammer").
    pub word: String,
    /// Per box, the probability that no training name fits it ([`unnamed`]).
    pub unnamed: Vec<f32>,
    /// The reasoner's answer for each known category's label, in
    /// [`crate::branch::SemanticConfig::named_categories`]'s order, over "none" and the boxes
    /// `[1 + N_b]` (to judge the rule offline).
    pub named: Vec<Vec<f32>>,
}

/// Per box of `n_boxes`, 1 − the largest probability that any training name's answer gives it;
/// `named` holds one answer per name, each over "none" (row 0) and the boxes `[1 + N_b]`.
pub fn unnamed(named: &[Vec<f32>], n_boxes: usize) -> Vec<f32> {
    (0..n_boxes)
        .map(|b| {
            let claimed = named.iter().map(|p| p[b + 1]).fold(0.0, f32::max);
            (1.0 - claimed).clamp(0.0, 1.0)
        })
        .collect()
}

/// The answer `p` over "none" and the boxes `[1 + N_b]` with each box's probability weighted by
/// its `unnamed` probability plus [`UNNAMED_FLOOR`], the boxes' total kept (row 0, "none", as it
/// was).
pub fn exclusive(p: &[f32], unnamed: &[f32]) -> Vec<f32> {
    let weight: Vec<f32> = unnamed.iter().map(|u| u + UNNAMED_FLOOR).collect();
    reweighted(p, &weight)
}

/// The rule for `instruction` on a frame's boxes, or None when its target is named familiarly,
/// there are no boxes or the branch has no object reasoner.
pub fn resolve(frame: &Asking, instruction: &str) -> Result<Option<Exclusivity>> {
    let known = frame.branch.config().named_categories();
    let Some(word) = mmgrasp_synth::instructions::unfamiliar_name(instruction, known) else {
        return Ok(None);
    };
    let n = frame.boxes()?;
    if n == 0 {
        return Ok(None);
    }
    let mut named = Vec::with_capacity(known.len());
    for c in known {
        let Some(p) = frame.ask(&format!("{NAME_TEMPLATE} {}", c.label()))? else {
            return Ok(None);
        };
        named.push(p);
    }
    Ok(Some(Exclusivity {
        word,
        unnamed: unnamed(&named, n),
        named,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_unfamiliar_word_goes_to_the_object_no_name_claims() {
        // Boxes: a bowl ("the bowl" claims it), a can ("the can"), a hammer (claimed by nothing).
        let named = vec![vec![0.1, 0.85, 0.03, 0.02], vec![0.2, 0.05, 0.7, 0.05]];
        let u = unnamed(&named, 3);
        assert!((u[0] - 0.15).abs() < 1e-6 && (u[1] - 0.3).abs() < 1e-6);
        assert!((u[2] - 0.95).abs() < 1e-6);
        // The reasoner alone prefers the bowl for "hammer"; with the rule, the hammer.
        let p = [0.3, 0.35, 0.15, 0.2];
        let q = exclusive(&p, &u);
        let best = (1..4).max_by(|&a, &b| q[a].total_cmp(&q[b])).unwrap();
        assert_eq!(best, 3, "{q:?}");
        assert_eq!(q[0], p[0], "none kept");
        let boxes = |v: &[f32]| v[1..].iter().sum::<f32>();
        assert!((boxes(&q) - boxes(&p)).abs() < 1e-6, "boxes' total kept");
        // Every object as unnamed as the others: the reasoner's own order.
        let same = exclusive(&p, &[0.4, 0.4, 0.4]);
        for (a, b) in same.iter().zip(p) {
            assert!((a - b).abs() < 1e-6);
        }
        // All named: the floor keeps the answer defined.
        let all = exclusive(&p, &[0.0, 0.0, 0.0]);
        assert!(all.iter().all(|v| v.is_finite()));
    }
}
