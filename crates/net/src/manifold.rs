//! Multi-manifold feature maps and distances (Sec. III-D, eq. 14-19) on candle tensors, batched over
//! every leading dimension: embeddings are `[.., C]`.
//!
//! Numerically safe: norms carry an ε under the square root (finite gradients at 0), points are kept
//! inside the Poincaré ball, and `acos` / `acosh` arguments are clamped (see [`crate::ops`]). The float64
//! reference is `mmgrasp_geometry::manifold`.

use candle_core::{DType, Result, Tensor, D};

use crate::ops::{acos, acosh};

/// ε under the square root of a norm.
pub const NORM_EPS: f64 = 1e-12;
/// Relative margin kept inside the ball's boundary (as the f64 reference).
pub const BALL_EPS: f64 = mmgrasp_geometry::manifold::BALL_EPS;

fn safe_norm(x: &Tensor) -> Result<Tensor> {
    (x.sqr()?.sum_keepdim(D::Minus1)? + NORM_EPS * NORM_EPS)?.sqrt()
}

/// Eq. 14, `Exp_0^c(z) = tanh(√c‖z‖) z / (√c‖z‖)`, then scaled back inside the ball if rounding put
/// it on the boundary. `[.., C] -> [.., C]`.
pub fn poincare_exp0(z: &Tensor, c: f64) -> Result<Tensor> {
    let sc = c.sqrt();
    let n = (safe_norm(z)? * sc)?;
    let p = z.broadcast_mul(&(n.tanh()? / &n)?)?;
    let max = (1.0 - BALL_EPS) / sc;
    let pn = safe_norm(&p)?;
    let scale = (pn.recip()? * max)?.clamp(0.0, 1.0)?;
    p.broadcast_mul(&scale)
}

/// Eq. 18, the Poincaré-ball geodesic distance. `[.., C] x [.., C] -> [..]`.
pub fn poincare_distance(p: &Tensor, q: &Tensor, c: f64) -> Result<Tensor> {
    let denom = |x: &Tensor| -> Result<Tensor> {
        x.sqr()?
            .sum(D::Minus1)?
            .affine(-c, 1.0)?
            .clamp(BALL_EPS, f64::MAX)
    };
    let num = (p - q)?.sqr()?.sum(D::Minus1)?;
    let arg = ((num * (2.0 * c))? / (denom(p)? * denom(q)?)?)?.affine(1.0, 1.0)?;
    acosh(&arg)? / c.sqrt()
}

/// Eq. 15, the exponential map at the north pole `n = (0, …, 0, 1/√c)` of the sphere of radius `1/√c`.
/// `[.., C] -> [.., C + 1]`.
pub fn sphere_exp_north(z: &Tensor, c: f64) -> Result<Tensor> {
    let sc = c.sqrt();
    let n = (safe_norm(z)? * sc)?;
    let tangent = z.broadcast_mul(&(n.sin()? / &n)?)?;
    let pole = (n.cos()? / sc)?;
    Tensor::cat(&[tangent, pole], D::Minus1)
}

/// Eq. 19, the spherical geodesic distance `(1/√c) arccos(c⟨u, v⟩)` (eq. 19 at c = 1). `[.., C+1] x
/// [.., C+1] -> [..]`.
pub fn sphere_distance(u: &Tensor, v: &Tensor, c: f64) -> Result<Tensor> {
    acos(&((u * v)?.sum(D::Minus1)? * c)?)? / c.sqrt()
}

/// Eq. 17, `L_reg = 2/(N(N-1)) Σ_{i<j} [λ_hyp d_H(p_i, p_j) + λ_sph d_S(u_i, u_j)]`, for embeddings of
/// the same points at N scales (`p[i]`: `[B, C]` on the ball, `u[i]`: `[B, C+1]` on the sphere), averaged
/// over the batch. A scalar.
pub fn multi_manifold_regulariser(
    p: &[Tensor],
    u: &[Tensor],
    c: f64,
    lambda_hyp: f64,
    lambda_sph: f64,
) -> Result<Tensor> {
    let n = p.len();
    if n != u.len() {
        candle_core::bail!("{} hyperbolic but {} spherical embeddings", n, u.len());
    }
    let dtype = p.first().map_or(DType::F32, |t| t.dtype());
    let device = p
        .first()
        .map(|t| t.device().clone())
        .unwrap_or(candle_core::Device::Cpu);
    let mut total = Tensor::zeros((), dtype, &device)?;
    if n < 2 {
        return Ok(total);
    }
    for i in 0..n {
        for j in i + 1..n {
            let dh = (poincare_distance(&p[i], &p[j], c)?.mean_all()? * lambda_hyp)?;
            let ds = (sphere_distance(&u[i], &u[j], c)?.mean_all()? * lambda_sph)?;
            total = ((total + dh)? + ds)?;
        }
    }
    total * (2.0 / (n * (n - 1)) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::tests::check_gradient;
    use candle_core::Device;
    use mmgrasp_geometry::manifold as reference;
    use nalgebra::DVector;

    fn rows(v: &[f64], c: usize) -> Vec<DVector<f64>> {
        v.chunks(c).map(DVector::from_row_slice).collect()
    }

    fn t(v: &[f64], c: usize) -> Tensor {
        Tensor::from_slice(v, (v.len() / c, c), &Device::Cpu).unwrap()
    }

    const Z: [f64; 12] = [
        0.3, -1.2, 0.5, 2.0, 0.1, -0.4, 0.0, 0.0, 0.0, -3.0, 4.0, 1.0,
    ];
    const W: [f64; 12] = [
        -0.2, 0.7, 1.5, 0.4, -0.9, 0.3, 0.05, 0.0, -0.1, 1.0, -1.0, 2.0,
    ];

    #[test]
    fn matches_the_float64_reference() {
        for c in [0.5, 1.0, 2.0] {
            let (z, w) = (t(&Z, 3), t(&W, 3));
            let p: Vec<f64> = poincare_exp0(&z, c)
                .unwrap()
                .flatten_all()
                .unwrap()
                .to_vec1()
                .unwrap();
            let (rz, rw) = (rows(&Z, 3), rows(&W, 3));
            for (i, (a, b)) in rz.iter().zip(&rw).enumerate() {
                let (pa, pb) = (
                    reference::poincare_exp0(a, c),
                    reference::poincare_exp0(b, c),
                );
                for k in 0..3 {
                    assert!((p[3 * i + k] - pa[k]).abs() < 1e-9, "exp0 row {i}");
                }
                let dh: Vec<f64> = poincare_distance(
                    &poincare_exp0(&z, c).unwrap(),
                    &poincare_exp0(&w, c).unwrap(),
                    c,
                )
                .unwrap()
                .to_vec1()
                .unwrap();
                assert!(
                    (dh[i] - reference::poincare_distance(&pa, &pb, c)).abs() < 1e-6,
                    "d_H row {i}: {} vs {}",
                    dh[i],
                    reference::poincare_distance(&pa, &pb, c)
                );
                let (ua, ub) = (
                    reference::sphere_exp_north(a, c),
                    reference::sphere_exp_north(b, c),
                );
                let u: Vec<f64> = sphere_exp_north(&z, c)
                    .unwrap()
                    .flatten_all()
                    .unwrap()
                    .to_vec1()
                    .unwrap();
                for k in 0..4 {
                    assert!((u[4 * i + k] - ua[k]).abs() < 1e-9, "exp_n row {i}");
                }
                let ds: Vec<f64> = sphere_distance(
                    &sphere_exp_north(&z, c).unwrap(),
                    &sphere_exp_north(&w, c).unwrap(),
                    c,
                )
                .unwrap()
                .to_vec1()
                .unwrap();
                assert!(
                    (ds[i] - reference::sphere_distance(&ua, &ub, c)).abs() < 1e-5,
                    "d_S row {i}"
                );
            }
        }
    }

    #[test]
    fn regulariser_matches_reference_and_has_gradients() {
        let c = 1.0;
        let scales = [t(&Z, 3), t(&W, 3), (t(&Z, 3) * 0.5).unwrap()];
        let p: Vec<Tensor> = scales
            .iter()
            .map(|s| poincare_exp0(s, c).unwrap())
            .collect();
        let u: Vec<Tensor> = scales
            .iter()
            .map(|s| sphere_exp_north(s, c).unwrap())
            .collect();
        let got = multi_manifold_regulariser(&p, &u, c, 0.05, 0.05)
            .unwrap()
            .to_scalar::<f64>()
            .unwrap();
        let mut expect = 0.0;
        let half: Vec<f64> = Z.iter().map(|v| v * 0.5).collect();
        for b in 0..4 {
            let zs: Vec<DVector<f64>> = [&Z[..], &W[..], &half[..]]
                .iter()
                .map(|s| DVector::from_row_slice(&s[3 * b..3 * b + 3]))
                .collect();
            let ps: Vec<_> = zs.iter().map(|z| reference::poincare_exp0(z, c)).collect();
            let us: Vec<_> = zs
                .iter()
                .map(|z| reference::sphere_exp_north(z, c))
                .collect();
            expect += reference::multi_manifold_regulariser(&ps, &us, c, 0.05, 0.05) / 4.0;
        }
        assert!((got - expect).abs() < 1e-6, "{got} vs {expect}");
        // Finite-difference gradient of the whole regulariser w.r.t. one scale's features.
        let others = [t(&W, 3), (t(&Z, 3) * 0.5).unwrap()];
        check_gradient(
            |x| {
                let x = x.reshape((4, 3))?;
                let all = [x.clone(), others[0].clone(), others[1].clone()];
                let p: Vec<Tensor> = all
                    .iter()
                    .map(|s| poincare_exp0(s, c))
                    .collect::<Result<_>>()?;
                let u: Vec<Tensor> = all
                    .iter()
                    .map(|s| sphere_exp_north(s, c))
                    .collect::<Result<_>>()?;
                multi_manifold_regulariser(&p, &u, c, 0.05, 0.05)
            },
            &[
                0.3, -1.2, 0.5, 2.0, 0.1, -0.4, 0.2, 0.1, -0.3, -3.0, 4.0, 1.0,
            ],
            1e-4,
        );
    }

    #[test]
    fn safe_at_zero_and_at_the_boundary() {
        let z = t(&[0.0, 0.0, 0.0, 1e4, 0.0, 0.0], 3);
        let p = poincare_exp0(&z, 1.0).unwrap();
        let d: Vec<f64> = poincare_distance(&p, &p.zeros_like().unwrap(), 1.0)
            .unwrap()
            .to_vec1()
            .unwrap();
        assert!(d.iter().all(|v| v.is_finite()));
        check_gradient(
            |x| poincare_exp0(&x.reshape((1, 3))?, 1.0)?.sum_all(),
            &[0.0, 0.0, 0.0],
            1e-4,
        );
        check_gradient(
            |x| sphere_exp_north(&x.reshape((1, 3))?, 1.0)?.sum_all(),
            &[1e-9, 0.0, 0.0],
            1e-3,
        );
    }
}
