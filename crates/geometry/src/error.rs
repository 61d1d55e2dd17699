//! Errors of the geometry layer. Each names the offending input so a user can find it.

use std::path::PathBuf;

/// Everything that can go wrong while reading or building geometry.
#[derive(Debug, thiserror::Error)]
pub enum GeometryError {
    /// A grasp array that is not `N x 17`.
    #[error("grasp array {path}: expected shape (N, 17), found {shape:?}")]
    GraspShape { path: PathBuf, shape: Vec<usize> },
    /// A grasp row with a NaN or infinite entry.
    #[error("grasp array {path}: row {row} column {column} is not finite ({value})")]
    NonFinite {
        path: PathBuf,
        row: usize,
        column: usize,
        value: f64,
    },
    /// The `.npy` file could not be read or parsed.
    #[error("cannot read grasp array {path}: {message}")]
    Npy { path: PathBuf, message: String },
    /// A malformed text SDF.
    #[error("SDF {path}: {message}")]
    Sdf { path: PathBuf, message: String },
    /// Plain I/O failure with the path that failed.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}
