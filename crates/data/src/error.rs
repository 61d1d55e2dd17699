//! Errors of the data layer; each names the file it is about.

use std::path::PathBuf;

use mmgrasp_geometry::GeometryError;

/// A file that is missing, unreadable or malformed.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// The file could not be opened or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file was read but its content is not what the layout says.
    #[error("{path}: {message}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A grasp array or SDF error.
    #[error(transparent)]
    Geometry(#[from] GeometryError),
}

impl DataError {
    /// A format error about `path`.
    pub fn format(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        DataError::Format {
            path: path.into(),
            message: message.into(),
        }
    }

    /// An I/O error about `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        DataError::Io {
            path: path.into(),
            source,
        }
    }
}

/// Why bytes (a file's or a request part's) could not be decoded, typed so that a caller tells a
/// size over a limit (HTTP 413) from a malformed input (400) without reading the message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// Not the format the bytes claim (truncated, lying header, wrong pixel type).
    #[error("{0}")]
    Format(String),
    /// Well formed, but larger than the limits allow (pixels, points).
    #[error("{0}")]
    TooLarge(String),
}

impl From<String> for DecodeError {
    fn from(message: String) -> Self {
        Self::Format(message)
    }
}

impl From<&str> for DecodeError {
    fn from(message: &str) -> Self {
        Self::Format(message.to_string())
    }
}
