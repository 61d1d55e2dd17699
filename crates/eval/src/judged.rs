//! The per-grasp log of a dataset evaluation: every grasp the protocol judged, with its score and
//! why it failed, one JSON object per line, so a result can be traced grasp by grasp (and compared
//! with graspnetAPI's, `scripts/reference/differential.py`).

use std::io::Write;
use std::path::{Path, PathBuf};

use mmgrasp_geometry::grasp::GRASP_COLUMNS;
use serde::{Deserialize, Serialize};

use crate::frame::EvaluatedGrasp;

/// Which grasps go into the log.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Judged {
    /// Those the protocol evaluates: after NMS, per-object top 10 and the pooled top 50.
    #[default]
    Protocol,
    /// Every grasp of the dump, each judged on its own (no NMS, no top-K); AP is not computed.
    EachGrasp,
}

/// Where and what to log.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspLog {
    /// JSON-lines file written when the evaluation finishes.
    pub path: PathBuf,
    /// Which grasps.
    pub judged: Judged,
}

/// One judged grasp.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JudgedGrasp {
    /// Scene id.
    pub scene: u32,
    /// Frame index.
    pub frame: usize,
    /// Row in the frame's prediction file ([`Judged::EachGrasp`] only; NMS reorders the others).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub row: Option<usize>,
    /// Dataset id of the object it was assigned to.
    pub object_id: u32,
    /// The grasp as judged (width clipped), in the 17-column GraspNet layout.
    pub grasp: [f64; GRASP_COLUMNS],
    /// Smallest friction coefficient that holds it, or -1.
    pub score: f64,
    /// Failed the collision or the emptiness check.
    pub collision: bool,
    /// Failed the emptiness check.
    pub empty: bool,
}

impl JudgedGrasp {
    /// The log line of `e`, judged in frame `frame` of `scene` whose objects have ids `object_ids`.
    pub fn new(
        scene: u32,
        frame: usize,
        row: Option<usize>,
        e: &EvaluatedGrasp,
        object_ids: &[u32],
    ) -> Self {
        Self {
            scene,
            frame,
            row,
            object_id: object_ids[e.object],
            grasp: e.grasp.to_row(),
            score: e.score,
            collision: e.collision,
            empty: e.empty,
        }
    }
}

/// Writes `grasps` as JSON lines, atomically (a temporary file renamed into place).
pub fn write_grasp_log<'a>(
    path: &Path,
    grasps: impl IntoIterator<Item = &'a JudgedGrasp>,
) -> std::io::Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    let tmp = path.with_extension("jsonl.tmp");
    let mut w = std::io::BufWriter::new(std::fs::File::create(&tmp)?);
    for g in grasps {
        serde_json::to_writer(&mut w, g).map_err(std::io::Error::other)?;
        w.write_all(b"\n")?;
    }
    w.into_inner().map_err(|e| e.into_error())?.sync_all()?;
    std::fs::rename(tmp, path)
}

/// Reads a log written by [`write_grasp_log`].
pub fn read_grasp_log(path: &Path) -> std::io::Result<Vec<JudgedGrasp>> {
    std::fs::read_to_string(path)?
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str(l).map_err(std::io::Error::other))
        .collect()
}
