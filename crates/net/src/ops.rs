//! Differentiable operations candle lacks (`acos`, `acosh`), with analytic backward passes.

use candle_core::{CpuStorage, CustomOp1, Layout, Result, Shape, Tensor};

/// Floor of the squared-root term in the derivatives of `acos` and `acosh`: values stay exact, the
/// gradient is bounded by `1/sqrt(GRAD_EPS)` where the true one diverges (|x| = 1 for acos, x = 1 for acosh).
pub const GRAD_EPS: f64 = 1e-6;

/// An elementwise function with its derivative, as a candle custom op.
struct Unary {
    name: &'static str,
    f: fn(f64) -> f64,
    /// The derivative, written with tensor ops (so it is itself differentiable in candle).
    df: fn(&Tensor) -> Result<Tensor>,
}

impl CustomOp1 for Unary {
    fn name(&self) -> &'static str {
        self.name
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let f = self.f;
        let out = match storage {
            CpuStorage::F32(v) => {
                CpuStorage::F32(map_strided(v, layout, |x| f(f64::from(x)) as f32))
            }
            CpuStorage::F64(v) => CpuStorage::F64(map_strided(v, layout, f)),
            _ => candle_core::bail!("{}: only f32 and f64 are supported", self.name),
        };
        Ok((out, layout.shape().clone()))
    }

    fn bwd(&self, arg: &Tensor, _res: &Tensor, grad_res: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(grad_res.mul(&(self.df)(arg)?)?))
    }
}

/// `acos(x)` with x clamped to [-1, 1]; d/dx = -1 / sqrt(max(1 - x², ε)).
pub fn acos(x: &Tensor) -> Result<Tensor> {
    x.apply_op1(Unary {
        name: "acos",
        f: |x| x.clamp(-1.0, 1.0).acos(),
        df: |x| {
            x.sqr()?
                .affine(-1.0, 1.0)?
                .clamp(GRAD_EPS, f64::MAX)?
                .sqrt()?
                .recip()?
                .neg()
        },
    })
}

/// `acosh(x)` with x clamped to ≥ 1; d/dx = 1 / sqrt(max(x² - 1, ε)).
pub fn acosh(x: &Tensor) -> Result<Tensor> {
    x.apply_op1(Unary {
        name: "acosh",
        f: |x| x.max(1.0).acosh(),
        df: |x| {
            x.sqr()?
                .affine(1.0, -1.0)?
                .clamp(GRAD_EPS, f64::MAX)?
                .sqrt()?
                .recip()
        },
    })
}

fn map_strided<T: Copy>(v: &[T], layout: &Layout, f: impl Fn(T) -> T) -> Vec<T> {
    match layout.contiguous_offsets() {
        Some((a, b)) => v[a..b].iter().map(|&x| f(x)).collect(),
        None => {
            // Walk the multi-index in row-major order and follow the strides.
            let (dims, strides) = (layout.dims(), layout.stride());
            let n: usize = dims.iter().product();
            let mut idx = vec![0usize; dims.len()];
            let mut out = Vec::with_capacity(n);
            for _ in 0..n {
                let off = layout.start_offset()
                    + idx.iter().zip(strides).map(|(i, s)| i * s).sum::<usize>();
                out.push(f(v[off]));
                for d in (0..dims.len()).rev() {
                    idx[d] += 1;
                    if idx[d] < dims[d] {
                        break;
                    }
                    idx[d] = 0;
                }
            }
            out
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use candle_core::{Device, Var};

    /// Checks d(sum f(x))/dx against central finite differences.
    pub fn check_gradient(f: impl Fn(&Tensor) -> Result<Tensor>, x0: &[f64], tol: f64) {
        let dev = Device::Cpu;
        let x = Var::from_slice(x0, x0.len(), &dev).unwrap();
        let y = f(x.as_tensor()).unwrap().sum_all().unwrap();
        let g = y.backward().unwrap();
        let grad: Vec<f64> = g.get(&x).unwrap().to_vec1().unwrap();
        let h = 1e-6;
        for i in 0..x0.len() {
            let eval = |d: f64| {
                let mut v = x0.to_vec();
                v[i] += d;
                f(&Tensor::from_slice(&v, v.len(), &dev).unwrap())
                    .unwrap()
                    .sum_all()
                    .unwrap()
                    .to_scalar::<f64>()
                    .unwrap()
            };
            let fd = (eval(h) - eval(-h)) / (2.0 * h);
            assert!(
                (fd - grad[i]).abs() <= tol * (1.0 + fd.abs()),
                "d/dx{i}: analytic {} vs finite difference {fd}",
                grad[i]
            );
        }
    }

    #[test]
    fn acos_and_acosh_values_and_gradients() {
        let dev = Device::Cpu;
        let xs: [f64; 5] = [-0.9, -0.3, 0.0, 0.5, 0.99];
        let t = Tensor::from_slice(&xs, 5, &dev).unwrap();
        let got: Vec<f64> = acos(&t).unwrap().to_vec1().unwrap();
        for (g, x) in got.iter().zip(xs) {
            assert!((g - x.acos()).abs() < 1e-12);
        }
        check_gradient(acos, &xs, 1e-5);
        let ys: [f64; 4] = [1.01, 1.5, 3.0, 10.0];
        let t = Tensor::from_slice(&ys, 4, &dev).unwrap();
        let got: Vec<f64> = acosh(&t).unwrap().to_vec1().unwrap();
        for (g, y) in got.iter().zip(ys) {
            assert!((g - y.acosh()).abs() < 1e-12);
        }
        check_gradient(acosh, &ys, 1e-5);
        // Strided input (a transposed view) goes through the same kernel.
        let m = Tensor::from_slice(&[0.1f64, 0.2, 0.3, 0.4, 0.5, 0.6], (2, 3), &dev)
            .unwrap()
            .t()
            .unwrap();
        let got: Vec<Vec<f64>> = acos(&m).unwrap().to_vec2().unwrap();
        assert!(
            (got[0][1] - 0.4f64.acos()).abs() < 1e-12 && (got[2][0] - 0.3f64.acos()).abs() < 1e-12
        );
        // Clamped: finite at and beyond the domain edges.
        let edge = Tensor::from_slice(&[1.0f64, 1.2, -1.3], 3, &dev).unwrap();
        assert!(acos(&edge)
            .unwrap()
            .to_vec1::<f64>()
            .unwrap()
            .iter()
            .all(|v| v.is_finite()));
        assert!(acosh(&Tensor::from_slice(&[1.0f64, 0.5], 2, &dev).unwrap())
            .unwrap()
            .to_vec1::<f64>()
            .unwrap()
            .iter()
            .all(|v| v.is_finite()));
    }
}
