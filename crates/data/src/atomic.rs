//! Crash-safe writes: write to a temporary name beside the target, then rename.

use std::io::{BufWriter, Write};
use std::path::Path;

use crate::DataError;

/// Writes a file through `f` into `path.tmp`, then renames it to `path`: a killed run leaves no
/// half-written file under the final name.
pub fn write_with(
    path: &Path,
    f: impl FnOnce(
        &mut BufWriter<std::fs::File>,
    ) -> Result<(), Box<dyn std::error::Error + Send + Sync>>,
) -> Result<(), DataError> {
    let tmp = path.with_extension(format!(
        "{}.tmp",
        path.extension().and_then(|e| e.to_str()).unwrap_or("")
    ));
    let file = std::fs::File::create(&tmp).map_err(|e| DataError::io(&tmp, e))?;
    let mut w = BufWriter::new(file);
    f(&mut w).map_err(|e| DataError::format(&tmp, e.to_string()))?;
    w.flush().map_err(|e| DataError::io(&tmp, e))?;
    drop(w);
    std::fs::rename(&tmp, path).map_err(|e| DataError::io(path, e))
}
