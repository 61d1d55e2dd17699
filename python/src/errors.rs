//! Rust errors as Python exceptions, with the messages the CLI prints: `ValueError` for input the
//! caller can fix, `FileNotFoundError` for a missing file or model, `OSError` for other I/O,
//! `RuntimeError` for a failure inside the models.

use mmgrasp::sensor::{ErrorKind, SensorError};
use mmgrasp::service::ServiceError;
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyRuntimeError, PyValueError};
use pyo3::PyErr;

/// A sensor input error.
pub fn sensor(e: SensorError) -> PyErr {
    let message = e.to_string();
    match e.kind {
        ErrorKind::NotFound => PyFileNotFoundError::new_err(message),
        ErrorKind::Io => PyOSError::new_err(message),
        ErrorKind::Format | ErrorKind::TooLarge | ErrorKind::Invalid => {
            PyValueError::new_err(message)
        }
    }
}

/// A prediction error.
pub fn service(e: ServiceError) -> PyErr {
    match e {
        ServiceError::Input(s) => sensor(s),
        // The encoders or the policy are not installed (`scripts/setup.sh`).
        ServiceError::Unavailable(m) => PyFileNotFoundError::new_err(m),
        ServiceError::Internal(m) => PyRuntimeError::new_err(m),
    }
}

/// Any other error (model loading, evaluation), classified by its causes.
pub fn any(e: anyhow::Error) -> PyErr {
    let message = format!("{e:#}");
    for cause in e.chain() {
        if let Some(s) = cause.downcast_ref::<SensorError>() {
            return sensor(SensorError {
                message: message.clone(),
                ..s.clone()
            });
        }
        if let Some(io) = cause.downcast_ref::<std::io::Error>() {
            return match io.kind() {
                std::io::ErrorKind::NotFound => PyFileNotFoundError::new_err(message),
                _ => PyOSError::new_err(message),
            };
        }
    }
    PyRuntimeError::new_err(message)
}

/// An argument that is wrong (`name: problem`, as the CLI names its inputs).
pub fn invalid(name: &str, message: impl Into<String>) -> PyErr {
    sensor(SensorError::invalid(name, message))
}
