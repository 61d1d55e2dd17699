//! Errors of sensor input; each names the input (a file, a request field) and the problem.

/// What kind of problem an input has (the server maps it to an HTTP status).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// A file that is not there (`std::io::ErrorKind::NotFound`, or a folder lacking a file).
    NotFound,
    /// The input could not be read (permissions, I/O error).
    Io,
    /// The bytes are not the format they claim (truncated, lying header, bad syntax).
    Format,
    /// The input is larger than the limits allow.
    TooLarge,
    /// The input is well formed but its content cannot give a sound grasp (NaN, empty, wrong
    /// size, implausible depth unit, bad transform).
    Invalid,
}

/// A bad sensor input.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{input}: {message}")]
pub struct SensorError {
    /// The input: a path, or a request field.
    pub input: String,
    /// The kind of problem.
    pub kind: ErrorKind,
    /// What is wrong, and where possible what to do.
    pub message: String,
}

impl SensorError {
    /// A problem of `kind` with `input`.
    pub fn new(input: impl Into<String>, kind: ErrorKind, message: impl Into<String>) -> Self {
        Self {
            input: input.into(),
            kind,
            message: message.into(),
        }
    }

    /// A format error.
    pub fn format(input: impl Into<String>, message: impl Into<String>) -> Self {
        Self::new(input, ErrorKind::Format, message)
    }

    /// An invalid-content error.
    pub fn invalid(input: impl Into<String>, message: impl Into<String>) -> Self {
        Self::new(input, ErrorKind::Invalid, message)
    }

    /// An input over a limit.
    pub fn too_large(input: impl Into<String>, message: impl Into<String>) -> Self {
        Self::new(input, ErrorKind::TooLarge, message)
    }

    /// A decoder's error, its kind kept (a size over a limit is `TooLarge`, the rest `Format`).
    pub fn decode(input: impl Into<String>, e: mmgrasp_data::DecodeError) -> Self {
        match e {
            mmgrasp_data::DecodeError::Format(m) => Self::format(input, m),
            mmgrasp_data::DecodeError::TooLarge(m) => Self::too_large(input, m),
        }
    }

    /// A file that could not be read.
    pub fn io(path: &std::path::Path, e: &std::io::Error) -> Self {
        let kind = match e.kind() {
            std::io::ErrorKind::NotFound => ErrorKind::NotFound,
            _ => ErrorKind::Io,
        };
        Self::new(path.display().to_string(), kind, e.to_string())
    }
}

/// Reads a whole file, refusing one over `limit` bytes before reading it.
pub fn read_bounded(path: &std::path::Path, limit: u64) -> Result<Vec<u8>, SensorError> {
    let len = std::fs::metadata(path)
        .map_err(|e| SensorError::io(path, &e))?
        .len();
    if len > limit {
        return Err(SensorError::too_large(
            path.display().to_string(),
            format!("{len} bytes, over the {limit}-byte limit"),
        ));
    }
    std::fs::read(path).map_err(|e| SensorError::io(path, &e))
}
