//! LZF decompression, for PCD's `binary_compressed` data (PCL writes it with liblzf).
//!
//! Written here: the format is 20 lines, and the crates that carry it bind liblzf's C code.

/// Decompresses `input` into exactly `expected` bytes (the size the PCD header states).
pub fn decompress(input: &[u8], expected: usize) -> Result<Vec<u8>, String> {
    let mut out = Vec::with_capacity(expected);
    let mut i = 0;
    let byte = |i: usize| {
        input
            .get(i)
            .copied()
            .ok_or_else(|| "LZF data ends inside a back reference".to_string())
    };
    while i < input.len() {
        let ctrl = usize::from(input[i]);
        i += 1;
        if ctrl < 32 {
            // A literal run of ctrl + 1 bytes.
            let run = ctrl + 1;
            let lit = input
                .get(i..i + run)
                .ok_or("LZF data ends inside a literal run")?;
            if out.len() + run > expected {
                return Err(format!(
                    "LZF data inflates past the stated {expected} bytes"
                ));
            }
            out.extend_from_slice(lit);
            i += run;
        } else {
            // A back reference: length in the top 3 bits (7 = one more length byte), offset in
            // the low 5 bits and the next byte.
            let mut len = ctrl >> 5;
            if len == 7 {
                len += usize::from(byte(i)?);
                i += 1;
            }
            len += 2;
            let back = ((ctrl & 0x1f) << 8) + usize::from(byte(i)?) + 1;
            i += 1;
            if back > out.len() {
                return Err(format!(
                    "LZF back reference {back} bytes before a {}-byte output",
                    out.len()
                ));
            }
            if out.len() + len > expected {
                return Err(format!(
                    "LZF data inflates past the stated {expected} bytes"
                ));
            }
            let start = out.len() - back;
            // Byte by byte: the reference may overlap what it writes.
            for k in 0..len {
                out.push(out[start + k]);
            }
        }
    }
    if out.len() != expected {
        return Err(format!(
            "LZF data inflates to {} bytes, the header states {expected}",
            out.len()
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn literal_then_overlapping_back_reference() {
        // "abc" literal, then a reference 3 back of length 6: "abcabcabc".
        let data = [2, b'a', b'b', b'c', (4 << 5), 2];
        assert_eq!(decompress(&data, 9).unwrap(), b"abcabcabc");
    }

    #[test]
    fn lies_are_errors() {
        assert!(decompress(&[5, b'a'], 6).is_err());
        assert!(decompress(&[(1 << 5), 9], 3).is_err());
        assert!(decompress(&[0, b'a'], 2).is_err());
        assert!(decompress(&[2, b'a', b'b', b'c'], 2).is_err());
    }
}
