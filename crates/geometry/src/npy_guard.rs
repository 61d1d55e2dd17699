//! A check of a `.npy` header against the bytes behind it, before ndarray-npy reads them:
//! ndarray-npy allocates what the header's shape says, so a lying header (a 10-byte file claiming
//! 10^12 values) would otherwise ask for unbounded memory.

use ndarray_npy::npy::header::Header;

/// Checks that `bytes` (a whole `.npy` file) holds at least the values its header promises, of a
/// dtype of at most 16 bytes; the error says what the header claims and what follows it.
pub fn check_npy_size(bytes: &[u8]) -> Result<(), String> {
    let mut reader = bytes;
    let header = Header::from_reader(&mut reader).map_err(|e| format!("not a .npy file: {e}"))?;
    let descr = header.type_descriptor.as_string().cloned().unwrap_or_default();
    let item: usize = descr
        .trim_start_matches(['<', '>', '|', '='])
        .get(1..)
        .and_then(|n| n.parse().ok())
        .filter(|&n| (1..=16).contains(&n))
        .ok_or_else(|| format!("unsupported dtype {}", header.type_descriptor))?;
    let elements = header
        .shape
        .iter()
        .try_fold(1usize, |n, &d| n.checked_mul(d))
        .ok_or_else(|| format!("shape {:?} overflows", header.shape))?;
    if elements.checked_mul(item).is_none_or(|n| n > reader.len()) {
        return Err(format!(
            "truncated: shape {:?} needs {elements} values of {item} bytes, {} bytes follow the header",
            header.shape,
            reader.len()
        ));
    }
    Ok(())
}
