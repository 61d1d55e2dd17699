//! The shared-attention point-transformer layer (Sec. III-B, eq. 9):
//!
//! `f_i = Σ_{x_j ∈ X(i)} ρ(ψ4(ψ1(x_i) - ψ2(x_j) + Δ) + φ(φ_share)) ⊙ (ψ3(x_j) + Δ)`
//!
//! vector attention over each point's k nearest neighbours, Δ = θ(p_i - p_j) a learned positional
//! encoding, ρ the softmax over the neighbours, and a bias φ(φ_share) computed from a learnable vector
//! shared by a skip-connected encoder / decoder pair (the caller owns φ_share and passes it to both).

use candle_core::{Module, Result, Tensor};
use candle_nn::{linear, linear_no_bias, Linear, VarBuilder};

use crate::attention_inference::{eq9, Eq9Inputs};
use crate::cpu_kernel::with_width;
use crate::fused::{
    bias_relu, inference_path, neighbour_diff_add, neighbour_diff_relu, neighbour_gather_add,
    softmax_weighted_sum,
};

/// Sizes of one attention layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct AttentionConfig {
    /// Feature channels C (in and out).
    pub channels: usize,
    /// Neighbours per point K (the bias φ(φ_share) has one row per neighbour rank).
    pub neighbours: usize,
    /// Length of the shared vector φ_share; 0: no φ and no bias (the "no shared attention" ablation).
    pub shared_dim: usize,
}

/// Eq. 9 as a module. Checkpoint names: `psi1`, `psi2`, `psi3`, `psi4.{0,2}`, `delta.{0,2}`, `phi`.
///
/// The bias φ(φ_share) lives inside ρ, a softmax over the neighbours; a bias that is the same for every
/// neighbour (one value per channel) cancels there and would learn nothing, so φ maps φ_share to one
/// bias per (neighbour rank, channel), `[K, C]`, neighbours ordered nearest first: a prior over where
/// in the neighbourhood to look, shared by the two layers of a skip-connected pair. For the same
/// reason ψ4's last layer has no bias.
#[derive(Debug, Clone)]
pub struct SharedVectorAttention {
    psi1: Linear,
    psi2: Linear,
    psi3: Linear,
    psi4_hidden: Linear,
    psi4_out: Linear,
    delta_hidden: Linear,
    delta_out: Linear,
    phi: Option<Linear>,
    neighbours: usize,
    channels: usize,
}

impl SharedVectorAttention {
    /// Creates the layer's parameters under `vb`.
    pub fn load(vb: VarBuilder, cfg: &AttentionConfig) -> Result<Self> {
        let c = cfg.channels;
        let phi = if cfg.shared_dim > 0 {
            Some(linear(cfg.shared_dim, cfg.neighbours * c, vb.pp("phi"))?)
        } else {
            None
        };
        Ok(Self {
            psi1: linear(c, c, vb.pp("psi1"))?,
            psi2: linear(c, c, vb.pp("psi2"))?,
            psi3: linear(c, c, vb.pp("psi3"))?,
            psi4_hidden: linear(c, c, vb.pp("psi4.0"))?,
            psi4_out: linear_no_bias(c, c, vb.pp("psi4.2"))?,
            delta_hidden: linear(3, c, vb.pp("delta.0"))?,
            delta_out: linear(c, c, vb.pp("delta.2"))?,
            phi,
            neighbours: cfg.neighbours,
            channels: c,
        })
    }

    /// The softmax bias φ(φ_share) for the first `k` neighbour ranks, `[k, C]` (zeros without φ).
    fn bias(&self, shared: Option<&Tensor>, k: usize, like: &Tensor) -> Result<Tensor> {
        match (&self.phi, shared) {
            (Some(phi), Some(s)) => {
                if k > self.neighbours {
                    candle_core::bail!(
                        "attention: {k} neighbours per point, the layer has biases for {}",
                        self.neighbours
                    );
                }
                phi.forward(&s.unsqueeze(0)?)?
                    .reshape((self.neighbours, self.channels))?
                    .narrow(0, 0, k)
            }
            (Some(_), None) => candle_core::bail!("attention: the layer needs its φ_share"),
            (None, _) => Tensor::zeros((k, self.channels), like.dtype(), like.device()),
        }
    }

    /// `x`: features `[N, C]`; `pos`: coordinates `[N, 3]`; `knn`: neighbour indices `[N, K]` (u32,
    /// nearest first); `shared`: φ_share `[S]` (None for a layer without φ). Returns `[N, C]`.
    pub fn forward(
        &self,
        x: &Tensor,
        pos: &Tensor,
        knn: &Tensor,
        shared: Option<&Tensor>,
    ) -> Result<Tensor> {
        if let Some(y) = self.forward_untracked(x, pos, knn, shared)? {
            return Ok(y);
        }
        let k = knn.dim(1)?;
        // Δ = θ(p_i − p_j), θ's first layer applied per point: W p_i + b − W p_j. Pairs: [N·K, C].
        let w1p = pos.matmul(&self.delta_hidden.weight().t()?)?;
        let hidden = neighbour_diff_relu(&self.delta_hidden.forward(pos)?, &w1p, knn)?;
        // Δ without its output bias; the bias is added to ψ1(x_i) and ψ3(x_j) per point instead.
        let delta = hidden.matmul(&self.delta_out.weight().t()?)?;
        let delta_bias = self.delta_out.bias().expect("delta.2 has a bias");
        let q = self.psi1.forward(x)?.broadcast_add(delta_bias)?;
        let a = neighbour_diff_add(&q, &self.psi2.forward(x)?, knn, &delta)?;
        let w4a = self.psi4_hidden.weight().t()?;
        let b4a = self.psi4_hidden.bias().expect("psi4.0 has a bias");
        let logits = bias_relu(&a.matmul(&w4a)?, b4a)?.matmul(&self.psi4_out.weight().t()?)?;
        let v = self.psi3.forward(x)?.broadcast_add(delta_bias)?;
        let values = neighbour_gather_add(&v, knn, &delta)?;
        // ρ over the neighbours with the φ(φ_share) bias, and the weighted sum, fused (candle 0.11's
        // `softmax_last_dim` would have no gradient; the composed `ops::softmax` is the test reference).
        softmax_weighted_sum(&logits, &values, &self.bias(shared, k, x)?)
    }
}

impl SharedVectorAttention {
    /// Every tensor the layer reads, for the "does anything need a gradient" test.
    fn parameters(&self) -> Vec<&Tensor> {
        let mut p = Vec::new();
        for l in [
            &self.psi1,
            &self.psi2,
            &self.psi3,
            &self.psi4_hidden,
            &self.psi4_out,
            &self.delta_hidden,
            &self.delta_out,
        ]
        .into_iter()
        .chain(&self.phi)
        {
            p.push(l.weight());
            p.extend(l.bias());
        }
        p
    }

    /// Eq. 9 by [`crate::attention_inference`] when nothing needs a gradient, on the CPU in f32 at
    /// a compiled width; `None` otherwise (then the training form runs).
    fn forward_untracked(
        &self,
        x: &Tensor,
        pos: &Tensor,
        knn: &Tensor,
        shared: Option<&Tensor>,
    ) -> Result<Option<Tensor>> {
        let mut others: Vec<&Tensor> = [pos, knn].into_iter().chain(shared).collect();
        others.extend(self.parameters());
        let c = self.channels;
        let compiled = with_width!(c, C => C == c, false);
        if !(compiled && inference_path(x, &others)) {
            return Ok(None);
        }
        let (n, k) = knn.dims2()?;
        let host = |t: &Tensor| -> Result<Vec<f32>> { t.contiguous()?.flatten_all()?.to_vec1() };
        let delta_bias = self.delta_out.bias().expect("delta.2 has a bias");
        let query = host(&self.psi1.forward(x)?.broadcast_add(delta_bias)?)?;
        let key = host(&self.psi2.forward(x)?)?;
        let value = host(&self.psi3.forward(x)?.broadcast_add(delta_bias)?)?;
        let theta_centre = host(&self.delta_hidden.forward(pos)?)?;
        let theta_neighbour = host(&pos.matmul(&self.delta_hidden.weight().t()?)?)?;
        let knn_host: Vec<u32> = knn.flatten_all()?.to_vec1()?;
        if let Some(j) = knn_host.iter().find(|&&j| j as usize >= n) {
            candle_core::bail!("attention: neighbour index {j} of {n} points");
        }
        let (theta_out, psi4_hidden, psi4_out) = (
            host(self.delta_out.weight())?,
            host(self.psi4_hidden.weight())?,
            host(self.psi4_out.weight())?,
        );
        let psi4_hidden_bias = host(self.psi4_hidden.bias().expect("psi4.0 has a bias"))?;
        let rank_bias = host(&self.bias(shared, k, x)?)?;
        let inputs = Eq9Inputs {
            theta_centre: &theta_centre,
            theta_neighbour: &theta_neighbour,
            query: &query,
            key: &key,
            value: &value,
            knn: &knn_host,
            neighbours: k,
            theta_out: &theta_out,
            psi4_hidden: &psi4_hidden,
            psi4_hidden_bias: &psi4_hidden_bias,
            psi4_out: &psi4_out,
            rank_bias: &rank_bias,
        };
        let out = with_width!(c, C => eq9::<C>(&inputs), unreachable!("checked above"));
        Ok(Some(Tensor::from_vec(out, (n, c), x.device())?))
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

    struct Fixture {
        map: VarMap,
        layer: SharedVectorAttention,
        x: Tensor,
        pos: Tensor,
        knn: Tensor,
        shared: Var,
    }

    fn fixture(neighbours: usize, k: usize) -> Fixture {
        fixture_of_width(neighbours, k, 8)
    }

    fn fixture_of_width(neighbours: usize, k: usize, channels: usize) -> Fixture {
        let dev = Device::Cpu;
        let map = VarMap::new();
        let vb = VarBuilder::from_varmap(&map, DType::F32, &dev);
        let cfg = AttentionConfig {
            channels,
            neighbours,
            shared_dim: 4,
        };
        let layer = SharedVectorAttention::load(vb.pp("enc0"), &cfg).unwrap();
        let pts: Vec<[f32; 3]> = (0..40)
            .map(|i| {
                let t = i as f32 * 0.37;
                [t.sin() * 0.1, t.cos() * 0.1, (0.3 * t).sin() * 0.05]
            })
            .collect();
        let knn = knn_indices(&pts, k, &dev).unwrap();
        let pos = Tensor::from_vec(
            pts.iter().flatten().copied().collect::<Vec<_>>(),
            (40, 3),
            &dev,
        )
        .unwrap();
        Fixture {
            map,
            layer,
            x: Tensor::randn(0f32, 1.0, (40, channels), &dev).unwrap(),
            pos,
            knn,
            shared: Var::randn(0f32, 1.0, 4, &dev).unwrap(),
        }
    }

    /// Eq. 9 evaluated literally with candle's gathers and `ops::softmax`, from the layer's parameters.
    fn literal_eq9(f: &Fixture) -> Tensor {
        let l = &f.layer;
        let (n, k) = f.knn.dims2().unwrap();
        let flat = f.knn.flatten_all().unwrap();
        let gather = |t: &Tensor| {
            let w = t.dim(1).unwrap();
            t.index_select(&flat, 0)
                .unwrap()
                .reshape((n, k, w))
                .unwrap()
        };
        let mlp = |a: &Linear, b: &Linear, t: &Tensor| {
            b.forward(&a.forward(t).unwrap().relu().unwrap()).unwrap()
        };
        let rel = f
            .pos
            .unsqueeze(1)
            .unwrap()
            .broadcast_sub(&gather(&f.pos))
            .unwrap();
        let delta = mlp(&l.delta_hidden, &l.delta_out, &rel);
        let q = l.psi1.forward(&f.x).unwrap().unsqueeze(1).unwrap();
        let a = (q
            .broadcast_sub(&gather(&l.psi2.forward(&f.x).unwrap()))
            .unwrap()
            + &delta)
            .unwrap();
        let bias = l.bias(Some(f.shared.as_tensor()), k, &f.x).unwrap();
        let logits = mlp(&l.psi4_hidden, &l.psi4_out, &a)
            .broadcast_add(&bias)
            .unwrap();
        let v = (gather(&l.psi3.forward(&f.x).unwrap()) + delta).unwrap();
        (candle_nn::ops::softmax(&logits, 1).unwrap() * v)
            .unwrap()
            .sum(1)
            .unwrap()
    }

    #[test]
    fn fused_layer_equals_eq9_evaluated_literally() {
        let f = fixture(6, 6);
        let y = f
            .layer
            .forward(&f.x, &f.pos, &f.knn, Some(f.shared.as_tensor()))
            .unwrap();
        let err = crate::grad_check::max_abs_diff(&y, &literal_eq9(&f));
        assert!(err < 1e-5, "max error {err}");
    }

    #[test]
    fn inference_pass_equals_eq9_evaluated_literally() {
        // Widths in one and in two output blocks, an even and an odd neighbourhood.
        for (channels, k) in [(8, 6), (8, 5), (64, 6)] {
            let f = fixture_of_width(6, k, channels);
            // The same parameters, detached (as a loaded checkpoint): nothing tracks gradients.
            let detached: std::collections::HashMap<String, Tensor> = f
                .map
                .data()
                .lock()
                .unwrap()
                .iter()
                .map(|(name, v)| (name.clone(), v.as_tensor().detach()))
                .collect();
            let cfg = AttentionConfig {
                channels,
                neighbours: 6,
                shared_dim: 4,
            };
            let vb = VarBuilder::from_tensors(detached, DType::F32, &Device::Cpu);
            let loaded = SharedVectorAttention::load(vb.pp("enc0"), &cfg).unwrap();
            let shared = f.shared.as_tensor().detach();
            let y = loaded
                .forward_untracked(&f.x, &f.pos, &f.knn, Some(&shared))
                .unwrap()
                .expect("the inference pass runs");
            let err = crate::grad_check::max_abs_diff(&y, &literal_eq9(&f));
            assert!(err < 1e-5, "C {channels}, K {k}: max error {err}");
            // With a Var anywhere the training form runs instead.
            let tracked =
                f.layer
                    .forward_untracked(&f.x, &f.pos, &f.knn, Some(f.shared.as_tensor()));
            assert!(tracked.unwrap().is_none());
        }
    }

    #[test]
    fn every_parameter_and_the_shared_vector_get_gradients() {
        let f = fixture(6, 6);
        let y = f
            .layer
            .forward(&f.x, &f.pos, &f.knn, Some(f.shared.as_tensor()))
            .unwrap();
        assert_eq!(y.dims(), &[40, 8]);
        let loss = y.sqr().unwrap().mean_all().unwrap();
        let grads = loss.backward().unwrap();
        crate::grad_check::assert_every_parameter_learns(&f.map, &grads, |_| false);
        let gs: Vec<f32> = grads.get(&f.shared).unwrap().to_vec1().unwrap();
        assert!(
            gs.iter().any(|x| x.abs() > 1e-4),
            "φ_share gets a gradient: {gs:?}"
        );
    }

    #[test]
    fn the_shared_vector_changes_the_output() {
        // A per-channel bias would cancel inside the softmax over the neighbours; per rank it must not.
        let f = fixture(6, 6);
        let run = |s: &Tensor| f.layer.forward(&f.x, &f.pos, &f.knn, Some(s)).unwrap();
        let moved = (f.shared.as_tensor() + 1.0).unwrap();
        let diff = crate::grad_check::max_abs_diff(&run(f.shared.as_tensor()), &run(&moved));
        assert!(diff > 1e-3);
    }

    #[test]
    fn fewer_neighbours_than_ranks_use_the_nearest_ranks_and_more_are_an_error() {
        let f = fixture(6, 4);
        let y = f
            .layer
            .forward(&f.x, &f.pos, &f.knn, Some(f.shared.as_tensor()))
            .unwrap();
        assert_eq!(y.dims(), &[40, 8]);
        let g = fixture(3, 4);
        let e = g
            .layer
            .forward(&g.x, &g.pos, &g.knn, Some(g.shared.as_tensor()))
            .unwrap_err();
        assert!(e.to_string().contains("4 neighbours"), "{e}");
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
