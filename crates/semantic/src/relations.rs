//! Where each object stands relative to each other, as pairwise terms of the object reasoner's
//! self-attention (relation-aware attention, Shaw et al. 2018).
//!
//! Why: "the cup left of the red box" is true of a cup by where the box stands *from the cup*. With
//! plain attention a cup's token can gather the box's absolute place and must learn to subtract
//! its own; spatial instructions grounded 38-54 % against 70-87 % for colours (test scenes,
//! 2026-12-20) although the descriptors hold every centroid. Here each object-to-object pair gets
//! its offset (`c_j − c_i` in the reference frame) as a bias on the attention logit and as a vector
//! added to the value the pair passes, so "the anchor is to my right" arrives in the cup's token.
//! Pairs with a word or "none" token get nothing.
//!
//! Measured 2026-12-22 (one seed; `ReasonerConfig::relations`, off by default): spatial
//! instructions on held-out phrasings 33-50 → 36-59 % by split, all test 69.1 → 71.2 %, within
//! the spread two seeds of the plain reasoner give (66.1-72.0 %), at 3-4x the training time.

use candle_core::{Module, Result, Tensor};
use candle_nn::{Linear, VarBuilder};

use crate::branch::Mlp;
use crate::cross_attention::PairTerms;
use crate::objects::CENTROID_COLUMN;

/// Features of a pair: the offset `c_j − c_i` (x, y, z; reference frame, dm), its horizontal
/// length (dm), and 1 (a pair of objects: the others are all zeros).
pub const RELATION_FEATURES: usize = 5;
/// Standard deviation of the initial weights that map a pair to its logit bias and value.
pub const INITIAL_STDEV: f64 = 0.01;

/// The pair features of a joint sequence `[L, L, RELATION_FEATURES]`, L = `before` + N: `before`
/// tokens that are not objects, then the N objects of `descriptors` `[N, OBJECT_FEATURES]`.
pub fn pair_features(descriptors: &Tensor, before: usize) -> Result<Tensor> {
    let n = descriptors.dim(0)?;
    let c = descriptors.narrow(1, CENTROID_COLUMN, 3)?; // [N, 3]
    let offset = c.unsqueeze(0)?.broadcast_sub(&c.unsqueeze(1)?)?; // [i, j, 3] = c_j − c_i
    let horizontal = offset.narrow(2, 0, 2)?.sqr()?.sum_keepdim(2)?.sqrt()?;
    let one = Tensor::ones((n, n, 1), descriptors.dtype(), descriptors.device())?;
    Tensor::cat(&[offset, horizontal, one], 2)?
        .pad_with_zeros(0, before, 0)?
        .pad_with_zeros(1, before, 0)
}

/// One attention layer's pair terms. Checkpoint names: `bias`, `value.{0,2}`.
pub struct PairRelations {
    bias: Linear,
    value: Mlp,
    heads: usize,
}

impl PairRelations {
    /// `dim` channels split into `heads` heads.
    pub fn load(vb: VarBuilder, dim: usize, heads: usize) -> Result<Self> {
        // Small at first, so that attention starts as it is without relations: with the default
        // initialisation, offsets of several dm gave logit biases of ±5 that drew every object's
        // attention to the other objects and away from the words, and the reasoner learned
        // nothing (validation 25-27 % after two epochs, against 80 %).
        let small = candle_nn::Init::Randn {
            mean: 0.0,
            stdev: INITIAL_STDEV,
        };
        let value = vb.pp("value");
        Ok(Self {
            // No bias: pairs without an object get no logit bias.
            bias: Linear::new(
                vb.pp("bias")
                    .get_with_hints((heads, RELATION_FEATURES), "weight", small)?,
                None,
            ),
            value: Mlp(
                candle_nn::linear(RELATION_FEATURES, dim, value.pp("0"))?,
                Linear::new(
                    value.pp("2").get_with_hints((dim, dim), "weight", small)?,
                    Some(
                        value
                            .pp("2")
                            .get_with_hints(dim, "bias", candle_nn::Init::Const(0.0))?,
                    ),
                ),
            ),
            heads,
        })
    }

    /// The terms for pair features `[L, L, RELATION_FEATURES]` ([`pair_features`]).
    pub fn terms(&self, pairs: &Tensor) -> Result<PairTerms> {
        let (l, _, _) = pairs.dims3()?;
        let is_pair = pairs.narrow(2, RELATION_FEATURES - 1, 1)?; // [L, L, 1]
        let value = self.value.forward(pairs)?.broadcast_mul(&is_pair)?; // [L, L, D]
        let d = value.dim(2)?;
        Ok(PairTerms {
            bias: self.bias.forward(pairs)?.permute((2, 0, 1))?.contiguous()?,
            values: value
                .reshape((l, l, self.heads, d / self.heads))?
                .permute((2, 0, 1, 3))?
                .contiguous()?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::OBJECT_FEATURES;
    use candle_core::{DType, Device};

    #[test]
    fn pairs_hold_the_offset_between_objects_and_nothing_elsewhere() {
        let dev = Device::Cpu;
        let mut rows = vec![0f32; 2 * OBJECT_FEATURES];
        rows[CENTROID_COLUMN..CENTROID_COLUMN + 3].copy_from_slice(&[1.0, 2.0, 0.0]);
        rows[OBJECT_FEATURES + CENTROID_COLUMN..OBJECT_FEATURES + CENTROID_COLUMN + 3]
            .copy_from_slice(&[4.0, -2.0, 0.5]);
        let d = Tensor::from_vec(rows, (2, OBJECT_FEATURES), &dev).unwrap();
        let p = pair_features(&d, 3).unwrap();
        assert_eq!(p.dims(), &[5, 5, RELATION_FEATURES]);
        let at = |i: usize, j: usize| p.get(i).unwrap().get(j).unwrap().to_vec1::<f32>().unwrap();
        // Object 1 seen from object 0 (tokens 3 and 4): 3 dm ahead, 4 dm to the right.
        assert_eq!(at(3, 4), vec![3.0, -4.0, 0.5, 5.0, 1.0]);
        assert_eq!(at(4, 3), vec![-3.0, 4.0, -0.5, 5.0, 1.0]);
        assert_eq!(at(3, 3), vec![0.0, 0.0, 0.0, 0.0, 1.0]);
        assert_eq!(
            at(0, 4),
            vec![0.0; RELATION_FEATURES],
            "a word and an object"
        );
        assert_eq!(at(4, 2), vec![0.0; RELATION_FEATURES]);
        // Terms vanish where there is no pair of objects.
        let map = candle_nn::VarMap::new();
        let r = PairRelations::load(
            candle_nn::VarBuilder::from_varmap(&map, DType::F32, &dev),
            8,
            2,
        )
        .unwrap();
        let t = r.terms(&p).unwrap();
        assert_eq!(t.bias.dims(), &[2, 5, 5]);
        assert_eq!(t.values.dims(), &[2, 5, 5, 4]);
        let v = t.values.abs().unwrap();
        let zero = v
            .narrow(1, 0, 3)
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        assert_eq!(zero, 0.0);
        let some = v
            .narrow(1, 3, 2)
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        assert!(some > 0.0);
    }
}
