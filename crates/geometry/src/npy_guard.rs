//! A check of a `.npy` header against the bytes behind it, before ndarray-npy reads them:
//! ndarray-npy allocates what the header's shape says, so a lying header (a 10-byte file claiming
//! 10^12 values) would otherwise ask for unbounded memory.

use ndarray_npy::npy::header::Header;

/// The header of a `.npy` file and the bytes after it. The header's own length field is checked
/// against the file first (ndarray-npy allocates it unchecked: a 12-byte file can ask for 4 GB).
pub fn read_header(bytes: &[u8]) -> Result<(Header, &[u8]), String> {
    const MAGIC: &[u8] = b"\x93NUMPY";
    if !bytes.starts_with(MAGIC) || bytes.len() < 10 {
        return Err("not a .npy file (no \\x93NUMPY magic)".into());
    }
    // Version 1 stores the header length in 2 bytes, versions 2 and 3 in 4.
    let (len, start) = match bytes[6] {
        1 => (usize::from(u16::from_le_bytes([bytes[8], bytes[9]])), 10),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        v => return Err(format!("not a .npy file: format version {v}")),
    };
    if len > bytes.len() - start {
        return Err(format!(
            "truncated: the header claims {len} bytes, {} follow",
            bytes.len() - start
        ));
    }
    let mut reader = bytes;
    let header = Header::from_reader(&mut reader).map_err(|e| format!("not a .npy file: {e}"))?;
    Ok((header, reader))
}

/// Checks that `bytes` (a whole `.npy` file) holds at least the values its header promises, of a
/// dtype of at most 16 bytes; the error says what the header claims and what follows it.
pub fn check_npy_size(bytes: &[u8]) -> Result<(), String> {
    let (header, reader) = read_header(bytes)?;
    let descr = header
        .type_descriptor
        .as_string()
        .cloned()
        .unwrap_or_default();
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
