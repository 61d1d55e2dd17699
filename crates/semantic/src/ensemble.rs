//! Several object reasoners trained alike from different seeds, answering together: their
//! probabilities over "none" and the boxes averaged. The training seed alone moves a reasoner's
//! test grounding by 5 points (docs/semantic-branch.md, fourteenth session); three seeds averaged
//! scored above each of them, and refuse absent objects more often at the same answerable refusals.

use candle_core::{Result, Tensor, D};
use candle_nn::VarBuilder;

use crate::reasoner::{ObjectReasoner, ReasonerConfig, ReasonerInput};

/// Where member `i` of an ensemble lives under the ensemble's `VarBuilder` prefix: member 0 at the
/// prefix itself (so a one-member ensemble reads as the single reasoner always did), member
/// i ≥ 1 beside it as `<prefix>_<i>` (e.g. `grounding.reasoner_1.*`).
pub fn member_path(prefix: &str, i: usize) -> String {
    if i == 0 {
        prefix.to_owned()
    } else {
        format!("{prefix}_{i}")
    }
}

/// `members` reasoners of one configuration.
pub struct ReasonerEnsemble {
    members: Vec<ObjectReasoner>,
}

impl ReasonerEnsemble {
    /// Creates the members' parameters: member i under `root.pp(member_path(prefix, i))`.
    pub fn load(
        root: VarBuilder,
        prefix: &str,
        cfg: &ReasonerConfig,
        members: usize,
    ) -> Result<Self> {
        if members == 0 {
            candle_core::bail!("a reasoner ensemble needs at least one member");
        }
        Ok(Self {
            members: (0..members)
                .map(|i| ObjectReasoner::load(root.pp(member_path(prefix, i)), cfg))
                .collect::<Result<_>>()?,
        })
    }

    /// Reasoners trained apart (each with its own parameters), as one ensemble.
    pub fn from_members(members: Vec<ObjectReasoner>) -> Result<Self> {
        if members.is_empty() {
            candle_core::bail!("a reasoner ensemble needs at least one member");
        }
        Ok(Self { members })
    }

    /// The members, in order.
    pub fn members(&self) -> &[ObjectReasoner] {
        &self.members
    }

    /// Logits over "none" and the boxes `[1 + N_b]`: one member's own, or the log of the members'
    /// mean probabilities (so that a softmax of them is that mean).
    pub fn forward(&self, x: &ReasonerInput) -> Result<Tensor> {
        if let [one] = self.members.as_slice() {
            return one.forward(x);
        }
        let mut sum: Option<Tensor> = None;
        for m in &self.members {
            let p = candle_nn::ops::softmax(&m.forward(x)?, D::Minus1)?;
            sum = Some(match sum {
                None => p,
                Some(s) => (s + p)?,
            });
        }
        let mean = (sum.expect("at least one member") / self.members.len() as f64)?;
        mean.log()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};
    use candle_nn::VarMap;

    #[test]
    fn the_ensemble_averages_its_members_probabilities() {
        let dev = Device::Cpu;
        let cfg = ReasonerConfig::default();
        let map = VarMap::new();
        let vb = mmgrasp_net::seeded::seeded_var_builder(&map, 3, &dev);
        let ens = ReasonerEnsemble::load(vb, "r", &cfg, 3).unwrap();
        let names: Vec<String> = map.data().lock().unwrap().keys().cloned().collect();
        for p in ["r.", "r_1.", "r_2."] {
            assert!(names.iter().any(|n| n.starts_with(p)), "{p} in {names:?}");
        }
        let r = |s: (usize, usize)| Tensor::randn(0f32, 1.0, s, &dev).unwrap();
        let (text, objects, appearance) = (
            r((5, crate::text::TEXT_CHANNELS)),
            r((4, crate::objects::OBJECT_FEATURES)),
            r((4, crate::image_encoder::HEAD_CHANNELS)),
        );
        let x = ReasonerInput {
            text: &text,
            objects: &objects,
            appearance: &appearance,
        };
        let got: Vec<f32> = candle_nn::ops::softmax(&ens.forward(&x).unwrap(), D::Minus1)
            .unwrap()
            .to_vec1()
            .unwrap();
        let each: Vec<Vec<f32>> = ens
            .members()
            .iter()
            .map(|m| {
                candle_nn::ops::softmax(&m.forward(&x).unwrap(), D::Minus1)
                    .unwrap()
                    .to_vec1()
                    .unwrap()
            })
            .collect();
        assert_ne!(each[0], each[1], "members start from different weights");
        for (j, g) in got.iter().enumerate() {
            let mean = each.iter().map(|p| p[j]).sum::<f32>() / 3.0;
            assert!((g - mean).abs() < 1e-5, "row {j}: {g} against {mean}");
        }
        let one = ReasonerEnsemble::load(
            VarBuilder::from_varmap(&VarMap::new(), DType::F32, &dev),
            "r",
            &cfg,
            1,
        )
        .unwrap();
        let alone = one.members()[0].forward(&x).unwrap();
        assert_eq!(
            one.forward(&x).unwrap().to_vec1::<f32>().unwrap(),
            alone.to_vec1::<f32>().unwrap(),
            "one member: its own logits"
        );
        assert!(ReasonerEnsemble::load(
            VarBuilder::from_varmap(&VarMap::new(), DType::F32, &dev),
            "r",
            &cfg,
            0
        )
        .is_err());
    }
}
