//! Small TOML / JSON files (camera, gripper, workspace), read with unknown keys refused.

use std::path::Path;

use serde::de::DeserializeOwned;

use crate::error::{read_bounded, SensorError};
use crate::limits::MAX_CONFIG_BYTES;

/// Parses `text` as JSON when it starts with `{`, else as TOML; serde's message names an unknown
/// or missing key and, for TOML, the line.
pub fn parse_config<T: DeserializeOwned>(input: &str, text: &str) -> Result<T, SensorError> {
    if text.trim_start().starts_with('{') {
        serde_json::from_str(text).map_err(|e| SensorError::format(input, format!("JSON: {e}")))
    } else {
        toml::from_str(text)
            .map_err(|e| SensorError::format(input, format!("TOML: {}", e.to_string().trim_end())))
    }
}

/// A text file's bytes as UTF-8, or a format error naming `input`.
pub fn utf8<'a>(input: &str, bytes: &'a [u8]) -> Result<&'a str, SensorError> {
    std::str::from_utf8(bytes).map_err(|_| SensorError::format(input, "not UTF-8 text"))
}

/// Reads a TOML or JSON file (by its first character).
pub fn read_config<T: DeserializeOwned>(path: &Path) -> Result<T, SensorError> {
    let bytes = read_bounded(path, MAX_CONFIG_BYTES)?;
    let input = path.display().to_string();
    parse_config(&input, utf8(&input, &bytes)?)
}
