//! A training run's resumable state: `checkpoint/` in the output folder holds the parameters, Adam's
//! moments, the parameter average (when the run keeps one) and [`TrainState`] (where in which epoch, how long so far, how far the logs reach). It is
//! written into `checkpoint.tmp/` and swapped in by renames, so a run killed at any moment leaves
//! either the previous checkpoint or the new one, never half of one.

use std::path::{Path, PathBuf};

use candle_core::{Device, Result};
use candle_nn::VarMap;
use serde::{Deserialize, Serialize};

use crate::adam::Adam;
use crate::train_log::RunLogs;

/// Where a run stands.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Epoch in progress.
    pub epoch: usize,
    /// Frames of that epoch done.
    pub step: usize,
    /// Optimiser steps over the whole run.
    pub optimizer_steps: usize,
    /// Wall time of the run over all its sessions, s.
    pub seconds: f64,
    /// Length of `steps.jsonl` at the checkpoint (lines past it are dropped on resume), bytes.
    pub steps_log_bytes: u64,
    /// Length of `metrics.jsonl` at the checkpoint, bytes.
    pub metrics_log_bytes: u64,
    /// Best validation AP so far, % (`best.safetensors` holds that model).
    pub best_validation_ap: Option<f64>,
    /// Updates of the parameter average so far (0 without one; [`crate::ema`]).
    #[serde(default)]
    pub average_updates: usize,
}

const MODEL: &str = "model.safetensors";
const OPTIMIZER: &str = "adam.safetensors";
const STATE: &str = "state.json";
const AVERAGE: &str = "average.safetensors";

/// The checkpoint folder of a training output folder.
pub struct Checkpoint {
    dir: PathBuf,
    tmp: PathBuf,
    old: PathBuf,
}

impl Checkpoint {
    /// The checkpoint of output folder `out`.
    pub fn new(out: &Path) -> Self {
        Self {
            dir: out.join("checkpoint"),
            tmp: out.join("checkpoint.tmp"),
            old: out.join("checkpoint.old"),
        }
    }

    /// Loads the newest complete checkpoint into `map` and `opt`; `None` when there is none.
    pub fn load(
        &self,
        map: &VarMap,
        opt: &mut Adam,
        device: &Device,
    ) -> Result<Option<TrainState>> {
        // A run killed between the two renames of `save` left only `checkpoint.old`.
        let dir = [&self.dir, &self.old]
            .into_iter()
            .find(|d| d.join(STATE).exists());
        let Some(dir) = dir else {
            return Ok(None);
        };
        let state: TrainState = serde_json::from_slice(
            &std::fs::read(dir.join(STATE)).map_err(candle_core::Error::wrap)?,
        )
        .map_err(|e| candle_core::Error::Msg(format!("{}: {e}", dir.join(STATE).display())))?;
        // VarMap::load needs `&mut`, though it only sets the variables it shares with `map`.
        let mut shared = map.clone();
        shared.load(dir.join(MODEL))?;
        opt.load(&dir.join(OPTIMIZER), state.optimizer_steps, device)?;
        Ok(Some(state))
    }

    /// The parameter average of the newest checkpoint, when it has one.
    pub fn average(&self) -> Option<PathBuf> {
        [&self.dir, &self.old]
            .into_iter()
            .find(|d| d.join(STATE).exists())
            .map(|d| d.join(AVERAGE))
            .filter(|p| p.exists())
    }

    /// Writes the checkpoint of `state`, first recording how far `logs` reach.
    pub fn save(
        &self,
        map: &VarMap,
        opt: &Adam,
        average: Option<&VarMap>,
        state: &mut TrainState,
        logs: &mut RunLogs,
    ) -> Result<()> {
        (state.steps_log_bytes, state.metrics_log_bytes) = logs.lengths()?;
        state.optimizer_steps = opt.steps();
        let io = candle_core::Error::wrap;
        if self.tmp.exists() {
            std::fs::remove_dir_all(&self.tmp).map_err(io)?;
        }
        std::fs::create_dir_all(&self.tmp).map_err(io)?;
        map.save(self.tmp.join(MODEL))?;
        opt.save(&self.tmp.join(OPTIMIZER))?;
        if let Some(a) = average {
            a.save(self.tmp.join(AVERAGE))?;
        }
        std::fs::write(
            self.tmp.join(STATE),
            serde_json::to_vec_pretty(state).map_err(candle_core::Error::wrap)?,
        )
        .map_err(io)?;
        if self.old.exists() {
            std::fs::remove_dir_all(&self.old).map_err(io)?;
        }
        if self.dir.exists() {
            std::fs::rename(&self.dir, &self.old).map_err(io)?;
        }
        std::fs::rename(&self.tmp, &self.dir).map_err(io)?;
        if self.old.exists() {
            std::fs::remove_dir_all(&self.old).map_err(io)?;
        }
        Ok(())
    }
}

/// Writes the parameters to `path` atomically (a temporary file, then a rename).
pub fn save_atomic(map: &VarMap, path: &Path) -> Result<()> {
    let tmp = path.with_extension("safetensors.tmp");
    map.save(&tmp)?;
    std::fs::rename(&tmp, path).map_err(candle_core::Error::wrap)
}
