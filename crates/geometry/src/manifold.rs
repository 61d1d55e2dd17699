//! Float64 reference of the seed paper's multi-manifold maps and distances (eq. 14-19). The network's
//! candle implementation is tested against these values.
//!
//! Curvature `c > 0`: the Poincaré ball is `{x : ‖x‖ < 1/√c}`, the sphere `{x : ‖x‖ = 1/√c}`.

use nalgebra::DVector;

/// Smallest norm treated as non-zero in the exponential maps.
pub const NORM_EPS: f64 = 1e-12;
/// Points are kept this far (relative) inside the ball's boundary.
pub const BALL_EPS: f64 = 1e-5;

/// Eq. 14: `Exp_0^c(z) = tanh(√c‖z‖) z / (√c‖z‖)`, projected to stay strictly inside the ball.
pub fn poincare_exp0(z: &DVector<f64>, c: f64) -> DVector<f64> {
    let sc = c.sqrt();
    let n = z.norm();
    if n < NORM_EPS {
        return z.clone();
    }
    let p = z * ((sc * n).tanh() / (sc * n));
    let max = (1.0 - BALL_EPS) / sc;
    let pn = p.norm();
    if pn > max {
        p * (max / pn)
    } else {
        p
    }
}

/// Eq. 18: `d_H(p, q) = (1/√c) arccosh(1 + 2c‖p - q‖² / ((1 - c‖p‖²)(1 - c‖q‖²)))`.
pub fn poincare_distance(p: &DVector<f64>, q: &DVector<f64>, c: f64) -> f64 {
    let dp = (1.0 - c * p.norm_squared()).max(BALL_EPS);
    let dq = (1.0 - c * q.norm_squared()).max(BALL_EPS);
    let x = 1.0 + 2.0 * c * (p - q).norm_squared() / (dp * dq);
    x.max(1.0).acosh() / c.sqrt()
}

/// Eq. 15: `Exp_n^c(z) = cos(√c‖z‖) n + sin(√c‖z‖) z / (√c‖z‖)` with `n = (0, …, 0, 1/√c)` the north
/// pole and `z ∈ R^d` the tangent vector at it (embedded as `(z, 0)`); the result lies on the sphere
/// of radius `1/√c` in `R^{d+1}`.
pub fn sphere_exp_north(z: &DVector<f64>, c: f64) -> DVector<f64> {
    let sc = c.sqrt();
    let d = z.len();
    let n = z.norm();
    let mut u = DVector::zeros(d + 1);
    let (cos, sinc) = if n < NORM_EPS {
        (1.0, 1.0 / sc)
    } else {
        ((sc * n).cos(), (sc * n).sin() / (sc * n))
    };
    for i in 0..d {
        u[i] = sinc * z[i];
    }
    u[d] = cos / sc;
    u
}

/// Eq. 19: `d_S(u, v) = (1/√c) arccos(⟨u, v⟩)`, with the inner product taken on the unit sphere
/// (`c⟨u, v⟩`, identical to eq. 19 at c = 1) and clamped to [-1, 1] so antipodes and rounding are safe.
pub fn sphere_distance(u: &DVector<f64>, v: &DVector<f64>, c: f64) -> f64 {
    (c * u.dot(v)).clamp(-1.0, 1.0).acos() / c.sqrt()
}

/// Eq. 17: `L_reg = 2 / (N (N - 1)) Σ_{i<j} [λ_hyp d_H(p_i, p_j) + λ_sph d_S(u_i, u_j)]` over the
/// embeddings of one point at N perception scales.
pub fn multi_manifold_regulariser(
    p: &[DVector<f64>],
    u: &[DVector<f64>],
    c: f64,
    lambda_hyp: f64,
    lambda_sph: f64,
) -> f64 {
    let n = p.len();
    assert_eq!(
        n,
        u.len(),
        "one hyperbolic and one spherical embedding per scale"
    );
    if n < 2 {
        return 0.0;
    }
    let mut sum = 0.0;
    for i in 0..n {
        for j in i + 1..n {
            sum += lambda_hyp * poincare_distance(&p[i], &p[j], c)
                + lambda_sph * sphere_distance(&u[i], &u[j], c);
        }
    }
    2.0 * sum / (n * (n - 1)) as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn v(x: &[f64]) -> DVector<f64> {
        DVector::from_row_slice(x)
    }

    #[test]
    fn reference_values() {
        // exp_0 of (1, 0) at c = 1 is (tanh 1, 0); distance to the origin is 2 artanh(‖p‖) = 2.
        let p = poincare_exp0(&v(&[1.0, 0.0]), 1.0);
        assert!((p[0] - 1f64.tanh()).abs() < 1e-15);
        assert!((poincare_distance(&p, &v(&[0.0, 0.0]), 1.0) - 2.0).abs() < 1e-12);
        // On the unit sphere a tangent step of length θ lands θ away from the pole.
        let u = sphere_exp_north(&v(&[0.3, 0.4]), 1.0);
        assert!((u.norm() - 1.0).abs() < 1e-15);
        assert!(
            (sphere_distance(&u, &sphere_exp_north(&v(&[0.0, 0.0]), 1.0), 1.0) - 0.5).abs() < 1e-12
        );
        // Antipodes: π / √c.
        let c = 4.0;
        let a = v(&[0.0, 0.0, 0.5]);
        assert!((sphere_distance(&a, &(-&a), c) - std::f64::consts::PI / 2.0).abs() < 1e-12);
        // The regulariser of identical embeddings is zero; of two scales, the weighted distances.
        let ps = [p.clone(), p.clone()];
        let us = [u.clone(), u.clone()];
        assert_eq!(multi_manifold_regulariser(&ps, &us, 1.0, 0.05, 0.05), 0.0);
        let ps = [p.clone(), v(&[0.0, 0.0])];
        let us = [u.clone(), sphere_exp_north(&v(&[0.0, 0.0]), 1.0)];
        assert!(
            (multi_manifold_regulariser(&ps, &us, 1.0, 0.05, 0.1) - (0.05 * 2.0 + 0.1 * 0.5)).abs()
                < 1e-12
        );
    }

    #[test]
    fn boundary_is_safe() {
        let p = poincare_exp0(&v(&[1e6, 0.0]), 1.0);
        assert!(p.norm() < 1.0);
        let d = poincare_distance(&p, &v(&[0.0, 0.0]), 1.0);
        assert!(d.is_finite() && d > 10.0);
    }

    proptest! {
        #[test]
        fn maps_land_on_their_manifolds(z in proptest::collection::vec(-5.0..5.0f64, 1..8), c in 0.1..4.0f64) {
            let z = DVector::from_vec(z);
            prop_assert!(poincare_exp0(&z, c).norm() < 1.0 / c.sqrt());
            prop_assert!((sphere_exp_north(&z, c).norm() - 1.0 / c.sqrt()).abs() < 1e-12);
        }

        #[test]
        fn distances_are_metrics(a in proptest::collection::vec(-2.0..2.0f64, 3), b in proptest::collection::vec(-2.0..2.0f64, 3),
                                 e in proptest::collection::vec(-2.0..2.0f64, 3), c in 0.2..2.0f64) {
            let (a, b, e) = (DVector::from_vec(a), DVector::from_vec(b), DVector::from_vec(e));
            let (pa, pb, pe) = (poincare_exp0(&a, c), poincare_exp0(&b, c), poincare_exp0(&e, c));
            let dh = |x: &DVector<f64>, y: &DVector<f64>| poincare_distance(x, y, c);
            prop_assert!((dh(&pa, &pb) - dh(&pb, &pa)).abs() < 1e-9);
            prop_assert!(dh(&pa, &pe) <= dh(&pa, &pb) + dh(&pb, &pe) + 1e-7);
            let (ua, ub, ue) = (sphere_exp_north(&a, c), sphere_exp_north(&b, c), sphere_exp_north(&e, c));
            let ds = |x: &DVector<f64>, y: &DVector<f64>| sphere_distance(x, y, c);
            prop_assert!(ds(&ua, &ue) <= ds(&ua, &ub) + ds(&ub, &ue) + 1e-7);
            prop_assert!(ds(&ua, &ua) < 1e-6);
        }
    }
}
