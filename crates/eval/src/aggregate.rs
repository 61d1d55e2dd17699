//! AP per split: means of precision matrices over frames.

use serde::{Deserialize, Serialize};

use crate::precision::PrecisionMatrix;

/// A GraspNet test split, by scene id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Scenes 100-129.
    Seen,
    /// Scenes 130-159.
    Similar,
    /// Scenes 160-189 (the paper's "Unknown").
    Novel,
}

impl Split {
    /// All splits in report order.
    pub const ALL: [Split; 3] = [Split::Seen, Split::Similar, Split::Novel];

    /// The split's scene ids.
    pub fn scenes(self) -> std::ops::Range<u32> {
        match self {
            Split::Seen => 100..130,
            Split::Similar => 130..160,
            Split::Novel => 160..190,
        }
    }

    /// The split a scene belongs to, if any.
    pub fn of_scene(scene: u32) -> Option<Split> {
        Split::ALL.into_iter().find(|s| s.scenes().contains(&scene))
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Split::Seen => "seen",
            Split::Similar => "similar",
            Split::Novel => "novel",
        }
    }
}

/// AP, AP0.8 and AP0.4 in percent.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ApSummary {
    /// Mean precision over k = 1..50 and μ = 0.2..1.2, %.
    pub ap: f64,
    /// At μ = 0.8, %.
    #[serde(rename = "ap_0.8")]
    pub ap_08: f64,
    /// At μ = 0.4, %.
    #[serde(rename = "ap_0.4")]
    pub ap_04: f64,
}

impl ApSummary {
    /// Mean over frames (each frame weighs the same, as `np.mean` over the results array).
    pub fn of_frames<'a>(frames: impl IntoIterator<Item = &'a PrecisionMatrix>) -> Self {
        let (mut sum, mut n) = (ApSummary::default(), 0usize);
        for m in frames {
            sum.ap += m.ap();
            sum.ap_08 += m.ap_08();
            sum.ap_04 += m.ap_04();
            n += 1;
        }
        if n == 0 {
            return sum;
        }
        let scale = 100.0 / n as f64;
        ApSummary {
            ap: sum.ap * scale,
            ap_08: sum.ap_08 * scale,
            ap_04: sum.ap_04 * scale,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_partition_the_test_scenes() {
        assert_eq!(Split::of_scene(100), Some(Split::Seen));
        assert_eq!(Split::of_scene(159), Some(Split::Similar));
        assert_eq!(Split::of_scene(189), Some(Split::Novel));
        assert_eq!(Split::of_scene(99), None);
        let m = PrecisionMatrix::from_ranked_scores(&[0.2]);
        let s = ApSummary::of_frames([&m, &PrecisionMatrix::default()]);
        assert!((s.ap - 100.0 * m.ap() / 2.0).abs() < 1e-12);
    }
}
