//! The shared-attention point-transformer layer (Sec. III-B, eq. 9):
//!
//! `f_i = Σ_{x_j ∈ X(i)} ρ(ψ4(ψ1(x_i) - ψ2(x_j) + Δ) + φ(φ_share)) ⊙ (ψ3(x_j) + Δ)`
//!
//! vector attention over each point's k nearest neighbours, Δ = θ(p_i - p_j) a learned positional
//! encoding, ρ the softmax over the neighbours, and a bias φ(φ_share) computed from a learnable vector
//! shared by a skip-connected encoder / decoder pair (the caller owns φ_share and passes it to both).

use candle_core::{Module, Result, Tensor};
use candle_nn::{linear, Linear, VarBuilder};

use crate::fused::softmax_weighted_sum;

/// Sizes of one attention layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct AttentionConfig {
    /// Feature channels C (in and out).
    pub channels: usize,
    /// Length of the shared vector φ_share.
    pub shared_dim: usize,
}

/// A two-layer perceptron with a ReLU between.
#[derive(Debug, Clone)]
struct Mlp2 {
    a: Linear,
    b: Linear,
}

impl Mlp2 {
    fn load(vb: VarBuilder, i: usize, h: usize, o: usize) -> Result<Self> {
        Ok(Self {
            a: linear(i, h, vb.pp("0"))?,
            b: linear(h, o, vb.pp("2"))?,
        })
    }
}

impl Module for Mlp2 {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.b.forward(&self.a.forward(x)?.relu()?)
    }
}

/// Eq. 9 as a module. Checkpoint names: `psi1`, `psi2`, `psi3`, `psi4.{0,2}`, `delta.{0,2}`, `phi`.
#[derive(Debug, Clone)]
pub struct SharedVectorAttention {
    psi1: Linear,
    psi2: Linear,
    psi3: Linear,
    psi4: Mlp2,
    delta: Mlp2,
    phi: Linear,
}

impl SharedVectorAttention {
    /// Creates the layer's parameters under `vb`.
    pub fn load(vb: VarBuilder, cfg: &AttentionConfig) -> Result<Self> {
        let c = cfg.channels;
        Ok(Self {
            psi1: linear(c, c, vb.pp("psi1"))?,
            psi2: linear(c, c, vb.pp("psi2"))?,
            psi3: linear(c, c, vb.pp("psi3"))?,
            psi4: Mlp2::load(vb.pp("psi4"), c, c, c)?,
            delta: Mlp2::load(vb.pp("delta"), 3, c, c)?,
            phi: linear(cfg.shared_dim, c, vb.pp("phi"))?,
        })
    }

    /// `x`: features `[N, C]`; `pos`: coordinates `[N, 3]`; `knn`: neighbour indices `[N, K]` (u32);
    /// `shared`: φ_share `[S]`. Returns `[N, C]`.
    pub fn forward(
        &self,
        x: &Tensor,
        pos: &Tensor,
        knn: &Tensor,
        shared: &Tensor,
    ) -> Result<Tensor> {
        let (n, k) = knn.dims2()?;
        let c = x.dim(1)?;
        let flat = knn.flatten_all()?;
        let gather = |t: &Tensor| -> Result<Tensor> {
            let w = t.dim(1)?;
            t.index_select(&flat, 0)?.reshape((n, k, w))
        };
        // Δ = θ(p_i - p_j): [N, K, C]
        let rel = pos.unsqueeze(1)?.broadcast_sub(&gather(pos)?)?;
        let delta = self.delta.forward(&rel)?;
        let q = self.psi1.forward(x)?.unsqueeze(1)?; // [N, 1, C]
        let kx = gather(&self.psi2.forward(x)?)?; // [N, K, C]
        let v = (gather(&self.psi3.forward(x)?)? + &delta)?;
        let bias = self
            .phi
            .forward(&shared.unsqueeze(0)?)?
            .reshape((1, 1, c))?;
        let logits = self
            .psi4
            .forward(&(q.broadcast_sub(&kx)? + &delta)?)?
            .broadcast_add(&bias)?;
        // ρ, the softmax over the neighbours, and the weighted sum, fused (`softmax_last_dim` would have
        // no gradient in candle 0.11; the composed `ops::softmax` is the reference in the tests).
        softmax_weighted_sum(&logits, &v)
    }
}

/// Indices of the `k` nearest neighbours (including the point itself) of every point, `[N, K]` u32.
pub fn knn_indices(points: &[[f32; 3]], k: usize, device: &candle_core::Device) -> Result<Tensor> {
    use kiddo::{ImmutableKdTree, SquaredEuclidean};
    let tree: ImmutableKdTree<f32, 3> = ImmutableKdTree::new_from_slice(points);
    let k = k.min(points.len()).max(1);
    let nz = std::num::NonZero::new(k).expect("k >= 1");
    let mut idx = Vec::with_capacity(points.len() * k);
    for p in points {
        let nn = tree.nearest_n::<SquaredEuclidean>(p, nz);
        idx.extend(nn.iter().map(|n| n.item as u32));
    }
    Tensor::from_vec(idx, (points.len(), k), device)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device, Var};
    use candle_nn::VarMap;

    #[test]
    fn every_parameter_and_the_shared_vector_get_gradients() {
        let dev = Device::Cpu;
        let map = VarMap::new();
        let vb = VarBuilder::from_varmap(&map, DType::F32, &dev);
        let cfg = AttentionConfig {
            channels: 8,
            shared_dim: 4,
        };
        let layer = SharedVectorAttention::load(vb.pp("enc0"), &cfg).unwrap();
        let pts: Vec<[f32; 3]> = (0..40)
            .map(|i| {
                let t = i as f32 * 0.37;
                [t.sin() * 0.1, t.cos() * 0.1, (0.3 * t).sin() * 0.05]
            })
            .collect();
        let knn = knn_indices(&pts, 6, &dev).unwrap();
        let pos = Tensor::from_vec(
            pts.iter().flatten().copied().collect::<Vec<_>>(),
            (40, 3),
            &dev,
        )
        .unwrap();
        let x = Tensor::randn(0f32, 1.0, (40, 8), &dev).unwrap();
        let shared = Var::randn(0f32, 1.0, 4, &dev).unwrap();
        let y = layer.forward(&x, &pos, &knn, shared.as_tensor()).unwrap();
        assert_eq!(y.dims(), &[40, 8]);
        let loss = y.sqr().unwrap().mean_all().unwrap();
        let grads = loss.backward().unwrap();
        crate::grad_check::assert_every_parameter_learns(&map, &grads, |_| false);
        let gs: Vec<f32> = grads.get(&shared).unwrap().to_vec1().unwrap();
        assert!(gs.iter().any(|x| *x != 0.0), "φ_share gets a gradient");
    }

    #[test]
    fn knn_includes_self_first() {
        let pts = [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.1, 0.0, 0.0]];
        let idx: Vec<Vec<u32>> = knn_indices(&pts, 2, &Device::Cpu)
            .unwrap()
            .to_vec2()
            .unwrap();
        assert_eq!(idx[0], vec![0, 2]);
        assert_eq!(idx[1][0], 1);
    }
}
