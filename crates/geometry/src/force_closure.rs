//! The antipodal force-closure test and the GraspNet friction score.

use nalgebra::{Point3, Unit, Vector3};

use crate::contact::{close_jaws, Contact, ContactOptions};
use crate::sdf::Sdf;

/// Friction coefficients the evaluator tests, from the highest down (graspnetAPI's `fc_list`).
pub const FRICTION_LIST: [f64; 6] = [1.2, 1.0, 0.8, 0.6, 0.4, 0.2];
/// Score of a grasp that fails (collision, empty, no contacts, no force closure at μ = 1.2).
pub const FAILED_SCORE: f64 = -1.0;

/// Angles between each contact's normal line and the line to the other contact, rad (dex-net's
/// `force_closure` with `use_abs_value`). `None` when both contacts coincide.
pub fn antipodal_angles(c1: &Contact, c2: &Contact) -> Option<[f64; 2]> {
    if c1.point == c2.point {
        return None;
    }
    let angle = |n: &Unit<Vector3<f64>>, p: &Point3<f64>, q: &Point3<f64>| {
        let inward = -n.into_inner();
        let diff = q - p;
        let proj = inward.dot(&diff).abs() / inward.norm();
        (proj / diff.norm()).acos()
    };
    Some([
        angle(&c1.normal, &c1.point, &c2.point),
        angle(&c2.normal, &c2.point, &c1.point),
    ])
}

/// True when both contacts' friction cones of coefficient `mu` contain the line between them.
/// (A NaN angle, from rounding past 1 in `acos`, passes, as in dex-net.)
pub fn in_force_closure(angles: &[f64; 2], mu: f64) -> bool {
    let limit = mu.atan();
    !angles.iter().any(|&a| a > limit)
}

/// The official score of a grasp given its antipodal angles: the smallest μ in [`FRICTION_LIST`] that still
/// holds when testing from 1.2 down and stopping at the first failure; [`FAILED_SCORE`] if 1.2 fails.
pub fn friction_score(angles: Option<[f64; 2]>) -> f64 {
    let Some(angles) = angles else {
        return FAILED_SCORE;
    };
    let mut score = FAILED_SCORE;
    for mu in FRICTION_LIST {
        if !in_force_closure(&angles, mu) {
            break;
        }
        score = mu;
    }
    score
}

/// Score of a grasp on an object, in the object frame: jaw centre, closing axis, width (m).
pub fn grasp_friction_score(
    sdf: &Sdf,
    center: &Point3<f64>,
    axis: &Unit<Vector3<f64>>,
    width: f64,
    options: ContactOptions,
) -> f64 {
    match close_jaws(sdf, center, axis, width, options) {
        Some((c1, c2)) => friction_score(antipodal_angles(&c1, &c2)),
        None => FAILED_SCORE,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn score_is_smallest_mu_whose_cone_holds() {
        let tilt = |deg: f64| Some([deg.to_radians(), deg.to_radians()]);
        assert_eq!(friction_score(tilt(0.0)), 0.2);
        assert_eq!(friction_score(tilt(15.0)), 0.4); // tan 15° = 0.268
        assert_eq!(friction_score(tilt(35.0)), 0.8); // tan 35° = 0.700
        assert_eq!(friction_score(tilt(50.0)), 1.2); // tan 50° = 1.19
        assert_eq!(friction_score(tilt(51.0)), FAILED_SCORE);
        assert_eq!(friction_score(None), FAILED_SCORE);
        assert_eq!(friction_score(Some([f64::NAN, 0.0])), 0.2);
    }
}
