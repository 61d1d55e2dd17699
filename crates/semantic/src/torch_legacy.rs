//! Reads PyTorch's legacy serialisation (before 1.6: no zip, pickles followed by raw storages), which
//! candle's `pickle` module does not (it reads the zip form). Written by hand because no maintained
//! crate reads it; candle's pickle interpreter does the unpickling.
//!
//! Layout: a pickle of the magic number, one of the protocol version, one of the system info, the
//! state dict (tensors refer to storages by key), a pickle of the storage keys in file order, then per
//! storage its element count (i64, little endian) and its bytes.

use std::collections::HashMap;
use std::io::Cursor;
use std::path::Path;

use candle_core::pickle::{Object, Stack};
use candle_core::{Device, Tensor};

use crate::error::{Error, Result};

/// The first pickle of every legacy file: protocol 2, LONG1 of 0x1950a86a20f9469cfc6c, STOP.
const MAGIC_PICKLE: [u8; 15] = [
    0x80, 0x02, 0x8a, 0x0a, 0x6c, 0xfc, 0x9c, 0x46, 0xf9, 0x20, 0x6a, 0xa8, 0x50, 0x19, 0x2e,
];

fn corrupt(path: &Path, reason: impl ToString) -> Error {
    Error::CorruptModel {
        path: path.to_owned(),
        reason: reason.to_string(),
    }
}

fn unpickle(r: &mut Cursor<&[u8]>) -> candle_core::Result<Object> {
    let mut s = Stack::empty();
    s.read_loop(r)?;
    s.finalize()
}

/// The bytes of a strided view (`offset` in bytes, `stride` in elements) of `storage`, in row-major
/// order; None if the view reaches past the storage.
fn gather_strided(
    storage: &[u8],
    size: usize,
    offset: usize,
    dims: &[usize],
    stride: &[usize],
) -> Option<Vec<u8>> {
    let count: usize = dims.iter().product();
    let mut out = Vec::with_capacity(count * size);
    let mut index = vec![0usize; dims.len()];
    for _ in 0..count {
        let at = offset + size * index.iter().zip(stride).map(|(i, s)| i * s).sum::<usize>();
        out.extend_from_slice(storage.get(at..at + size)?);
        for d in (0..dims.len()).rev() {
            index[d] += 1;
            if index[d] < dims[d] {
                break;
            }
            index[d] = 0;
        }
    }
    Some(out)
}

/// Every tensor of a legacy `.pth` state dict, by name, in file order.
pub fn read_legacy_pth(path: &Path, device: &Device) -> Result<Vec<(String, Tensor)>> {
    let bytes = std::fs::read(path).map_err(|e| corrupt(path, e))?;
    if !bytes.starts_with(&MAGIC_PICKLE) {
        return Err(corrupt(
            path,
            "not a legacy PyTorch file (no magic number; a zip-format file is read by candle directly)",
        ));
    }
    let mut r = Cursor::new(&bytes[MAGIC_PICKLE.len()..]);
    let read = |r: &mut Cursor<&[u8]>, what: &str| {
        unpickle(r).map_err(|e| corrupt(path, format!("{what}: {e}")))
    };
    read(&mut r, "protocol version")?;
    read(&mut r, "system info")?;
    let Object::Dict(entries) = read(&mut r, "state dict")? else {
        return Err(corrupt(path, "the file does not hold a state dict"));
    };
    let mut infos = Vec::with_capacity(entries.len());
    for (name, value) in entries {
        match value.into_tensor_info(name, Path::new("")) {
            Ok(Some(info)) => infos.push(info),
            Ok(None) => {}
            Err(e) => return Err(corrupt(path, e)),
        }
    }
    let Object::List(keys) = read(&mut r, "storage keys")? else {
        return Err(corrupt(
            path,
            "no list of storage keys after the state dict",
        ));
    };
    // Each storage's element size comes from the tensors that view it.
    let elem: HashMap<&str, usize> = infos
        .iter()
        .map(|i| (i.path.trim_start_matches('/'), i.dtype.size_in_bytes()))
        .collect();
    let mut pos = MAGIC_PICKLE.len() + r.position() as usize;
    let mut storages: HashMap<String, (usize, usize)> = HashMap::new();
    for key in keys {
        let key = key
            .unicode()
            .map_err(|_| corrupt(path, "a storage key is not a string"))?;
        let count = bytes
            .get(pos..pos + 8)
            .map(|b| i64::from_le_bytes(b.try_into().expect("8 bytes")))
            .ok_or_else(|| corrupt(path, format!("truncated at storage {key}")))?;
        // A storage no tensor views has no known element size, so the rest cannot be located.
        let size = *elem.get(key.as_str()).ok_or_else(|| {
            corrupt(
                path,
                format!("storage {key} is viewed by no tensor (unknown element size)"),
            )
        })?;
        let len =
            usize::try_from(count).map_err(|_| corrupt(path, "negative storage size"))? * size;
        if pos + 8 + len > bytes.len() {
            return Err(corrupt(path, format!("truncated in storage {key}")));
        }
        storages.insert(key, (pos + 8, len));
        pos += 8 + len;
    }
    infos
        .into_iter()
        .map(|info| {
            let key = info.path.trim_start_matches('/');
            let &(start, len) = storages
                .get(key)
                .ok_or_else(|| corrupt(path, format!("{}: storage {key} missing", info.name)))?;
            let shape = info.layout.shape().clone();
            let size = info.dtype.size_in_bytes();
            let storage = &bytes[start..start + len];
            let data = gather_strided(
                storage,
                size,
                info.layout.start_offset(),
                shape.dims(),
                info.layout.stride(),
            )
            .ok_or_else(|| corrupt(path, format!("{}: view past its storage", info.name)))?;
            let t = Tensor::from_raw_buffer(&data, info.dtype, shape.dims(), device)?;
            Ok((info.name, t))
        })
        .collect()
}
