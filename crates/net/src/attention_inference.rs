//! Eq. 9 for inference on the CPU: one pass per point over its K neighbour pairs.
//!
//! The training form ([`crate::attention`] with [`crate::fused`]) writes every per-pair quantity
//! (θ's hidden layer, Δ, the ψ4 input, its hidden layer, the logits, the values) as an `[N·K, C]`
//! tensor for the backward pass: eight passes over 8 MB at the finest level, and half of a 20k-point
//! `predict` (2026-12-21). Without a graph to keep, a point's K pairs fit in registers and L1: the
//! three per-pair products (Δ's output layer and ψ4's two) run on 2 pairs at a time, and ρ with
//! the weighted sum follow at once. Per point the inputs are what candle's matrix products computed
//! for all points (`[N, C]`); the tests hold this pass to the training form.

use crate::cpu_kernel::{
    exp_nonpositive, par_rows, relu, row, transposed, vecmat2, MulAdd, RowBlock,
};

/// Points per parallel task.
const POINTS_PER_TASK: usize = 32;

/// Per-point inputs `[N, C]` (row-major) and the layer's weights (candle's `[out, in]`).
pub(crate) struct Eq9Inputs<'a> {
    /// θ's first layer at p_i with its bias, `W p_i + b`.
    pub theta_centre: &'a [f32],
    /// θ's first layer at p_j without its bias, `W p_j`.
    pub theta_neighbour: &'a [f32],
    /// ψ1(x_i) plus Δ's output bias.
    pub query: &'a [f32],
    /// ψ2(x_j).
    pub key: &'a [f32],
    /// ψ3(x_j) plus Δ's output bias.
    pub value: &'a [f32],
    /// Neighbour indices `[N, K]`, nearest first.
    pub knn: &'a [u32],
    /// K.
    pub neighbours: usize,
    /// θ's output layer (its bias is in `query` and `value`).
    pub theta_out: &'a [f32],
    /// ψ4's hidden layer and bias.
    pub psi4_hidden: &'a [f32],
    pub psi4_hidden_bias: &'a [f32],
    /// ψ4's output layer (no bias).
    pub psi4_out: &'a [f32],
    /// φ(φ_share) per neighbour rank `[K, C]`.
    pub rank_bias: &'a [f32],
}

/// The layer's weights in the kernel's layout.
struct Eq9Kernel<'a, const C: usize> {
    x: &'a Eq9Inputs<'a>,
    theta_out: Vec<[f32; C]>,
    psi4_hidden: Vec<[f32; C]>,
    psi4_hidden_bias: [f32; C],
    psi4_out: Vec<[f32; C]>,
}

/// `a - b` per channel.
#[inline(always)]
fn sub<const C: usize>(a: &[f32; C], b: &[f32; C]) -> [f32; C] {
    let mut d = *a;
    for (d, b) in d.iter_mut().zip(b) {
        *d -= b;
    }
    d
}

/// `a + b` per channel.
#[inline(always)]
fn add<const C: usize>(a: &[f32; C], b: &[f32; C]) -> [f32; C] {
    let mut s = *a;
    for (s, b) in s.iter_mut().zip(b) {
        *s += b;
    }
    s
}

impl<const C: usize> Eq9Kernel<'_, C> {
    /// Logit and value of pairs (i, rank k) and (i, rank k1).
    #[inline(always)]
    fn pairs<M: MulAdd>(&self, i: usize, k: usize, k1: usize) -> [([f32; C], [f32; C]); 2] {
        let x = self.x;
        let kn = x.neighbours;
        let (j0, j1) = (x.knn[i * kn + k] as usize, x.knn[i * kn + k1] as usize);
        let centre = row::<C>(x.theta_centre, i);
        let (mut h0, mut h1) = (
            sub(centre, row::<C>(x.theta_neighbour, j0)),
            sub(centre, row::<C>(x.theta_neighbour, j1)),
        );
        relu(&mut h0);
        relu(&mut h1);
        let zero = [0f32; C];
        // Δ without its output bias (in query and value).
        let (d0, d1) = vecmat2::<M, C>(&h0, &h1, &self.theta_out, &zero, &zero);
        let q = row::<C>(x.query, i);
        let (a0, a1) = (
            add(&sub(q, row::<C>(x.key, j0)), &d0),
            add(&sub(q, row::<C>(x.key, j1)), &d1),
        );
        let b = &self.psi4_hidden_bias;
        let (mut t0, mut t1) = vecmat2::<M, C>(&a0, &a1, &self.psi4_hidden, b, b);
        relu(&mut t0);
        relu(&mut t1);
        let (l0, l1) = vecmat2::<M, C>(
            &t0,
            &t1,
            &self.psi4_out,
            row::<C>(x.rank_bias, k),
            row::<C>(x.rank_bias, k1),
        );
        [
            (l0, add(row::<C>(x.value, j0), &d0)),
            (l1, add(row::<C>(x.value, j1), &d1)),
        ]
    }

    /// Point i's output: ρ over its pairs' logits, per channel, weighting their values.
    #[inline(always)]
    fn point<M: MulAdd>(
        &self,
        i: usize,
        logits: &mut [[f32; C]],
        values: &mut [[f32; C]],
    ) -> [f32; C] {
        let kn = self.x.neighbours;
        for k in (0..kn).step_by(2) {
            // An odd last rank is computed twice and stored once.
            let k1 = (k + 1).min(kn - 1);
            let [(l0, v0), (l1, v1)] = self.pairs::<M>(i, k, k1);
            (logits[k], values[k]) = (l0, v0);
            (logits[k1], values[k1]) = (l1, v1);
        }
        let mut max = [f32::NEG_INFINITY; C];
        for l in logits.iter() {
            for (m, l) in max.iter_mut().zip(l) {
                *m = m.max(*l);
            }
        }
        let (mut sum, mut acc) = ([0f32; C], [0f32; C]);
        for (l, v) in logits.iter().zip(values.iter()) {
            for c in 0..C {
                let e = exp_nonpositive(l[c] - max[c]);
                sum[c] += e;
                acc[c] = M::madd(e, v[c], acc[c]);
            }
        }
        for (a, s) in acc.iter_mut().zip(&sum) {
            *a /= s;
        }
        acc
    }
}

impl<const C: usize> RowBlock for Eq9Kernel<'_, C> {
    fn width(&self) -> usize {
        C
    }

    #[inline(always)]
    fn run<M: MulAdd>(&self, first: usize, out: &mut [f32]) {
        let kn = self.x.neighbours;
        let (mut logits, mut values) = (vec![[0f32; C]; kn], vec![[0f32; C]; kn]);
        for (r, o) in out.chunks_exact_mut(C).enumerate() {
            o.copy_from_slice(&self.point::<M>(first + r, &mut logits, &mut values));
        }
    }
}

/// Eq. 9 for every point, `[N, C]` row-major. `C` must be the layer's width.
pub(crate) fn eq9<const C: usize>(x: &Eq9Inputs) -> Vec<f32> {
    let kernel = Eq9Kernel::<C> {
        x,
        theta_out: transposed::<C>(x.theta_out, C),
        psi4_hidden: transposed::<C>(x.psi4_hidden, C),
        psi4_hidden_bias: x.psi4_hidden_bias.try_into().expect("C biases"),
        psi4_out: transposed::<C>(x.psi4_out, C),
    };
    par_rows(&kernel, x.query.len() / C, POINTS_PER_TASK)
}
