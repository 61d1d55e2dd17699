//! Layer normalisation composed of basic tensor ops: `candle_nn::LayerNorm` silently yields no
//! gradient in candle 0.11 (upstream #2168), so the network uses this one.

use candle_core::{Module, Result, Tensor, D};
use candle_nn::{Init, VarBuilder};

/// ε added to the variance.
pub const LAYER_NORM_EPS: f64 = 1e-5;

/// `y = (x - mean) / sqrt(var + ε) · γ + β` over the last dimension. Checkpoint names: `weight`, `bias`.
#[derive(Debug, Clone)]
pub struct LayerNorm {
    weight: Tensor,
    bias: Tensor,
}

impl LayerNorm {
    /// Parameters for `dim` channels (γ = 1, β = 0 when new).
    pub fn load(vb: VarBuilder, dim: usize) -> Result<Self> {
        Ok(Self {
            weight: vb.get_with_hints(dim, "weight", Init::Const(1.0))?,
            bias: vb.get_with_hints(dim, "bias", Init::Const(0.0))?,
        })
    }
}

impl Module for LayerNorm {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let mean = x.mean_keepdim(D::Minus1)?;
        let centred = x.broadcast_sub(&mean)?;
        let var = centred.sqr()?.mean_keepdim(D::Minus1)?;
        let normed = centred.broadcast_div(&(var + LAYER_NORM_EPS)?.sqrt()?)?;
        normed
            .broadcast_mul(&self.weight)?
            .broadcast_add(&self.bias)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};
    use candle_nn::VarMap;

    #[test]
    fn normalises_and_every_parameter_gets_a_gradient() {
        let dev = Device::Cpu;
        let map = VarMap::new();
        let ln =
            LayerNorm::load(VarBuilder::from_varmap(&map, DType::F32, &dev).pp("ln"), 6).unwrap();
        let x = Tensor::randn(2f32, 3.0, (5, 6), &dev).unwrap();
        let y = ln.forward(&x).unwrap();
        let m: Vec<f32> = y.mean(1).unwrap().to_vec1().unwrap();
        assert!(m.iter().all(|v| v.abs() < 1e-5));
        let target = Tensor::randn(0f32, 1.0, (5, 6), &dev).unwrap();
        let grads = (y - target)
            .unwrap()
            .sqr()
            .unwrap()
            .mean_all()
            .unwrap()
            .backward()
            .unwrap();
        crate::grad_check::assert_every_parameter_learns(&map, &grads, |_| false);
    }
}
