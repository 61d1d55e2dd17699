//! The two halves of a saved feature set: tensors in `stem.safetensors`, the index beside them in
//! `stem.json` (what [`crate::samples::Stage2Data`] and [`crate::grounding_set::GroundingSet`]
//! write and read).

use std::collections::HashMap;
use std::path::Path;

use candle_core::{Device, Tensor};
use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::error::{Error, Result};

/// Writes `tensors` to `stem.safetensors` and `index` to `stem.json`.
pub fn save<T: Serialize>(stem: &Path, tensors: &HashMap<String, Tensor>, index: &T) -> Result<()> {
    candle_core::safetensors::save(tensors, stem.with_extension("safetensors"))?;
    let json = stem.with_extension("json");
    std::fs::write(
        &json,
        serde_json::to_vec(index).map_err(|e| Error::Dataset(e.to_string()))?,
    )
    .map_err(|e| Error::Dataset(format!("{}: {e}", json.display())))
}

/// Reads what [`save`] wrote: the index and the tensors by name.
pub fn load<T: DeserializeOwned>(stem: &Path, device: &Device) -> Result<(T, Tensors)> {
    let json = stem.with_extension("json");
    let index: T = serde_json::from_slice(
        &std::fs::read(&json).map_err(|e| Error::Dataset(format!("{}: {e}", json.display())))?,
    )
    .map_err(|e| Error::Dataset(format!("{}: {e}", json.display())))?;
    let tensors = candle_core::safetensors::load(stem.with_extension("safetensors"), device)?;
    Ok((
        index,
        Tensors {
            tensors,
            stem: stem.display().to_string(),
        },
    ))
}

/// The tensors of a feature file, taken out by name.
pub struct Tensors {
    tensors: HashMap<String, Tensor>,
    stem: String,
}

impl Tensors {
    /// The tensor `name`, an error naming the file when it is missing.
    pub fn take(&mut self, name: String) -> Result<Tensor> {
        self.tensors
            .remove(&name)
            .ok_or_else(|| Error::Dataset(format!("{}: no tensor {name}", self.stem)))
    }
}
