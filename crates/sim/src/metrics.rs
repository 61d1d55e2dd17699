//! What a set of trials says about a policy, with 95 % confidence intervals: rates by Wilson's
//! score interval (sound at 0 and 100 % and for small n, unlike the normal approximation), means by
//! the normal approximation (mean ± 1.96 · s / √n).
//!
//! Success in one action is the strict protocol's success ([`crate::episode::Protocol::Strict`]):
//! the seed protocol's first action is the strict trial (the oracle's excepted, which clears
//! nothing on its last attempt: [`crate::episode::Decision::actions_left`]). It and "first choice on a correct object"
//! separate a policy that understands from one that succeeds by elimination (every wrong object
//! it lifts is removed and it may try again).

use serde::{Deserialize, Serialize};

use crate::episode::{Outcome, TrialRecord};
use crate::execute::Attempt;

/// z of a two-sided 95 % interval.
pub const Z_95: f64 = 1.959_964;

/// A proportion `k / n` with its Wilson 95 % interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rate {
    pub k: usize,
    pub n: usize,
    pub rate: f64,
    pub lo: f64,
    pub hi: f64,
}

impl Rate {
    /// `k` of `n`.
    pub fn of(k: usize, n: usize) -> Self {
        let (lo, hi) = wilson(k, n);
        Self {
            k,
            n,
            rate: if n == 0 { 0.0 } else { k as f64 / n as f64 },
            lo,
            hi,
        }
    }
}

/// Wilson's score interval for `k` successes in `n` trials at 95 % (`(0, 1)` for n = 0).
pub fn wilson(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (n, p, z2) = (n as f64, k as f64 / n as f64, Z_95 * Z_95);
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = Z_95 * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / (1.0 + z2 / n);
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// A mean with its normal-approximation 95 % interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Mean {
    pub mean: f64,
    pub lo: f64,
    pub hi: f64,
}

impl Mean {
    /// The mean of `values` (0 ± 0 when empty).
    pub fn of(values: &[f64]) -> Self {
        let n = values.len() as f64;
        if values.is_empty() {
            return Self {
                mean: 0.0,
                lo: 0.0,
                hi: 0.0,
            };
        }
        let mean = values.iter().sum::<f64>() / n;
        let var = if values.len() > 1 {
            values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)
        } else {
            0.0
        };
        let half = Z_95 * (var / n).sqrt();
        Self {
            mean,
            lo: mean - half,
            hi: mean + half,
        }
    }
}

/// The metrics of a set of trials.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialMetrics {
    /// Trials.
    pub trials: usize,
    /// Target lifted and held, nothing disturbed (within the trial's protocol).
    pub success: Rate,
    /// Success with the first action (the strict protocol).
    pub success_in_one_action: Rate,
    /// The first tried grasp aims at an object the instruction fits (it need not hold).
    pub first_choice_on_a_correct_object: Rate,
    /// Objects the instruction does not fit lifted, per trial.
    pub wrong_lifts_per_trial: Mean,
    /// Actions per trial.
    pub actions_per_trial: Mean,
}

impl TrialMetrics {
    /// The metrics of `trials`.
    pub fn of(trials: &[TrialRecord]) -> Self {
        let n = trials.len();
        let correct =
            |t: &TrialRecord, id: Option<u32>| id.is_some_and(|i| t.satisfied_by.contains(&i));
        let first_success = |t: &TrialRecord| {
            t.actions.first().is_some_and(|a| {
                matches!(a.attempt, Attempt::Lifted { held: true, .. })
                    && correct(t, a.lifted_id)
                    && a.disturbance_m <= crate::episode::DISTURBANCE_M
            })
        };
        let count = |f: &dyn Fn(&TrialRecord) -> bool| trials.iter().filter(|t| f(t)).count();
        Self {
            trials: n,
            success: Rate::of(count(&|t| t.outcome == Outcome::Success), n),
            success_in_one_action: Rate::of(count(&first_success), n),
            first_choice_on_a_correct_object: Rate::of(
                count(&|t| t.actions.first().is_some_and(|a| correct(t, a.aimed_id))),
                n,
            ),
            wrong_lifts_per_trial: Mean::of(
                &trials
                    .iter()
                    .map(|t| {
                        t.actions
                            .iter()
                            .filter(|a| a.lifted_id.is_some() && !correct(t, a.lifted_id))
                            .count() as f64
                    })
                    .collect::<Vec<_>>(),
            ),
            actions_per_trial: Mean::of(
                &trials
                    .iter()
                    .map(|t| t.actions.len() as f64)
                    .collect::<Vec<_>>(),
            ),
        }
    }
}

/// The metrics over all trials and apart for unambiguous (one object fits) and ambiguous ones.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetricsByAmbiguity {
    pub all: TrialMetrics,
    pub unambiguous: TrialMetrics,
    pub ambiguous: TrialMetrics,
}

impl MetricsByAmbiguity {
    /// Splits `trials` by how many objects their instruction fits.
    pub fn of(trials: &[TrialRecord]) -> Self {
        let (one, many): (Vec<TrialRecord>, Vec<TrialRecord>) = trials
            .iter()
            .cloned()
            .partition(|t| t.satisfied_by.len() <= 1);
        Self {
            all: TrialMetrics::of(trials),
            unambiguous: TrialMetrics::of(&one),
            ambiguous: TrialMetrics::of(&many),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode::{ActionRecord, Protocol};

    #[test]
    fn wilson_matches_the_textbook() {
        // 81 of 100: 0.722-0.875 (Wilson, 95 %).
        let (lo, hi) = wilson(81, 100);
        assert!(
            (lo - 0.7222).abs() < 1e-3 && (hi - 0.8749).abs() < 1e-3,
            "{lo} {hi}"
        );
        let (lo, hi) = wilson(0, 20);
        assert!(lo == 0.0 && (hi - 0.1611).abs() < 1e-3, "{hi}");
        assert_eq!(wilson(0, 0), (0.0, 1.0));
    }

    fn action(lifted: Option<u32>, aimed: Option<u32>, held: bool) -> ActionRecord {
        ActionRecord {
            attempt: match lifted {
                Some(_) => Attempt::Lifted { object: 0, held },
                None => Attempt::Missed,
            },
            aimed_id: aimed,
            lifted_id: lifted,
            disturbance_m: 0.0,
            drift_m: 0.0,
            grasp: None,
        }
    }

    fn trial(satisfied_by: Vec<u32>, actions: Vec<ActionRecord>, outcome: Outcome) -> TrialRecord {
        TrialRecord {
            seed: 0,
            instruction: String::new(),
            target_id: satisfied_by[0],
            satisfied_by,
            protocol: Protocol::Seed,
            object_ids: vec![],
            actions,
            outcome,
            sim_s: 0.0,
            wall_s: 0.0,
        }
    }

    #[test]
    fn elimination_is_told_from_a_first_choice() {
        let trials = vec![
            // Right first time.
            trial(
                vec![1],
                vec![action(Some(1), Some(1), true)],
                Outcome::Success,
            ),
            // Two wrong objects lifted and removed, then the target: success by elimination.
            trial(
                vec![1],
                vec![
                    action(Some(2), Some(2), true),
                    action(Some(3), Some(3), true),
                    action(Some(1), Some(1), true),
                ],
                Outcome::Success,
            ),
            // Ambiguous, aimed right but missed, then lifted the other fitting object.
            trial(
                vec![4, 5],
                vec![action(None, Some(4), false), action(Some(5), Some(5), true)],
                Outcome::Success,
            ),
        ];
        let m = MetricsByAmbiguity::of(&trials);
        assert_eq!(m.all.success.k, 3);
        assert_eq!(m.all.success_in_one_action.k, 1);
        assert_eq!(m.all.first_choice_on_a_correct_object.k, 2);
        assert!((m.all.wrong_lifts_per_trial.mean - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!((m.unambiguous.trials, m.ambiguous.trials), (2, 1));
        assert!((m.all.actions_per_trial.mean - 2.0).abs() < 1e-12);
    }
}
