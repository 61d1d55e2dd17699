//! The logs of a training run: `steps.jsonl` (every step's loss terms) and `metrics.jsonl` (epoch
//! means and validation AP), both appended as the run goes and cut back to the checkpoint's lengths
//! when it resumes, so each step and each validation is in them exactly once.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use candle_core::Result;
use serde::{Deserialize, Serialize};

use crate::checkpoint::TrainState;
use crate::loss::LossTerms;
use crate::validation::ValidationScores;

/// Per-step log file of a training output folder.
pub const STEP_LOG: &str = "steps.jsonl";
/// Epoch and validation log file of a training output folder.
pub const METRICS_LOG: &str = "metrics.jsonl";

/// One epoch's summary.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EpochLog {
    /// Epoch index.
    pub epoch: usize,
    /// Learning rate used.
    pub lr: f64,
    /// Mean loss terms.
    pub loss: LossTerms,
    /// Run wall time at its end, s.
    pub seconds: f64,
}

/// One training step.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StepLog {
    /// Epoch index.
    pub epoch: usize,
    /// Step within the epoch.
    pub step: usize,
    /// Loss terms of the step.
    pub loss: LossTerms,
    /// Run wall time after the step, s (0 in logs written before it was recorded).
    #[serde(default)]
    pub seconds: f64,
}

/// One validation (official protocol on the held-out frames).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ValidationLog {
    /// Epoch in progress.
    pub epoch: usize,
    /// Frames of it done.
    pub step: usize,
    /// Optimiser steps over the run.
    pub optimizer_steps: usize,
    /// Run wall time, s.
    pub seconds: f64,
    /// Validation frames.
    pub frames: usize,
    /// AP, AP0.8, AP0.4 (%) and the width metric.
    #[serde(flatten)]
    pub scores: ValidationScores,
    /// Whether it is the best so far (and so `best.safetensors`).
    pub best: bool,
    /// Whether the parameter average was scored (else the raw parameters).
    #[serde(default)]
    pub averaged: bool,
}

/// A line of `metrics.jsonl`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum MetricsLine {
    /// An epoch ended.
    Epoch(EpochLog),
    /// A validation ran.
    Validation(ValidationLog),
}

/// Reads a JSON-lines file (empty when it does not exist).
fn read_lines<T: serde::de::DeserializeOwned>(path: &Path) -> std::io::Result<Vec<T>> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    std::fs::read_to_string(path)?
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            serde_json::from_str(l).map_err(|e| {
                std::io::Error::new(
                    std::io::ErrorKind::InvalidData,
                    format!("{}: {e}", path.display()),
                )
            })
        })
        .collect()
}

/// Reads a training folder's per-step log.
pub fn read_step_log(out: &Path) -> std::io::Result<Vec<StepLog>> {
    read_lines(&out.join(STEP_LOG))
}

/// Reads a training folder's validations (lines of other kinds, or of older formats, skipped).
pub fn read_validation_log(out: &Path) -> std::io::Result<Vec<ValidationLog>> {
    let path = out.join(METRICS_LOG);
    if !path.exists() {
        return Ok(Vec::new());
    }
    Ok(std::fs::read_to_string(&path)?
        .lines()
        .filter_map(|l| match serde_json::from_str(l) {
            Ok(MetricsLine::Validation(v)) => Some(v),
            _ => None,
        })
        .collect())
}

/// The open logs of a run.
pub struct RunLogs {
    steps_path: PathBuf,
    steps: File,
    metrics: File,
    /// Steps of the epoch in progress (for its mean).
    epoch_steps: Vec<StepLog>,
}

fn open_at(path: &Path, len: u64) -> Result<File> {
    let io = candle_core::Error::wrap;
    let f = OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(io)?;
    let now = f.metadata().map_err(io)?.len();
    if now < len {
        candle_core::bail!(
            "{}: {now} bytes, shorter than the checkpoint's {len}",
            path.display()
        );
    }
    f.set_len(len).map_err(io)?;
    Ok(f)
}

impl RunLogs {
    /// Opens the logs of `out`, cut back to what `state` (a checkpoint's, or the default for a new
    /// run) recorded.
    pub fn open(out: &Path, state: &TrainState) -> Result<Self> {
        let steps_path = out.join(STEP_LOG);
        let steps = open_at(&steps_path, state.steps_log_bytes)?;
        let metrics = open_at(&out.join(METRICS_LOG), state.metrics_log_bytes)?;
        let epoch_steps = read_step_log(out)
            .map_err(candle_core::Error::wrap)?
            .into_iter()
            .filter(|s| s.epoch == state.epoch)
            .collect();
        Ok(Self {
            steps_path,
            steps,
            metrics,
            epoch_steps,
        })
    }

    /// Appends a step.
    pub fn step(&mut self, log: &StepLog) -> Result<()> {
        if self
            .epoch_steps
            .first()
            .is_some_and(|s| s.epoch != log.epoch)
        {
            self.epoch_steps.clear();
        }
        let line = serde_json::to_string(log).map_err(candle_core::Error::wrap)?;
        writeln!(self.steps, "{line}").map_err(candle_core::Error::wrap)?;
        self.epoch_steps.push(log.clone());
        Ok(())
    }

    /// Appends a metrics line.
    pub fn metrics(&mut self, line: &MetricsLine) -> Result<()> {
        let line = serde_json::to_string(line).map_err(candle_core::Error::wrap)?;
        writeln!(self.metrics, "{line}").map_err(candle_core::Error::wrap)
    }

    /// Mean loss terms of `epoch`'s steps.
    pub fn epoch_mean(&self, epoch: usize) -> Result<LossTerms> {
        let terms: Vec<LossTerms> = self
            .epoch_steps
            .iter()
            .filter(|s| s.epoch == epoch)
            .map(|s| s.loss)
            .collect();
        if terms.is_empty() {
            candle_core::bail!("{}: no step of epoch {epoch}", self.steps_path.display());
        }
        Ok(LossTerms::mean(&terms))
    }

    /// Current lengths of the step and metrics logs, bytes (both flushed).
    pub fn lengths(&mut self) -> Result<(u64, u64)> {
        let io = candle_core::Error::wrap;
        self.steps.flush().map_err(io)?;
        self.metrics.flush().map_err(io)?;
        Ok((
            self.steps.metadata().map_err(io)?.len(),
            self.metrics.metadata().map_err(io)?.len(),
        ))
    }
}
