//! Fused CPU kernels for the vector attention of eq. 9. Composed of candle ops, ρ (the softmax over the
//! K neighbours) and the weighted sum allocate ~10 `[N, K, C]` temporaries forward and as many again
//! backward; here they are one pass each way, with rayon over the points. Other devices (the `cuda`
//! feature) use the composed form.

use candle_core::{CpuStorage, CustomOp2, Layout, Result, Shape, Tensor, D};
use rayon::prelude::*;

/// `Σ_k softmax_k(logits)[n, k, c] · values[n, k, c]`: `[N, K, C]` × `[N, K, C]` → `[N, C]`.
pub fn softmax_weighted_sum(logits: &Tensor, values: &Tensor) -> Result<Tensor> {
    if logits.dims() != values.dims() || logits.rank() != 3 {
        candle_core::bail!(
            "softmax_weighted_sum: logits {:?} and values {:?} must be the same [N, K, C]",
            logits.dims(),
            values.dims()
        );
    }
    if !logits.device().is_cpu() || logits.dtype() != candle_core::DType::F32 {
        let w = candle_nn::ops::softmax(logits, 1)?;
        return (w * values)?.sum(1);
    }
    logits
        .contiguous()?
        .apply_op2(&values.contiguous()?, SoftmaxWeightedSum)
}

struct SoftmaxWeightedSum;

fn contiguous<'a>(s: &'a CpuStorage, l: &Layout) -> Result<&'a [f32]> {
    let CpuStorage::F32(v) = s else {
        candle_core::bail!("softmax_weighted_sum: f32 only")
    };
    let Some((a, b)) = l.contiguous_offsets() else {
        candle_core::bail!("softmax_weighted_sum: contiguous inputs only")
    };
    Ok(&v[a..b])
}

/// The softmax weights of one point's `[K, C]` block, written into `w`.
fn weights(logits: &[f32], k: usize, c: usize, w: &mut [f32]) {
    for ch in 0..c {
        let max = (0..k)
            .map(|j| logits[j * c + ch])
            .fold(f32::NEG_INFINITY, f32::max);
        let mut sum = 0.0;
        for j in 0..k {
            let e = (logits[j * c + ch] - max).exp();
            w[j * c + ch] = e;
            sum += e;
        }
        for j in 0..k {
            w[j * c + ch] /= sum;
        }
    }
}

impl CustomOp2 for SoftmaxWeightedSum {
    fn name(&self) -> &'static str {
        "softmax-weighted-sum"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (logits, values) = (contiguous(s1, l1)?, contiguous(s2, l2)?);
        let (n, k, c) = l1.shape().dims3()?;
        let mut out = vec![0f32; n * c];
        out.par_chunks_mut(c).enumerate().for_each(|(i, o)| {
            let block = i * k * c..(i + 1) * k * c;
            let mut w = vec![0f32; k * c];
            weights(&logits[block.clone()], k, c, &mut w);
            let v = &values[block];
            for j in 0..k {
                for ch in 0..c {
                    o[ch] += w[j * c + ch] * v[j * c + ch];
                }
            }
        });
        Ok((CpuStorage::F32(out), Shape::from((n, c))))
    }

    /// With w = softmax(logits) and out = Σ_k w v: ∂L/∂v = w · g and
    /// ∂L/∂logits = w · g · (v - out), per (point, neighbour, channel).
    fn bwd(
        &self,
        logits: &Tensor,
        values: &Tensor,
        res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let (n, k, c) = logits.dims3()?;
        let flat = |t: &Tensor| -> Result<Vec<f32>> { t.contiguous()?.flatten_all()?.to_vec1() };
        let (l, v, o, g) = (flat(logits)?, flat(values)?, flat(res)?, flat(grad)?);
        let mut dl = vec![0f32; n * k * c];
        let mut dv = vec![0f32; n * k * c];
        dl.par_chunks_mut(k * c)
            .zip(dv.par_chunks_mut(k * c))
            .enumerate()
            .for_each(|(i, (dl, dv))| {
                let block = i * k * c..(i + 1) * k * c;
                weights(&l[block.clone()], k, c, dv);
                let (v, o, g) = (&v[block], &o[i * c..(i + 1) * c], &g[i * c..(i + 1) * c]);
                for j in 0..k {
                    for ch in 0..c {
                        let wg = dv[j * c + ch] * g[ch];
                        dv[j * c + ch] = wg;
                        dl[j * c + ch] = wg * (v[j * c + ch] - o[ch]);
                    }
                }
            });
        let dev = logits.device();
        Ok((
            Some(Tensor::from_vec(dl, (n, k, c), dev)?),
            Some(Tensor::from_vec(dv, (n, k, c), dev)?),
        ))
    }
}

/// The composed reference (candle's own ops), for tests and benchmarks.
pub fn softmax_weighted_sum_composed(logits: &Tensor, values: &Tensor) -> Result<Tensor> {
    (candle_nn::ops::softmax(logits, 1)? * values)?.sum(D::Minus2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    #[test]
    fn fused_matches_composed_in_value_and_gradient() {
        let dev = Device::Cpu;
        let l = Var::randn(0f32, 2.0, (7, 5, 3), &dev).unwrap();
        let v = Var::randn(0f32, 1.0, (7, 5, 3), &dev).unwrap();
        let target = Tensor::randn(0f32, 1.0, (7, 3), &dev).unwrap();
        let run = |f: fn(&Tensor, &Tensor) -> Result<Tensor>| {
            let out = f(l.as_tensor(), v.as_tensor()).unwrap();
            let loss = (&out - &target).unwrap().sqr().unwrap().sum_all().unwrap();
            let g = loss.backward().unwrap();
            let flat = |t: &Tensor| t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
            (
                flat(&out),
                flat(g.get(l.as_tensor()).unwrap()),
                flat(g.get(v.as_tensor()).unwrap()),
            )
        };
        let fused = run(softmax_weighted_sum);
        let composed = run(softmax_weighted_sum_composed);
        for (a, b) in [
            (&fused.0, &composed.0),
            (&fused.1, &composed.1),
            (&fused.2, &composed.2),
        ] {
            let err = a
                .iter()
                .zip(b)
                .map(|(x, y)| (x - y).abs())
                .fold(0f32, f32::max);
            assert!(err < 1e-5, "max error {err}");
        }
        assert!(
            softmax_weighted_sum(l.as_tensor(), &target).is_err(),
            "shapes checked"
        );
    }
}
