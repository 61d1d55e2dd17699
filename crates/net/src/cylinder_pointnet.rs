//! The grasp heads' per-radius cylinder PointNet (Sec. III-A, cylindrical grouping): two linear
//! layers on each cylinder point's gripper-frame coordinates and a max over the cylinder's points,
//!
//! `f[m, a] = max_s W2 relu(W1 x[m, a, s] + b1) + b2`,
//!
//! evaluated for every seed m and in-plane angle bin a. Composed of candle ops this is five passes
//! over `[M·A·S, G]` tensors (a k = 3 matrix product, which gemm handles poorly, the bias, the ReLU,
//! the second product and its bias, a max over a middle axis): about 40 ms of a 20k-point `predict`
//! for four radii (2026-12-21). Inference needs no graph, so when nothing tracks gradients on the
//! CPU in f32 the whole chain is one pass per cylinder with its hidden rows in registers; otherwise
//! (training, other devices) the composed ops run, which are also the reference of the tests.

use candle_core::{CpuStorage, CustomOp1, Layout, Module, Result, Shape, Tensor};
use candle_nn::Linear;

use crate::cpu_kernel::{par_rows, relu, transposed, vecmat2, with_width, MulAdd, RowBlock};
use crate::fused::{contiguous_f32, inference_path};

/// Cylinders per parallel task (a few hundred keeps both cores busy without a task per cylinder).
const CYLINDERS_PER_TASK: usize = 64;

/// `local`: coordinates `[M, A, S, 3]`; `first`: 3 → G, `second`: G → G. Returns `[M, A, G]`.
pub fn cylinder_pointnet_max(local: &Tensor, first: &Linear, second: &Linear) -> Result<Tensor> {
    let (b1, b2) = (
        first.bias().expect("group layers have biases"),
        second.bias().expect("group layers have biases"),
    );
    if !inference_path(local, &[first.weight(), second.weight(), b1, b2]) {
        return cylinder_pointnet_max_composed(local, first, second);
    }
    let host = |t: &Tensor| -> Result<Vec<f32>> { t.flatten_all()?.to_vec1() };
    let (w1, w2) = (host(first.weight())?, host(second.weight())?);
    let (b1, b2) = (host(b1)?, host(b2)?);
    with_width!(b1.len(), G => local
        .contiguous()?
        .apply_op1_no_bwd(&FusedPointNet::<G>::new(&w1, &b1, &w2, &b2)),
        cylinder_pointnet_max_composed(local, first, second))
}

/// The same with candle's ops (gradients, any device, any width): the reference.
pub fn cylinder_pointnet_max_composed(
    local: &Tensor,
    first: &Linear,
    second: &Linear,
) -> Result<Tensor> {
    second.forward(&first.forward(local)?.relu()?)?.max(2)
}

/// The parameters for width `G`, every inner loop over G contiguous output channels.
struct FusedPointNet<const G: usize> {
    /// W1's columns (x, y, z) and b1.
    w1: Vec<[f32; G]>,
    b1: [f32; G],
    /// W2 from [`transposed`].
    w2t: Vec<[f32; G]>,
    b2: [f32; G],
}

/// One task's cylinders: the op and its input `[rows, S, 3]`.
struct Cylinders<'a, const G: usize> {
    net: &'a FusedPointNet<G>,
    x: &'a [f32],
    samples: usize,
}

impl<const G: usize> FusedPointNet<G> {
    /// From candle's row-major `[out, in]` weights.
    fn new(w1: &[f32], b1: &[f32], w2: &[f32], b2: &[f32]) -> Self {
        Self {
            w1: transposed::<G>(w1, 3),
            b1: b1.try_into().expect("G biases"),
            w2t: transposed::<G>(w2, G),
            b2: b2.try_into().expect("G biases"),
        }
    }

    #[inline(always)]
    fn hidden<M: MulAdd>(&self, p: &[f32]) -> [f32; G] {
        let mut h = self.b1;
        for (&v, w) in p.iter().zip(&self.w1) {
            for (hj, w) in h.iter_mut().zip(w) {
                *hj = M::madd(*w, v, *hj);
            }
        }
        relu(&mut h);
        h
    }

    /// One cylinder: `x` its points `[S·3]`; returns its feature. Two points at a time; an odd
    /// last point is paired with itself (max is idempotent).
    #[inline(always)]
    fn cylinder<M: MulAdd>(&self, x: &[f32]) -> [f32; G] {
        let s = x.len() / 3;
        let zero = [0f32; G];
        let mut best = [f32::NEG_INFINITY; G];
        for pair in (0..s).step_by(2) {
            let h0 = self.hidden::<M>(&x[3 * pair..][..3]);
            let h1 = self.hidden::<M>(&x[3 * (pair + 1).min(s - 1)..][..3]);
            let (y0, y1) = vecmat2::<M, G>(&h0, &h1, &self.w2t, &zero, &zero);
            for ((m, a), b) in best.iter_mut().zip(&y0).zip(&y1) {
                *m = m.max(a.max(*b));
            }
        }
        // max_s(y_s) + b2 = max_s(y_s + b2): rounding is monotonic.
        for (m, b) in best.iter_mut().zip(&self.b2) {
            *m += b;
        }
        best
    }
}

impl<const G: usize> RowBlock for Cylinders<'_, G> {
    fn width(&self) -> usize {
        G
    }

    #[inline(always)]
    fn run<M: MulAdd>(&self, first: usize, out: &mut [f32]) {
        let per = self.samples * 3;
        for (r, o) in out.chunks_exact_mut(G).enumerate() {
            let x = &self.x[(first + r) * per..][..per];
            o.copy_from_slice(&self.net.cylinder::<M>(x));
        }
    }
}

impl<const G: usize> CustomOp1 for FusedPointNet<G> {
    fn name(&self) -> &'static str {
        "cylinder-pointnet-max"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = contiguous_f32(storage, layout, self.name())?;
        let (m, angles, s, three) = layout.shape().dims4()?;
        if three != 3 || s == 0 {
            candle_core::bail!(
                "cylinder pointnet: [M, A, S > 0, 3] coordinates, found {:?}",
                layout.shape()
            );
        }
        let rows = Cylinders {
            net: self,
            x,
            samples: s,
        };
        let out = par_rows(&rows, m * angles, CYLINDERS_PER_TASK);
        Ok((CpuStorage::F32(out), Shape::from((m, angles, G))))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device, Var};
    use candle_nn::{linear, VarBuilder, VarMap};

    fn layers(map: &VarMap, g: usize) -> (Linear, Linear) {
        let vb = VarBuilder::from_varmap(map, DType::F32, &Device::Cpu);
        (
            linear(3, g, vb.pp("a")).unwrap(),
            linear(g, g, vb.pp("b")).unwrap(),
        )
    }

    #[test]
    fn fused_pass_equals_the_composed_ops_and_training_keeps_gradients() {
        let map = VarMap::new();
        let (a, b) = layers(&map, 24);
        let local = Tensor::randn(0f32, 1.0, (70, 12, 5, 3), &Device::Cpu).unwrap();
        let reference = cylinder_pointnet_max_composed(&local, &a, &b).unwrap();
        // Parameters detached from the VarMap: nothing tracks gradients, the fused pass runs.
        let detach = |l: &Linear| Linear::new(l.weight().detach(), l.bias().map(|t| t.detach()));
        let fused = cylinder_pointnet_max(&local, &detach(&a), &detach(&b)).unwrap();
        assert_eq!(fused.dims(), &[70, 12, 24]);
        let err = crate::grad_check::max_abs_diff(&fused, &reference);
        assert!(err < 1e-5, "max error {err}");
        // With Vars (training) the composed ops run and every parameter learns.
        let x = Var::from_tensor(&local).unwrap();
        let y = cylinder_pointnet_max(x.as_tensor(), &a, &b).unwrap();
        assert_eq!(crate::grad_check::max_abs_diff(&y, &reference), 0.0);
        let grads = y.sqr().unwrap().mean_all().unwrap().backward().unwrap();
        crate::grad_check::assert_every_parameter_learns(&map, &grads, |_| false);
        assert!(grads.get(&x).is_some());
    }
}
