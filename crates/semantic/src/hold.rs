//! The hold model: how likely a candidate is to lift its object, keep it and move nothing else,
//! from what the camera shows between its fingers ([`GripFeatures`]) and the geometric branch's
//! score. A logistic regression on the standardised measures, fitted to the simulation's
//! rehearsals (every candidate of a decision tried in a copy of the world) on seeds 1000-1499,
//! apart from the trials it is judged on (0-299, 2000-2299), by `scripts/fit_hold_model.py`
//! (docs/simulation.md, twenty-ninth session). The order [`crate::pipeline::CandidateOrder::LikelyBoxesByHold`] offers the likely
//! boxes' candidates by it.

use mmgrasp_geometry::grip::{GripFeatures, GRIP_FEATURES};

/// A logistic regression on standardised [`GripFeatures::as_array`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoldModel {
    pub mean: [f64; GRIP_FEATURES],
    pub scale: [f64; GRIP_FEATURES],
    pub weights: [f64; GRIP_FEATURES],
    pub bias: f64,
}

impl HoldModel {
    /// The log-odds that the grasp holds.
    pub fn logit(&self, f: &GripFeatures) -> f64 {
        let x = f.as_array();
        (0..GRIP_FEATURES)
            .map(|k| (x[k] - self.mean[k]) / self.scale[k] * self.weights[k])
            .sum::<f64>()
            + self.bias
    }

    /// The probability that the grasp holds.
    pub fn probability(&self, f: &GripFeatures) -> f64 {
        1.0 / (1.0 + (-self.logit(f)).exp())
    }
}

/// Fitted by `python3 scripts/fit_hold_model.py data/rehearsals/strict-seeds-1*.log.gz`, the
/// rehearsal lines of seeds 1000-1499 (strict protocol, the shipped branch; 500 decisions, 11 761
/// candidates, 5 985 of which held), with the regularisation (L2 1000 on the standardised
/// weights) that put the most first candidates that work first when each block of 100 seeds was
/// left out of the fit: 280 of 500, against 255 in the order by geometric score
/// (docs/simulation.md, twenty-ninth session).
pub const FITTED: HoldModel = HoldModel {
    mean: [
        1.519257e-01,
        8.506639e-01,
        1.908105e-01,
        3.021342e-02,
        5.829958e-02,
        5.026485e+00,
        4.332811e-02,
        7.434518e-01,
        2.470576e-02,
        -2.436560e-03,
        2.714233e-02,
        2.506905e+00,
        7.726818e-03,
        1.264220e-02,
        1.563449e-03,
        6.189851e-02,
    ],
    scale: [
        2.142549e-01,
        2.240075e-01,
        2.570378e-01,
        1.019312e-02,
        1.733999e-02,
        1.313071e+00,
        2.036942e-02,
        2.353789e-01,
        1.241543e-02,
        6.840819e-03,
        1.267322e-02,
        8.417576e-01,
        6.327471e-03,
        6.293933e-03,
        3.215254e-03,
        2.367950e-02,
    ],
    weights: [
        2.671722e-01,
        2.909624e-01,
        -3.074539e-01,
        3.541321e-01,
        1.515340e-01,
        -4.540798e-02,
        -1.636985e-02,
        -8.673322e-02,
        1.355352e-01,
        1.821773e-01,
        3.444152e-02,
        2.842287e-02,
        3.019756e-02,
        2.836443e-01,
        -1.133898e-01,
        -1.303272e-01,
    ],
    bias: 9.975754e-03,
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fitted_model_prefers_a_square_grasp_from_above_to_one_across_an_edge_from_the_side() {
        let square = GripFeatures {
            score: 0.1,
            down: 1.0,
            closing_tilt: 0.0,
            depth: 0.04,
            width: 0.06,
            log_points: 6.0,
            span: 0.055,
            fill: 0.9,
            x_max: 0.04,
            x_min: 0.0,
            x_span: 0.04,
            log_pad_points: 3.3,
            pad_x: 0.005,
            pad_z: 0.019,
            off_centre: 0.001,
            height: 0.07,
        };
        let edge = GripFeatures {
            down: 0.3,
            closing_tilt: 0.8,
            depth: 0.02,
            pad_z: 0.003,
            fill: 0.5,
            ..square
        };
        assert!(FITTED.probability(&square) > FITTED.probability(&edge));
        assert!((0.0..=1.0).contains(&FITTED.probability(&edge)));
    }
}
