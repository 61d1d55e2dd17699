//! The order in which a frame's K candidates are offered to the robot.
//!
//! Eq. 8 ranks candidates by the policy alone, and its box term (`w · log p(box)`) is one term
//! among the geometric prior and the agreement, so a well-scored grasp on a wrong object can come
//! first even when the grounding head picked the right box. "Box first" offers every candidate on
//! the grounding head's most probable object before any on the next, each object's candidates in
//! the policy's order: a retry after a failed grasp stays on the same object.

/// Candidate indices, box first: by the probability of the candidate's box (`box_probability`
/// `[1 + N_b]`, row 0 "none", the head's softmax; a candidate on no box after every boxed one),
/// then by the policy's probability `policy` `[K]`. Ties keep the geometric order.
pub fn box_first(
    policy: &[f32],
    box_probability: &[f32],
    candidate_boxes: &[Option<usize>],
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
            .then(policy[b].total_cmp(&policy[a]))
    });
    order
}

/// Box first when the branch has a grounding head (`box_probability`), else by the policy.
pub fn box_first_or_policy(
    policy: &[f32],
    box_probability: Option<&[f32]>,
    candidate_boxes: &[Option<usize>],
) -> Vec<usize> {
    match box_probability {
        Some(b) => box_first(policy, b, candidate_boxes),
        None => by_policy(policy),
    }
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
        assert_eq!(box_first(&policy, &boxes, &on), vec![2, 1, 0, 3]);
        assert_eq!(by_policy(&policy), vec![0, 2, 1, 3]);
    }

    #[test]
    fn equal_probabilities_keep_the_geometric_order() {
        let policy = [0.25; 4];
        let boxes = [0.0, 0.5, 0.5];
        let on = [Some(1), Some(0), Some(1), Some(0)];
        assert_eq!(box_first(&policy, &boxes, &on), vec![0, 1, 2, 3]);
    }
}
