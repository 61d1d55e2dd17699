//! Asking the object reasoner other instructions about one frame's boxes: the answer-time rules
//! ([`crate::composition`], [`crate::nearest_name`], [`crate::exclusivity`]) ask it the parts or
//! neighbours of an instruction and combine the answers.

use candle_core::{Tensor, D};

use crate::branch::SemanticBranch;
use crate::text::TextEncoder;
use crate::Result;

/// A frame's boxes, ready to be asked about.
#[derive(Clone, Copy)]
pub struct Asking<'a> {
    pub branch: &'a SemanticBranch,
    pub text: &'a TextEncoder,
    /// Descriptors `[N_b, OBJECT_FEATURES]` and crop appearance `[N_b, 1280]`.
    pub objects: &'a Tensor,
    pub appearance: &'a Tensor,
}

impl Asking<'_> {
    /// Boxes in the frame.
    pub fn boxes(&self) -> Result<usize> {
        Ok(self.objects.dim(0)?)
    }

    /// The reasoner's answer to `instruction` over "none" and the boxes `[1 + N_b]`; None when the
    /// branch has no object reasoner.
    pub fn ask(&self, instruction: &str) -> Result<Option<Vec<f32>>> {
        let tokens = self.text.encode(&[instruction])?.tokens.squeeze(0)?;
        let Some(logits) = self
            .branch
            .reasoner_logits(&tokens, self.objects, self.appearance)?
        else {
            return Ok(None);
        };
        Ok(Some(
            candle_nn::ops::softmax(&logits, D::Minus1)?.to_vec1()?,
        ))
    }
}

/// `p` over "none" and the boxes `[1 + N_b]` with each box's probability multiplied by its
/// `weight`, the boxes' total kept and "none" as it was (`p` itself when every product vanishes).
pub fn reweighted(p: &[f32], weight: &[f32]) -> Vec<f32> {
    let boxes: f32 = p[1..].iter().sum();
    let weighted: Vec<f32> = p[1..].iter().zip(weight).map(|(q, w)| q * w).collect();
    let total: f32 = weighted.iter().sum();
    let mut out = vec![p[0]];
    if total > 0.0 {
        out.extend(weighted.iter().map(|w| w / total * boxes));
    } else {
        out.extend_from_slice(&p[1..]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reweighting_keeps_none_and_the_boxes_total() {
        let q = reweighted(&[0.2, 0.4, 0.4], &[3.0, 1.0]);
        assert_eq!(q[0], 0.2);
        assert!(
            (q[1] - 0.6).abs() < 1e-6 && (q[2] - 0.2).abs() < 1e-6,
            "{q:?}"
        );
        assert_eq!(
            reweighted(&[0.2, 0.4, 0.4], &[0.0, 0.0]),
            vec![0.2, 0.4, 0.4]
        );
    }
}
