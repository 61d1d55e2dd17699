//! Fused CPU kernels for the vector attention of eq. 9. Composed of candle ops, every neighbourhood
//! gather, subtraction, addition and the softmax over the K neighbours is a graph node over an
//! `[N·K, C]` tensor, and candle's backward pays each one a fresh gradient, a zero fill and an
//! accumulation. Here each of those chains is one pass forward and one backward, with rayon over the
//! points; the matrix products between them stay candle's (gemm). Other devices (the `cuda` feature)
//! and other dtypes use the composed forms, which are also the references of the tests.
//!
//! Layouts: per-point tensors `[N, C]`; neighbour indices `[N, K]` u32; per-pair tensors `[N·K, C]`,
//! row `i·K + k` for the k-th neighbour of point i.

use candle_core::{CpuStorage, CustomOp2, CustomOp3, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

/// The f32 values of a custom op's contiguous CPU input; `what` names the op in the error.
pub fn contiguous_f32<'a>(s: &'a CpuStorage, l: &Layout, what: &str) -> Result<&'a [f32]> {
    let CpuStorage::F32(v) = s else {
        candle_core::bail!("{what}: f32 only")
    };
    let Some((a, b)) = l.contiguous_offsets() else {
        candle_core::bail!("{what}: contiguous inputs only")
    };
    Ok(&v[a..b])
}

fn indices<'a>(s: &'a CpuStorage, l: &Layout) -> Result<&'a [u32]> {
    let CpuStorage::U32(v) = s else {
        candle_core::bail!("neighbour indices must be u32")
    };
    let Some((a, b)) = l.contiguous_offsets() else {
        candle_core::bail!("neighbour indices must be contiguous")
    };
    Ok(&v[a..b])
}

fn fused_path(t: &Tensor) -> bool {
    t.device().is_cpu() && t.dtype() == candle_core::DType::F32
}

/// Whether an inference kernel may run instead of the composed ops: `x` is an f32 CPU tensor and
/// neither it nor any of `params` tracks a gradient (a loaded checkpoint, not training's Vars).
pub fn inference_path(x: &Tensor, params: &[&Tensor]) -> bool {
    fused_path(x) && !x.track_op() && params.iter().all(|p| !p.track_op())
}

fn host(t: &Tensor) -> Result<Vec<f32>> {
    t.contiguous()?.flatten_all()?.to_vec1()
}

/// What a pair row is made of, `[N·K, C]`, for centre point i and neighbour j = idx[i, k].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Pair {
    /// `relu(a_i − b_j)`; inputs `(a, b, idx)`.
    DiffRelu,
    /// `a_i − b_j + d`; inputs `(ab = [a | b] as [N, 2C], idx, d)`.
    DiffAdd,
    /// `b_j + d`; inputs `(b, idx, d)`.
    GatherAdd,
}

struct PairOp(Pair);

impl PairOp {
    /// `(centre rows, neighbour rows, their column offset, row stride)` of the per-point input.
    fn split(&self, width: usize) -> (Option<usize>, usize, usize) {
        match self.0 {
            Pair::DiffRelu | Pair::GatherAdd => (None, 0, width),
            Pair::DiffAdd => (Some(0), width / 2, width),
        }
    }
}

/// Parallel reductions split their input into this many runs, each summed on its own and the runs'
/// sums added in turn: the floating-point result then depends neither on scheduling nor on the number
/// of cores (same seed, same checkpoint on any machine).
const REDUCTION_RUNS: usize = 4;

/// `out[m] = Σ_{r: idx[r] = m} g[r]` for rows `r` of `g` `[R, C]`: each of [`REDUCTION_RUNS`] runs of
/// rows is scattered into its own `[n, C]` buffer, then the buffers are summed.
fn scatter_rows(g: &[f32], idx: &[u32], n: usize, c: usize) -> Vec<f32> {
    let run = idx.len().div_ceil(REDUCTION_RUNS).max(1);
    let parts: Vec<Vec<f32>> = idx
        .par_chunks(run)
        .enumerate()
        .map(|(t, ids)| {
            let mut acc = vec![0f32; n * c];
            for (r, &m) in ids.iter().enumerate() {
                let row = &g[(t * run + r) * c..(t * run + r + 1) * c];
                let dst = &mut acc[m as usize * c..(m as usize + 1) * c];
                dst.iter_mut().zip(row).for_each(|(d, s)| *d += s);
            }
            acc
        })
        .collect();
    let mut parts = parts.into_iter();
    let mut out = parts.next().unwrap_or_else(|| vec![0f32; n * c]);
    for p in parts {
        out.iter_mut().zip(&p).for_each(|(o, s)| *o += s);
    }
    out
}

/// `out[i] = Σ_k g[i·K + k]`, `[N·K, C]` → `[N, C]`.
fn sum_over_neighbours(g: &[f32], k: usize, c: usize) -> Vec<f32> {
    let mut out = vec![0f32; g.len() / k];
    out.par_chunks_mut(c).enumerate().for_each(|(i, o)| {
        for row in g[i * k * c..(i + 1) * k * c].chunks(c) {
            o.iter_mut().zip(row).for_each(|(o, s)| *o += s);
        }
    });
    out
}

impl CustomOp3 for PairOp {
    fn name(&self) -> &'static str {
        match self.0 {
            Pair::DiffRelu => "neighbour-diff-relu",
            Pair::DiffAdd => "neighbour-diff-add",
            Pair::GatherAdd => "neighbour-gather-add",
        }
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let name = self.name();
        let (n, width) = l1.shape().dims2()?;
        let feats = contiguous_f32(s1, l1, name)?;
        let (idx, k, extra) = match self.0 {
            Pair::DiffRelu => (indices(s3, l3)?, l3.shape().dims2()?.1, None),
            _ => (
                indices(s2, l2)?,
                l2.shape().dims2()?.1,
                Some(contiguous_f32(s3, l3, name)?),
            ),
        };
        let (centre, off, stride) = self.split(width);
        let c = if self.0 == Pair::DiffAdd {
            width / 2
        } else {
            width
        };
        let nb_feats: &[f32] = if self.0 == Pair::DiffRelu {
            contiguous_f32(s2, l2, name)?
        } else {
            feats
        };
        let mut out = vec![0f32; n * k * c];
        out.par_chunks_mut(k * c)
            .enumerate()
            .for_each(|(i, block)| {
                for (kk, row) in block.chunks_mut(c).enumerate() {
                    let j = idx[i * k + kk] as usize;
                    let nb = &nb_feats[j * stride + off..j * stride + off + c];
                    match self.0 {
                        Pair::DiffRelu => {
                            let a = &feats[i * width..i * width + c];
                            for ch in 0..c {
                                row[ch] = (a[ch] - nb[ch]).max(0.0);
                            }
                        }
                        Pair::DiffAdd => {
                            let a0 = i * stride + centre.unwrap_or(0);
                            let a = &feats[a0..a0 + c];
                            let d = &extra.expect("d")[(i * k + kk) * c..(i * k + kk + 1) * c];
                            for ch in 0..c {
                                row[ch] = a[ch] - nb[ch] + d[ch];
                            }
                        }
                        Pair::GatherAdd => {
                            let d = &extra.expect("d")[(i * k + kk) * c..(i * k + kk + 1) * c];
                            for ch in 0..c {
                                row[ch] = nb[ch] + d[ch];
                            }
                        }
                    }
                }
            });
        Ok((CpuStorage::F32(out), Shape::from((n * k, c))))
    }

    /// With g the output gradient (masked by `out > 0` after a ReLU): the centre input gets `Σ_k g`,
    /// the neighbour input the scatter of `∓g` onto the neighbours' rows, `d` gets `g` itself.
    fn bwd(
        &self,
        a1: &Tensor,
        a2: &Tensor,
        a3: &Tensor,
        res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (n, width) = a1.dims2()?;
        let idx_t = if self.0 == Pair::DiffRelu { a3 } else { a2 };
        let k = idx_t.dim(1)?;
        let idx: Vec<u32> = idx_t.flatten_all()?.to_vec1()?;
        let mut g = host(grad)?;
        if self.0 == Pair::DiffRelu {
            let r = host(res)?;
            g.par_iter_mut()
                .zip(r.par_iter())
                .for_each(|(g, r)| *g = if *r > 0.0 { *g } else { 0.0 });
        }
        let dev = a1.device();
        let c = grad.dim(1)?;
        let scattered = scatter_rows(&g, &idx, n, c);
        match self.0 {
            Pair::DiffRelu => {
                let da = sum_over_neighbours(&g, k, c);
                let db: Vec<f32> = scattered.into_iter().map(|v| -v).collect();
                Ok((
                    Some(Tensor::from_vec(da, (n, c), dev)?),
                    Some(Tensor::from_vec(db, (n, c), dev)?),
                    None,
                ))
            }
            Pair::DiffAdd => {
                let da = sum_over_neighbours(&g, k, c);
                let mut dab = vec![0f32; n * width];
                dab.par_chunks_mut(width).enumerate().for_each(|(i, row)| {
                    row[..c].copy_from_slice(&da[i * c..(i + 1) * c]);
                    for (d, s) in row[c..].iter_mut().zip(&scattered[i * c..(i + 1) * c]) {
                        *d = -s;
                    }
                });
                Ok((
                    Some(Tensor::from_vec(dab, (n, width), dev)?),
                    None,
                    Some(grad.clone()),
                ))
            }
            Pair::GatherAdd => Ok((
                Some(Tensor::from_vec(scattered, (n, c), dev)?),
                None,
                Some(grad.clone()),
            )),
        }
    }
}

fn check_pairs(what: &str, feats: &Tensor, idx: &Tensor, pairs: Option<&Tensor>) -> Result<()> {
    let (n, k) = idx.dims2()?;
    if feats.rank() != 2 || feats.dim(0)? != n {
        candle_core::bail!("{what}: features {:?} for {n} points", feats.dims());
    }
    if let Some(d) = pairs {
        if d.dims() != [n * k, feats.dim(1)?] {
            candle_core::bail!(
                "{what}: pair tensor {:?}, expected [{}, {}]",
                d.dims(),
                n * k,
                feats.dim(1)?
            );
        }
    }
    Ok(())
}

fn gather(t: &Tensor, idx: &Tensor) -> Result<Tensor> {
    t.index_select(&idx.flatten_all()?, 0)
}

fn repeat_centres(t: &Tensor, k: usize) -> Result<Tensor> {
    let (n, c) = t.dims2()?;
    t.unsqueeze(1)?.broadcast_as((n, k, c))?.reshape((n * k, c))
}

/// `relu(a_i − b_j)` over every (point i, neighbour j = idx[i, k]): `[N, C]`, `[N, C]`, `[N, K]` →
/// `[N·K, C]`. With a = W p + bias and b = W p this is the first layer of the positional encoding
/// θ(p_i − p_j) of eq. 9, computed per point instead of per pair.
pub fn neighbour_diff_relu(a: &Tensor, b: &Tensor, idx: &Tensor) -> Result<Tensor> {
    check_pairs("neighbour_diff_relu", a, idx, None)?;
    if !fused_path(a) {
        return neighbour_diff_relu_composed(a, b, idx);
    }
    a.contiguous()?
        .apply_op3(&b.contiguous()?, &idx.contiguous()?, PairOp(Pair::DiffRelu))
}

/// `a_i − b_j + d` (eq. 9's `ψ1(x_i) − ψ2(x_j) + Δ`): `[N, C]`, `[N, C]`, `[N, K]`, `[N·K, C]` →
/// `[N·K, C]`.
pub fn neighbour_diff_add(a: &Tensor, b: &Tensor, idx: &Tensor, d: &Tensor) -> Result<Tensor> {
    check_pairs("neighbour_diff_add", a, idx, Some(d))?;
    if !fused_path(a) {
        return neighbour_diff_add_composed(a, b, idx, d);
    }
    Tensor::cat(&[a, b], 1)?.apply_op3(&idx.contiguous()?, &d.contiguous()?, PairOp(Pair::DiffAdd))
}

/// `b_j + d` (eq. 9's `ψ3(x_j) + Δ`): `[N, C]`, `[N, K]`, `[N·K, C]` → `[N·K, C]`.
pub fn neighbour_gather_add(b: &Tensor, idx: &Tensor, d: &Tensor) -> Result<Tensor> {
    check_pairs("neighbour_gather_add", b, idx, Some(d))?;
    if !fused_path(b) {
        return neighbour_gather_add_composed(b, idx, d);
    }
    b.contiguous()?.apply_op3(
        &idx.contiguous()?,
        &d.contiguous()?,
        PairOp(Pair::GatherAdd),
    )
}

/// Composed reference of [`neighbour_diff_relu`].
pub fn neighbour_diff_relu_composed(a: &Tensor, b: &Tensor, idx: &Tensor) -> Result<Tensor> {
    (repeat_centres(a, idx.dim(1)?)? - gather(b, idx)?)?.relu()
}

/// Composed reference of [`neighbour_diff_add`].
pub fn neighbour_diff_add_composed(
    a: &Tensor,
    b: &Tensor,
    idx: &Tensor,
    d: &Tensor,
) -> Result<Tensor> {
    (repeat_centres(a, idx.dim(1)?)? - gather(b, idx)?)? + d
}

/// Composed reference of [`neighbour_gather_add`].
pub fn neighbour_gather_add_composed(b: &Tensor, idx: &Tensor, d: &Tensor) -> Result<Tensor> {
    gather(b, idx)? + d
}

/// `relu(x + b)`: `[R, C]`, `[C]` → `[R, C]`, a linear layer's bias and its ReLU in one pass (candle's
/// ReLU backward alone makes four `[R, C]` temporaries).
pub fn bias_relu(x: &Tensor, b: &Tensor) -> Result<Tensor> {
    let (_, c) = x.dims2()?;
    if b.dims() != [c] {
        candle_core::bail!("bias_relu: bias {:?} for {c} channels", b.dims());
    }
    if !fused_path(x) {
        return bias_relu_composed(x, b);
    }
    x.contiguous()?.apply_op2(&b.contiguous()?, BiasRelu)
}

/// Composed reference of [`bias_relu`].
pub fn bias_relu_composed(x: &Tensor, b: &Tensor) -> Result<Tensor> {
    x.broadcast_add(b)?.relu()
}

struct BiasRelu;

impl CustomOp2 for BiasRelu {
    fn name(&self) -> &'static str {
        "bias-relu"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (x, b) = (
            contiguous_f32(s1, l1, self.name())?,
            contiguous_f32(s2, l2, self.name())?,
        );
        let c = b.len();
        let mut out = vec![0f32; x.len()];
        out.par_chunks_mut(c)
            .zip(x.par_chunks(c))
            .for_each(|(o, x)| {
                for ch in 0..c {
                    o[ch] = (x[ch] + b[ch]).max(0.0);
                }
            });
        Ok((CpuStorage::F32(out), l1.shape().clone()))
    }

    /// The gradient passes where the output is positive; the bias gets its column sums.
    fn bwd(
        &self,
        x: &Tensor,
        b: &Tensor,
        res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let c = b.dim(0)?;
        let (r, g) = (host(res)?, host(grad)?);
        let mut dx = vec![0f32; g.len()];
        dx.par_iter_mut()
            .zip(g.par_iter().zip(r.par_iter()))
            .for_each(|(d, (g, r))| *d = if *r > 0.0 { *g } else { 0.0 });
        let db = sum_blocks(&dx, c);
        Ok((
            Some(Tensor::from_vec(dx, x.dims(), x.device())?),
            Some(Tensor::from_vec(db, c, x.device())?),
        ))
    }
}

/// `out_i = Σ_k softmax_k(logits + bias)[i, k, c] · values[i, k, c]`: logits and values `[N·K, C]`,
/// bias `[K, C]` (one row per neighbour rank) → `[N, C]`. ρ and the weighted sum of eq. 9.
pub fn softmax_weighted_sum(logits: &Tensor, values: &Tensor, bias: &Tensor) -> Result<Tensor> {
    let (k, c) = bias.dims2()?;
    let (rows, cl) = logits.dims2()?;
    if logits.dims() != values.dims() || cl != c || k == 0 || rows % k != 0 {
        candle_core::bail!(
            "softmax_weighted_sum: logits {:?}, values {:?} must be the same [N·K, C] for bias {:?}",
            logits.dims(),
            values.dims(),
            bias.dims()
        );
    }
    if !fused_path(logits) {
        return softmax_weighted_sum_composed(logits, values, bias);
    }
    logits.contiguous()?.apply_op3(
        &values.contiguous()?,
        &bias.contiguous()?,
        SoftmaxWeightedSum,
    )
}

/// Composed reference of [`softmax_weighted_sum`] (candle's `ops::softmax`, which has a gradient).
pub fn softmax_weighted_sum_composed(
    logits: &Tensor,
    values: &Tensor,
    bias: &Tensor,
) -> Result<Tensor> {
    let (k, c) = bias.dims2()?;
    let n = logits.dim(0)? / k;
    let l = logits
        .reshape((n, k, c))?
        .broadcast_add(&bias.unsqueeze(0)?)?;
    (candle_nn::ops::softmax(&l, 1)? * values.reshape((n, k, c))?)?.sum(1)
}

struct SoftmaxWeightedSum;

/// The softmax weights over the K rows of one point's `[K, C]` block, written into `w`. Row by row so
/// that every loop runs along the contiguous channels.
fn weights(logits: &[f32], bias: &[f32], c: usize, w: &mut [f32]) {
    let mut max = vec![f32::NEG_INFINITY; c];
    for (wr, (lr, br)) in w.chunks_mut(c).zip(logits.chunks(c).zip(bias.chunks(c))) {
        for ch in 0..c {
            wr[ch] = lr[ch] + br[ch];
            max[ch] = max[ch].max(wr[ch]);
        }
    }
    let mut sum = vec![0f32; c];
    for wr in w.chunks_mut(c) {
        for ch in 0..c {
            wr[ch] = (wr[ch] - max[ch]).exp();
            sum[ch] += wr[ch];
        }
    }
    sum.iter_mut().for_each(|s| *s = 1.0 / *s);
    for wr in w.chunks_mut(c) {
        for ch in 0..c {
            wr[ch] *= sum[ch];
        }
    }
}

impl CustomOp3 for SoftmaxWeightedSum {
    fn name(&self) -> &'static str {
        "softmax-weighted-sum"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let name = self.name();
        let (logits, values, bias) = (
            contiguous_f32(s1, l1, name)?,
            contiguous_f32(s2, l2, name)?,
            contiguous_f32(s3, l3, name)?,
        );
        let (k, c) = l3.shape().dims2()?;
        let n = l1.shape().dims2()?.0 / k;
        let mut out = vec![0f32; n * c];
        out.par_chunks_mut(c).enumerate().for_each(|(i, o)| {
            let block = i * k * c..(i + 1) * k * c;
            let mut w = vec![0f32; k * c];
            weights(&logits[block.clone()], bias, c, &mut w);
            for (wr, vr) in w.chunks(c).zip(values[block].chunks(c)) {
                for ch in 0..c {
                    o[ch] += wr[ch] * vr[ch];
                }
            }
        });
        Ok((CpuStorage::F32(out), Shape::from((n, c))))
    }

    /// With w = softmax(logits + bias) and out = Σ_k w v: ∂L/∂v = w · g, ∂L/∂logits = w · g · (v − out)
    /// per (point, neighbour, channel), and ∂L/∂bias the sum of ∂L/∂logits over the points.
    fn bwd(
        &self,
        logits: &Tensor,
        values: &Tensor,
        bias: &Tensor,
        res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (k, c) = bias.dims2()?;
        let n = logits.dim(0)? / k;
        let (l, v, b, o, g) = (
            host(logits)?,
            host(values)?,
            host(bias)?,
            host(res)?,
            host(grad)?,
        );
        let mut dl = vec![0f32; n * k * c];
        let mut dv = vec![0f32; n * k * c];
        dl.par_chunks_mut(k * c)
            .zip(dv.par_chunks_mut(k * c))
            .enumerate()
            .for_each(|(i, (dl, dv))| {
                let block = i * k * c..(i + 1) * k * c;
                weights(&l[block.clone()], &b, c, dv);
                let (v, o, g) = (&v[block], &o[i * c..(i + 1) * c], &g[i * c..(i + 1) * c]);
                for j in 0..k {
                    for ch in 0..c {
                        let wg = dv[j * c + ch] * g[ch];
                        dv[j * c + ch] = wg;
                        dl[j * c + ch] = wg * (v[j * c + ch] - o[ch]);
                    }
                }
            });
        let db = sum_blocks(&dl, k * c);
        let dev = logits.device();
        Ok((
            Some(Tensor::from_vec(dl, (n * k, c), dev)?),
            Some(Tensor::from_vec(dv, (n * k, c), dev)?),
            Some(Tensor::from_vec(db, (k, c), dev)?),
        ))
    }
}

/// Sum of the consecutive blocks of length `len` of `x`, over [`REDUCTION_RUNS`] runs of blocks.
fn sum_blocks(x: &[f32], len: usize) -> Vec<f32> {
    let blocks = x.len() / len;
    let run = blocks.div_ceil(REDUCTION_RUNS).max(1) * len;
    let parts: Vec<Vec<f32>> = x
        .par_chunks(run)
        .map(|r| {
            let mut acc = vec![0f32; len];
            for b in r.chunks(len) {
                acc.iter_mut().zip(b).for_each(|(a, v)| *a += v);
            }
            acc
        })
        .collect();
    let mut out = vec![0f32; len];
    for p in parts {
        out.iter_mut().zip(&p).for_each(|(o, v)| *o += v);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    fn max_err(a: &[f32], b: &[f32]) -> f32 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0f32, f32::max)
    }

    /// Value and the gradients of every input of `fused` and `composed` agree, under a loss that weighs
    /// every output element differently.
    fn agree(
        inputs: &[Var],
        fused: impl Fn(&[Tensor]) -> Result<Tensor>,
        composed: impl Fn(&[Tensor]) -> Result<Tensor>,
    ) {
        let ts: Vec<Tensor> = inputs.iter().map(|v| v.as_tensor().clone()).collect();
        let run = |f: &dyn Fn(&[Tensor]) -> Result<Tensor>| {
            let out = f(&ts).unwrap();
            let w = Tensor::randn(0f32, 1.0, out.dims(), &Device::Cpu).unwrap();
            (out, w)
        };
        let (out_f, w) = run(&fused);
        let out_c = composed(&ts).unwrap();
        assert_eq!(out_f.dims(), out_c.dims());
        let flat = |t: &Tensor| t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        assert!(
            max_err(&flat(&out_f), &flat(&out_c)) < 1e-5,
            "values differ"
        );
        let gf = (&out_f * &w)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        let gc = (&out_c * &w)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        for (i, v) in inputs.iter().enumerate() {
            let (a, b) = (gf.get(v).unwrap(), gc.get(v).unwrap());
            let err = max_err(&flat(a), &flat(b));
            assert!(err < 1e-4, "input {i}: gradient error {err}");
            assert!(
                flat(a).iter().any(|x| *x != 0.0),
                "input {i}: zero gradient"
            );
        }
    }

    fn idx(n: usize, k: usize) -> Tensor {
        // Repeated neighbours so that the scatter accumulates.
        let v: Vec<u32> = (0..n * k).map(|r| ((r * 7 + r / k) % n) as u32).collect();
        Tensor::from_vec(v, (n, k), &Device::Cpu).unwrap()
    }

    fn var(shape: (usize, usize)) -> Var {
        Var::randn(0f32, 1.0, shape, &Device::Cpu).unwrap()
    }

    #[test]
    fn neighbour_kernels_match_composed_ops_in_value_and_gradient() {
        let (n, k, c) = (9, 4, 5);
        let i = idx(n, k);
        let (a, b, d) = (var((n, c)), var((n, c)), var((n * k, c)));
        agree(
            &[a.clone(), b.clone()],
            |t| neighbour_diff_relu(&t[0], &t[1], &i),
            |t| neighbour_diff_relu_composed(&t[0], &t[1], &i),
        );
        agree(
            &[a.clone(), b.clone(), d.clone()],
            |t| neighbour_diff_add(&t[0], &t[1], &i, &t[2]),
            |t| neighbour_diff_add_composed(&t[0], &t[1], &i, &t[2]),
        );
        agree(
            &[b, d],
            |t| neighbour_gather_add(&t[0], &i, &t[1]),
            |t| neighbour_gather_add_composed(&t[0], &i, &t[1]),
        );
    }

    #[test]
    fn fused_softmax_matches_composed_in_value_and_gradient() {
        let (n, k, c) = (7, 5, 3);
        let (l, v, b) = (var((n * k, c)), var((n * k, c)), var((k, c)));
        agree(
            &[l, v, b.clone()],
            |t| softmax_weighted_sum(&t[0], &t[1], &t[2]),
            |t| softmax_weighted_sum_composed(&t[0], &t[1], &t[2]),
        );
        let wrong = Tensor::zeros((n * k, c + 1), candle_core::DType::F32, &Device::Cpu).unwrap();
        assert!(
            softmax_weighted_sum(&wrong, &wrong, b.as_tensor()).is_err(),
            "shapes checked"
        );
    }

    #[test]
    fn bias_relu_matches_composed_in_value_and_gradient() {
        let (x, b) = (
            var((11, 4)),
            Var::randn(0f32, 1.0, 4, &Device::Cpu).unwrap(),
        );
        agree(
            &[x, b],
            |t| bias_relu(&t[0], &t[1]),
            |t| bias_relu_composed(&t[0], &t[1]),
        );
    }

    #[test]
    fn shape_errors_name_the_problem() {
        let i = idx(4, 2);
        let a = var((3, 2));
        let e = neighbour_diff_relu(a.as_tensor(), a.as_tensor(), &i).unwrap_err();
        assert!(e.to_string().contains("for 4 points"), "{e}");
    }
}
