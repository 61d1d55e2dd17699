//! The simulator's expert demonstrations as Stage-2 samples: `mmgrasp sim --policy oracle
//! --demonstrations DIR` writes one record per decision to `DIR/demonstrations.jsonl` and, beside
//! each decision's frame, the features the policy saw and the expert's pick
//! (`DIR/<frame>/stage2.{json,safetensors}`, [`Stage2Data::save`]).

use std::path::Path;

use candle_core::Device;

use crate::error::{Error, Result};
use crate::samples::Stage2Data;

/// The stem of each decision's Stage-2 sample, beside its frame.
pub const FEATURES: &str = "stage2";
/// The demonstrations' index in their folder, one JSON record per decision.
pub const INDEX: &str = "demonstrations.jsonl";

/// The Stage-2 samples of a demonstrations folder, in the order of its index.
pub fn read(dir: &Path, device: &Device) -> Result<Stage2Data> {
    let index = dir.join(INDEX);
    let text = std::fs::read_to_string(&index).map_err(|e| {
        Error::Dataset(format!(
            "reading {} (written by `mmgrasp sim --policy oracle --demonstrations`): {e}",
            index.display()
        ))
    })?;
    let mut data = Stage2Data::default();
    for (i, line) in text.lines().enumerate() {
        let at = || format!("{} line {}", index.display(), i + 1);
        let record: serde_json::Value =
            serde_json::from_str(line).map_err(|e| Error::Dataset(format!("{}: {e}", at())))?;
        let frame = record["frame"]
            .as_str()
            .ok_or_else(|| Error::Dataset(format!("{}: no \"frame\"", at())))?;
        let stem = dir.join(frame).join(FEATURES);
        data.append(Stage2Data::load(&stem, device).map_err(|e| {
            Error::Dataset(format!(
                "{}: no Stage-2 features (demonstrations written before they were kept?): {e}",
                stem.display()
            ))
        })?);
    }
    Ok(data)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The error [`read`] gives on `dir` with `index` as its index (None: no index).
    fn refusal(dir: &Path, index: Option<&str>) -> String {
        if let Some(text) = index {
            std::fs::write(dir.join(INDEX), text).unwrap();
        }
        read(dir, &Device::Cpu).unwrap_err().to_string()
    }

    #[test]
    fn demonstrations_without_their_features_are_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let err = refusal(dir.path(), None);
        assert!(err.contains("demonstrations.jsonl"), "{err}");
        let err = refusal(dir.path(), Some("{\"frame\": \"trial_0001/action_0\"}\n"));
        assert!(
            err.contains("trial_0001/action_0") && err.contains("no Stage-2 features"),
            "{err}"
        );
        let err = refusal(dir.path(), Some("not json\n"));
        assert!(err.contains("line 1"), "{err}");
    }
}
