//! The order in which a frame's K candidates are offered to the robot.
//!
//! Eq. 8 ranks candidates by the policy alone, and its box term (`w · log p(box)`) is one term
//! among the geometric prior and the agreement, so a well-scored grasp on a wrong object can come
//! first even when the grounding head picked the right box. "Box first" offers every candidate on
//! the grounding head's most probable object before any on the next, each object's candidates in
//! the policy's order: a retry after a failed grasp stays on the same object. "Likely boxes by
//! score" pools the candidates of every box at least a tenth as probable as the first (the other
//! objects an instruction fits, the pieces of one object) and offers them best geometric score
//! first: the score tells a grasp that holds from one that does not better than any other number
//! the policy has (docs/simulation.md).
//!
//! Both orders take each candidate's execution risks ([`crate::execution`]; empty: none): within
//! one box (box first) or within the likely boxes' pool, the least risky come first, the order
//! above kept among equal risks.

use crate::execution::ExecutionRisk;

/// Candidate `k`'s risks in `risks` (none when there are none).
fn risk(risks: &[ExecutionRisk], k: usize) -> ExecutionRisk {
    risks.get(k).copied().unwrap_or_default()
}

/// Candidate indices, box first: by the probability of the candidate's box (`box_probability`
/// `[1 + N_b]`, row 0 "none", the head's softmax; a candidate on no box after every boxed one),
/// then by `risks` (lower first), then by the policy's probability `policy` `[K]`. Ties keep the
/// geometric order.
pub fn box_first(
    policy: &[f32],
    box_probability: &[f32],
    candidate_boxes: &[Option<usize>],
    risks: &[ExecutionRisk],
) -> Vec<usize> {
    let of_box = |k: usize| {
        candidate_boxes[k]
            .and_then(|b| box_probability.get(b + 1).copied())
            .unwrap_or(f32::NEG_INFINITY)
    };
    let mut order: Vec<usize> = (0..policy.len()).collect();
    order.sort_by(|&a, &b| {
        of_box(b)
            .total_cmp(&of_box(a))
            .then(risk(risks, a).cmp(&risk(risks, b)))
            .then(policy[b].total_cmp(&policy[a]))
    });
    order
}

/// Box first when the branch has a grounding head (`box_probability`), else by the policy.
pub fn box_first_or_policy(
    policy: &[f32],
    box_probability: Option<&[f32]>,
    candidate_boxes: &[Option<usize>],
    risks: &[ExecutionRisk],
) -> Vec<usize> {
    match box_probability {
        Some(b) => box_first(policy, b, candidate_boxes, risks),
        None => by_policy(policy),
    }
}

/// The share of the most probable box's probability from which a box counts as likely in
/// [`likely_boxes_by_score`]. Chosen on the simulation's seeds 1000-1099, every candidate tried in a
/// copy of the world: of 1, 0.5, 0.3, 0.2, 0.1, 0.05, the first that gave the most first
/// candidates that work (40 of 100 against 34 for the grounded box alone), most of them on
/// another object the instruction fits ("I need a fruit").
pub const LIKELY_BOX_FRACTION: f32 = 0.1;

/// Candidate indices, likely boxes by score: every candidate on a box whose probability is at
/// least `fraction` of the most probable box's (row 0 of `box_probability` is "none") comes
/// first, the least `risks` and then the best geometric `score` first, so that among the objects
/// the instruction may mean the grasp most likely to hold leads; then the others, [`box_first`].
pub fn likely_boxes_by_score(
    policy: &[f32],
    box_probability: &[f32],
    candidate_boxes: &[Option<usize>],
    score: &[f64],
    risks: &[ExecutionRisk],
    fraction: f32,
) -> Vec<usize> {
    let top = box_probability
        .iter()
        .skip(1)
        .copied()
        .fold(f32::NEG_INFINITY, f32::max);
    let likely = |k: usize| {
        candidate_boxes[k]
            .and_then(|b| box_probability.get(b + 1))
            .is_some_and(|&p| p >= fraction * top)
    };
    let (mut first, rest): (Vec<usize>, Vec<usize>) =
        box_first(policy, box_probability, candidate_boxes, risks)
            .into_iter()
            .partition(|&k| likely(k));
    first.sort_by(|&a, &b| {
        risk(risks, a)
            .cmp(&risk(risks, b))
            .then(score[b].total_cmp(&score[a]))
    });
    first.extend(rest);
    first
}

/// Candidate indices by the policy's probability alone (eq. 8), ties in the geometric order.
pub fn by_policy(policy: &[f32]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..policy.len()).collect();
    order.sort_by(|&a, &b| policy[b].total_cmp(&policy[a]));
    order
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_most_probable_box_comes_first_whatever_the_policy_says() {
        // Box 1 (row 2) is the head's choice; the policy prefers candidate 0 on box 0.
        let policy = [0.6, 0.1, 0.2, 0.1];
        let boxes = [0.05, 0.25, 0.7];
        let on = [Some(0), Some(1), Some(1), None];
        assert_eq!(box_first(&policy, &boxes, &on, &[]), vec![2, 1, 0, 3]);
        assert_eq!(by_policy(&policy), vec![0, 2, 1, 3]);
    }

    #[test]
    fn likely_boxes_pool_their_candidates_by_score() {
        // Boxes 0 and 1 are pieces of one object (0.5 and 0.3), box 2 is unlikely (0.02 < 0.05).
        let policy = [0.1, 0.4, 0.2, 0.3];
        let boxes = [0.18, 0.5, 0.3, 0.02];
        let on = [Some(0), Some(0), Some(1), Some(2)];
        let score = [0.1, 0.05, 0.3, 0.9];
        assert_eq!(box_first(&policy, &boxes, &on, &[]), vec![1, 0, 2, 3]);
        assert_eq!(
            likely_boxes_by_score(&policy, &boxes, &on, &score, &[], LIKELY_BOX_FRACTION),
            vec![2, 0, 1, 3]
        );
        // With a fraction of 1 only the top box is likely: its candidates by score, then box first.
        assert_eq!(
            likely_boxes_by_score(&policy, &boxes, &on, &score, &[], 1.0),
            vec![0, 1, 2, 3]
        );
    }

    #[test]
    fn equal_probabilities_keep_the_geometric_order() {
        let policy = [0.25; 4];
        let boxes = [0.0, 0.5, 0.5];
        let on = [Some(1), Some(0), Some(1), Some(0)];
        assert_eq!(box_first(&policy, &boxes, &on, &[]), vec![0, 1, 2, 3]);
    }

    #[test]
    fn the_least_risky_candidates_come_first_within_their_group() {
        // As above: candidates 0 and 1 on box 0, 2 on box 1, 3 on the unlikely box 2.
        let policy = [0.1, 0.4, 0.2, 0.3];
        let boxes = [0.18, 0.5, 0.3, 0.02];
        let on = [Some(0), Some(0), Some(1), Some(2)];
        let score = [0.1, 0.05, 0.3, 0.9];
        let crowded = |c: [bool; 4]| {
            c.map(|crowds_a_neighbour| ExecutionRisk {
                crowds_a_neighbour,
                not_squared_up: false,
            })
        };
        // Candidate 1 keeps clear, 0 and 2 crowd a neighbour: 1 leads its box and the pool, the
        // crowded ones follow by score.
        let crowding = crowded([true, false, true, false]);
        assert_eq!(box_first(&policy, &boxes, &on, &crowding), vec![1, 0, 2, 3]);
        assert_eq!(
            likely_boxes_by_score(&policy, &boxes, &on, &score, &crowding, LIKELY_BOX_FRACTION),
            vec![1, 2, 0, 3]
        );
        // A clear candidate on an unlikely box stays behind the likely ones.
        let crowding = crowded([true, true, true, false]);
        assert_eq!(
            likely_boxes_by_score(&policy, &boxes, &on, &score, &crowding, LIKELY_BOX_FRACTION),
            vec![2, 0, 1, 3]
        );
        // Within box 0 candidate 0 now leads although the policy prefers 1.
        assert_eq!(
            box_first(&policy, &boxes, &on, &crowded([false, true, false, false])),
            vec![0, 1, 2, 3]
        );
    }
}
