//! Errors of the semantic branch: each names what was wrong and where.

use std::path::PathBuf;

/// An error of the semantic branch.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A pre-trained model's files are not where they should be.
    #[error("{what} not found at {}: run `bash scripts/setup.sh` (or set MMGRASP_MODELS to a folder that has it)", path.display())]
    MissingModel {
        /// Which model.
        what: &'static str,
        /// The file that is missing.
        path: PathBuf,
    },
    /// A model file exists but cannot be read as what it should be.
    #[error("{}: {reason}", path.display())]
    CorruptModel {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// An instruction the encoder cannot use.
    #[error("instruction {text:?}: {reason}")]
    BadInstruction {
        /// The instruction as given.
        text: String,
        /// Why it cannot be used.
        reason: String,
    },
    /// An image the encoder cannot use.
    #[error("image: {0}")]
    BadImage(String),
    /// A cloud or other input that cannot be used.
    #[error("input: {0}")]
    BadInput(String),
    /// A dataset cannot be read as needed.
    #[error("dataset: {0}")]
    Dataset(String),
    /// A tensor operation failed.
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
}

/// Result with [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
