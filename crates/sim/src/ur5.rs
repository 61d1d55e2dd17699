//! UR5 kinematics: forward kinematics from the standard Denavit-Hartenberg parameters and the
//! closed-form inverse (up to 8 solutions: shoulder left/right × wrist up/down × elbow up/down), a
//! choice among them by joint distance within the joint limits, and reasons when a pose is out of
//! reach. Frames: the robot base (z up, the arm's first joint axis), the flange (tool0: z out of the
//! flange). Units: metres, radians.
//!
//! Written by hand: the solution is a page of trigonometry (after the UR5 derivation of
//! R. S. Andersen, "Kinematics of a UR robot arm", 2018), and no maintained crate offers it.

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Matrix4, Vector3};

/// Link offsets d_i (m).
pub const D: [f64; 6] = [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823];
/// Link lengths a_i (m).
pub const A: [f64; 6] = [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0];
/// Link twists α_i (rad).
pub const ALPHA: [f64; 6] = [FRAC_PI_2, 0.0, 0.0, FRAC_PI_2, -FRAC_PI_2, 0.0];
/// Every joint turns within ± this (rad): the UR5's ±360°.
pub const JOINT_LIMIT_RAD: f64 = 2.0 * PI;
/// Below this |sin θ5| the wrist is singular (joints 4 and 6 aligned): θ6 is then free.
const WRIST_SINGULAR: f64 = 1e-9;

/// Joint angles θ1..θ6 (rad).
pub type Joints = [f64; 6];

/// Why a pose has no inverse kinematics solution.
#[derive(Debug, Clone, PartialEq, thiserror::Error, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IkError {
    /// The wrist centre is inside the cylinder the shoulder offset d4 sweeps.
    #[error(
        "the wrist centre is {radius:.3} m from the base axis, inside the shoulder offset {d4} m"
    )]
    InsideShoulder { radius: f64, d4: f64 },
    /// The flange's z axis cannot be reached for this base angle.
    #[error("the wrist cannot point the flange this way (|cos θ5| = {cos:.3} > 1)")]
    WristOrientation { cos: f64 },
    /// The elbow cannot span the distance.
    #[error("the elbow cannot reach: shoulder-to-wrist distance {distance:.3} m, arm spans {min:.3}-{max:.3} m")]
    OutOfReach { distance: f64, min: f64, max: f64 },
    /// Solutions exist but none within the joint limits.
    #[error("every solution exceeds the joint limits")]
    JointLimits,
}

fn dh(i: usize, theta: f64) -> Matrix4<f64> {
    let (st, ct) = theta.sin_cos();
    let (sa, ca) = ALPHA[i].sin_cos();
    Matrix4::new(
        ct,
        -st * ca,
        st * sa,
        A[i] * ct,
        st,
        ct * ca,
        -ct * sa,
        A[i] * st,
        0.0,
        sa,
        ca,
        D[i],
        0.0,
        0.0,
        0.0,
        1.0,
    )
}

/// The flange pose in the base frame, `T_base_flange` (4 x 4).
pub fn forward(q: &Joints) -> Matrix4<f64> {
    (0..6).fold(Matrix4::identity(), |t, i| t * dh(i, q[i]))
}

/// The origins of the DH frames 0..=6 in the base frame (base, shoulder, elbow, wrist 1-3,
/// flange): the arm's centreline, for its link bodies.
pub fn frame_origins(q: &Joints) -> [Vector3<f64>; 7] {
    let mut out = [Vector3::zeros(); 7];
    let mut t = Matrix4::identity();
    for i in 0..6 {
        t *= dh(i, q[i]);
        out[i + 1] = Vector3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)]);
    }
    out
}

fn wrap(a: f64) -> f64 {
    let mut a = a % (2.0 * PI);
    if a > PI {
        a -= 2.0 * PI;
    } else if a < -PI {
        a += 2.0 * PI;
    }
    a
}

fn inverse_dh(i: usize, theta: f64) -> Matrix4<f64> {
    dh(i, theta).try_inverse().expect("a DH transform is rigid")
}

/// Every inverse kinematics solution of the flange pose `t` (4 x 4, base frame), angles in (-π, π].
pub fn inverse(t: &Matrix4<f64>) -> Result<Vec<Joints>, IkError> {
    let z6 = Vector3::new(t[(0, 2)], t[(1, 2)], t[(2, 2)]);
    let x6 = Vector3::new(t[(0, 0)], t[(1, 0)], t[(2, 0)]);
    let y6 = Vector3::new(t[(0, 1)], t[(1, 1)], t[(2, 1)]);
    let p6 = Vector3::new(t[(0, 3)], t[(1, 3)], t[(2, 3)]);
    // θ1: the wrist centre (joint 5's origin) p5 = p6 - d6 z6 lies d4 off the arm's plane.
    let p5 = p6 - D[5] * z6;
    let r = p5.x.hypot(p5.y);
    if r < D[3].abs() {
        return Err(IkError::InsideShoulder {
            radius: r,
            d4: D[3],
        });
    }
    let psi = p5.y.atan2(p5.x);
    let phi = (D[3] / r).acos();
    let mut out = Vec::new();
    let mut last_err = None;
    for theta1 in [psi + phi + FRAC_PI_2, psi - phi + FRAC_PI_2] {
        let (s1, c1) = theta1.sin_cos();
        // θ5 from the flange position along joint 1's normal.
        let cos5 = (p6.x * s1 - p6.y * c1 - D[3]) / D[5];
        if cos5.abs() > 1.0 + 1e-12 {
            last_err = Some(IkError::WristOrientation { cos: cos5.abs() });
            continue;
        }
        let base5 = cos5.clamp(-1.0, 1.0).acos();
        for theta5 in [base5, -base5] {
            let s5 = theta5.sin();
            // θ6 from the flange axes seen from joint 1's normal; free at the wrist singularity.
            let theta6 = if s5.abs() < WRIST_SINGULAR {
                0.0
            } else {
                ((-y6.x * s1 + y6.y * c1) / s5).atan2((x6.x * s1 - x6.y * c1) / s5)
            };
            // The planar 2R chain (joints 2, 3) from frame 1 to frame 4.
            let t14 = inverse_dh(0, theta1) * t * inverse_dh(5, theta6) * inverse_dh(4, theta5);
            let (px, py) = (t14[(0, 3)], t14[(1, 3)]);
            let dist = px.hypot(py);
            let cos3 = (dist * dist - A[1] * A[1] - A[2] * A[2]) / (2.0 * A[1] * A[2]);
            if cos3.abs() > 1.0 + 1e-12 {
                last_err = Some(IkError::OutOfReach {
                    distance: dist,
                    min: (A[1].abs() - A[2].abs()).abs(),
                    max: A[1].abs() + A[2].abs(),
                });
                continue;
            }
            let base3 = cos3.clamp(-1.0, 1.0).acos();
            for theta3 in [base3, -base3] {
                // x + iy = e^{iθ2} (a2 + a3 e^{iθ3}).
                let theta2 = py.atan2(px) - (A[2] * theta3.sin()).atan2(A[1] + A[2] * theta3.cos());
                let t34 = inverse_dh(2, theta3) * inverse_dh(1, theta2) * t14;
                let theta4 = t34[(1, 0)].atan2(t34[(0, 0)]);
                out.push([theta1, theta2, theta3, theta4, theta5, theta6].map(wrap));
            }
        }
    }
    if out.is_empty() {
        return Err(last_err.unwrap_or(IkError::JointLimits));
    }
    Ok(out)
}

/// The solution nearest `current` (sum of squared joint differences, each taken the short way
/// round and kept within [`JOINT_LIMIT_RAD`]).
pub fn inverse_nearest(t: &Matrix4<f64>, current: &Joints) -> Result<Joints, IkError> {
    inverse(t)?
        .into_iter()
        .map(|q| {
            let mut near = q;
            for j in 0..6 {
                near[j] = current[j] + wrap(q[j] - current[j]);
            }
            near
        })
        .filter(|q| q.iter().all(|a| a.abs() <= JOINT_LIMIT_RAD))
        .min_by(|a, b| distance(a, current).total_cmp(&distance(b, current)))
        .ok_or(IkError::JointLimits)
}

/// Squared joint-space distance.
pub fn distance(a: &Joints, b: &Joints) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn close(a: &Matrix4<f64>, b: &Matrix4<f64>) -> bool {
        (a - b).abs().max() < 1e-8
    }

    proptest! {
        #[test]
        fn every_solution_reaches_the_pose(q in proptest::array::uniform6(-3.0f64..3.0)) {
            let t = forward(&q);
            // Skip poses at the singularities, where the closed form loses precision.
            prop_assume!(q[4].sin().abs() > 0.05 && q[2].sin().abs() > 0.05);
            let sols = inverse(&t).unwrap();
            prop_assert!(!sols.is_empty() && sols.len() <= 8);
            for s in &sols {
                prop_assert!(close(&forward(s), &t), "{s:?} of {q:?}");
            }
            // The original configuration is among them (up to 2π).
            prop_assert!(sols.iter().any(|s| s.iter().zip(&q).all(|(a, b)| wrap(a - b).abs() < 1e-6)));
        }
    }

    #[test]
    fn a_generic_pose_has_eight_solutions_and_the_nearest_is_chosen() {
        let q = [0.3, -1.2, 1.4, -1.7, -1.5, 0.4];
        let t = forward(&q);
        assert_eq!(inverse(&t).unwrap().len(), 8);
        let near = inverse_nearest(&t, &[0.25, -1.1, 1.3, -1.6, -1.4, 0.5]).unwrap();
        assert!(distance(&near, &q) < 1e-10, "{near:?}");
    }

    #[test]
    fn out_of_reach_poses_say_why() {
        let mut t = forward(&[0.0, -1.0, 1.0, -1.5, -1.5, 0.0]);
        t[(0, 3)] = 2.0;
        let e = inverse(&t).unwrap_err();
        assert!(matches!(e, IkError::OutOfReach { .. }), "{e}");
        assert!(e.to_string().contains("cannot reach"));
        let mut t = Matrix4::identity();
        t[(2, 3)] = 0.5; // on the base axis
        assert!(matches!(inverse(&t), Err(IkError::InsideShoulder { .. })));
    }
}
