//! `CrossAttn(Q, K, V)` of eq. 2-5: multi-head scaled dot-product attention of queries from one
//! modality over keys and values from another, with a residual connection and a layer norm (composed
//! of basic ops: candle 0.11's `LayerNorm` module gives no gradient) and a feed-forward block.

use candle_core::{Module, Result, Tensor, D};
use candle_nn::{linear, Linear, VarBuilder};
use mmgrasp_net::norm::LayerNorm;

/// Multi-head cross-attention. Checkpoint names: `q`, `k`, `v`, `out`, `norm1`, `ff.{0,2}`, `norm2`.
#[derive(Debug, Clone)]
pub struct CrossAttention {
    q: Linear,
    k: Linear,
    v: Linear,
    out: Linear,
    norm1: LayerNorm,
    ff_a: Linear,
    ff_b: Linear,
    norm2: LayerNorm,
    heads: usize,
}

impl CrossAttention {
    /// `dim` channels in and out, `heads` heads (`dim` a multiple of `heads`).
    pub fn load(vb: VarBuilder, dim: usize, heads: usize) -> Result<Self> {
        if heads == 0 || dim % heads != 0 {
            candle_core::bail!("cross-attention: {dim} channels do not split into {heads} heads");
        }
        Ok(Self {
            q: linear(dim, dim, vb.pp("q"))?,
            k: linear(dim, dim, vb.pp("k"))?,
            v: linear(dim, dim, vb.pp("v"))?,
            out: linear(dim, dim, vb.pp("out"))?,
            norm1: LayerNorm::load(vb.pp("norm1"), dim)?,
            ff_a: linear(dim, 2 * dim, vb.pp("ff.0"))?,
            ff_b: linear(2 * dim, dim, vb.pp("ff.2"))?,
            norm2: LayerNorm::load(vb.pp("norm2"), dim)?,
            heads,
        })
    }

    /// `queries` `[Nq, D]`, `keys` and `values` `[Nk, D]` → `[Nq, D]`.
    pub fn forward(&self, queries: &Tensor, keys: &Tensor, values: &Tensor) -> Result<Tensor> {
        self.forward_with(queries, keys, values, None)
    }

    /// [`Self::forward`] with pairwise terms between each query and key ([`PairTerms`]), as
    /// relation-aware attention has them (Shaw et al. 2018): a bias on the attention logits and a
    /// vector added to the key's value for that query alone.
    pub fn forward_with(
        &self,
        queries: &Tensor,
        keys: &Tensor,
        values: &Tensor,
        pairs: Option<&PairTerms>,
    ) -> Result<Tensor> {
        let (nq, d) = queries.dims2()?;
        let nk = keys.dim(0)?;
        let h = self.heads;
        let split = |t: Tensor, n: usize| t.reshape((n, h, d / h))?.transpose(0, 1)?.contiguous();
        let q = split(self.q.forward(queries)?, nq)?; // [H, Nq, D/H]
        let k = split(self.k.forward(keys)?, nk)?;
        let v = split(self.v.forward(values)?, nk)?;
        let mut scores = (q.matmul(&k.t()?)? / ((d / h) as f64).sqrt())?; // [H, Nq, Nk]
        if let Some(p) = pairs {
            scores = (scores + &p.bias)?;
        }
        // `ops::softmax` (composed) has a gradient; `softmax_last_dim` does not in candle 0.11.
        let weights = candle_nn::ops::softmax(&scores, D::Minus1)?;
        let mut attn = weights.matmul(&v)?; // [H, Nq, D/H]
        if let Some(p) = pairs {
            // Σ_k a_qk · e_qk: [H, Nq, Nk, 1] x [H, Nq, Nk, D/H] summed over the keys.
            attn = (attn + weights.unsqueeze(3)?.broadcast_mul(&p.values)?.sum(2)?)?;
        }
        let merged = attn.transpose(0, 1)?.contiguous()?.reshape((nq, d))?;
        let x = self
            .norm1
            .forward(&(queries + self.out.forward(&merged)?)?)?;
        let ff = self.ff_b.forward(&self.ff_a.forward(&x)?.relu()?)?;
        self.norm2.forward(&(x + ff)?)
    }
}

/// Pairwise terms of [`CrossAttention::forward_with`].
#[derive(Debug, Clone)]
pub struct PairTerms {
    /// Added to the attention logits, `[H, Nq, Nk]`.
    pub bias: Tensor,
    /// Added to each key's value for each query, `[H, Nq, Nk, D/H]`.
    pub values: Tensor,
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};
    use candle_nn::VarMap;

    #[test]
    fn shapes_gradients_and_dependence_on_the_keys() {
        let dev = Device::Cpu;
        let map = VarMap::new();
        let attn =
            CrossAttention::load(VarBuilder::from_varmap(&map, DType::F32, &dev), 8, 2).unwrap();
        let q = Tensor::randn(0f32, 1.0, (3, 8), &dev).unwrap();
        let kv = Tensor::randn(0f32, 1.0, (5, 8), &dev).unwrap();
        let y = attn.forward(&q, &kv, &kv).unwrap();
        assert_eq!(y.dims(), &[3, 8]);
        let grads = y.sqr().unwrap().sum_all().unwrap().backward().unwrap();
        mmgrasp_net::grad_check::assert_every_parameter_learns(&map, &grads, |_| false);
        let other = (kv.clone() * 2.0).unwrap();
        let diff =
            mmgrasp_net::grad_check::max_abs_diff(&attn.forward(&q, &other, &other).unwrap(), &y);
        assert!(diff > 1e-3, "the output depends on the keys");
        assert!(
            CrossAttention::load(VarBuilder::from_varmap(&map, DType::F32, &dev), 6, 4).is_err()
        );
    }
}
