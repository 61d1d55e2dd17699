//! Precision@k, the quantity AP averages.

use serde::{Deserialize, Serialize};

use crate::protocol::{COLUMN_MU_04, COLUMN_MU_08, PRECISION_FRICTIONS, TOP_K};

/// `acc[k][f]`: the fraction of the top k+1 grasps whose score is in `(0, μ_f]`; the denominator stays
/// k+1 even when fewer grasps exist. Rows k = 1..50, columns μ = 0.2, 0.4, …, 1.2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(into = "Vec<[f64; 6]>", try_from = "Vec<[f64; 6]>")]
pub struct PrecisionMatrix(pub [[f64; 6]; TOP_K]);

impl From<PrecisionMatrix> for Vec<[f64; 6]> {
    fn from(m: PrecisionMatrix) -> Self {
        m.0.to_vec()
    }
}

impl TryFrom<Vec<[f64; 6]>> for PrecisionMatrix {
    type Error = String;
    fn try_from(rows: Vec<[f64; 6]>) -> Result<Self, String> {
        let n = rows.len();
        rows.try_into()
            .map(PrecisionMatrix)
            .map_err(|_| format!("precision matrix needs {TOP_K} rows, found {n}"))
    }
}

impl Default for PrecisionMatrix {
    fn default() -> Self {
        Self([[0.0; 6]; TOP_K])
    }
}

impl PrecisionMatrix {
    /// From the official scores of a frame's grasps, ranked by predicted score (highest first).
    pub fn from_ranked_scores(scores: &[f64]) -> Self {
        let mut acc = [[0.0; 6]; TOP_K];
        for (f, &mu) in PRECISION_FRICTIONS.iter().enumerate() {
            let mut hits = 0usize;
            for (k, row) in acc.iter_mut().enumerate() {
                if let Some(&s) = scores.get(k) {
                    if s > 0.0 && s <= mu {
                        hits += 1;
                    }
                }
                row[f] = hits as f64 / (k + 1) as f64;
            }
        }
        Self(acc)
    }

    /// Mean over every k and μ (the frame's AP as a fraction).
    pub fn ap(&self) -> f64 {
        self.0.iter().flatten().sum::<f64>() / (TOP_K * 6) as f64
    }

    /// Mean over k at μ = 0.8.
    pub fn ap_08(&self) -> f64 {
        self.column_mean(COLUMN_MU_08)
    }

    /// Mean over k at μ = 0.4.
    pub fn ap_04(&self) -> f64 {
        self.column_mean(COLUMN_MU_04)
    }

    fn column_mean(&self, c: usize) -> f64 {
        self.0.iter().map(|r| r[c]).sum::<f64>() / TOP_K as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn denominators_stay_k_and_failures_count_zero() {
        let m = PrecisionMatrix::from_ranked_scores(&[0.2, -1.0, 0.8]);
        assert_eq!(m.0[0], [1.0; 6]);
        assert_eq!(m.0[1], [0.5; 6]);
        assert_eq!(m.0[2][0], 1.0 / 3.0);
        assert_eq!(m.0[2][3], 2.0 / 3.0);
        assert_eq!(m.0[49][5], 2.0 / 50.0);
        assert_eq!(PrecisionMatrix::from_ranked_scores(&[]).ap(), 0.0);
    }
}
