//! PCL's PCD point clouds (v0.7; `ascii`, `binary` and `binary_compressed` data), the format
//! ROS / PCL tools save.
//!
//! Written here: the crates on crates.io that read PCD either lack `binary_compressed` (PCL's
//! default for large clouds) or do not bound what a lying header allocates.

use mmgrasp_geometry::Point3;

use crate::cloud::PointCloud;
use crate::limits::MAX_CLOUD_POINTS;
use mmgrasp_data::DecodeError;

/// One field of a PCD point: name, byte size, type letter (F, U, I), count.
#[derive(Debug, Clone)]
struct Field {
    name: String,
    size: usize,
    kind: char,
    count: usize,
}

impl Field {
    fn bytes(&self) -> usize {
        self.size * self.count
    }

    /// The first element of this field from its little-endian bytes, as f64.
    fn value(&self, b: &[u8]) -> f64 {
        match (self.kind, self.size) {
            ('F', 4) => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            ('F', 8) => f64::from_le_bytes(b[..8].try_into().expect("8 bytes")),
            ('U', 1) => f64::from(b[0]),
            ('U', 2) => f64::from(u16::from_le_bytes([b[0], b[1]])),
            ('U', 4) => f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            ('I', 1) => f64::from(b[0] as i8),
            ('I', 2) => f64::from(i16::from_le_bytes([b[0], b[1]])),
            ('I', 4) => f64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            _ => f64::NAN,
        }
    }
}

/// Parsed header.
struct Header {
    fields: Vec<Field>,
    points: usize,
    data: String,
}

/// The integers of a header line's values.
fn integers(key: &str, rest: &[&str]) -> Result<Vec<usize>, String> {
    rest.iter()
        .map(|s| s.parse::<usize>())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| format!("{key} {rest:?}: {e}"))
}

fn parse_header(lines: &mut dyn Iterator<Item = &str>) -> Result<Header, String> {
    let (mut names, mut sizes, mut types, mut counts) = (None, None, None, None);
    let (mut width, mut height, mut points) = (None, None, None);
    for line in lines {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut words = line.split_whitespace();
        let key = words.next().unwrap_or_default().to_ascii_uppercase();
        let rest: Vec<&str> = words.collect();
        let number = |what: &str| -> Result<usize, String> {
            rest.first()
                .and_then(|s| s.parse().ok())
                .ok_or_else(|| format!("{what} must be a non-negative integer, found {rest:?}"))
        };
        match key.as_str() {
            "VERSION" | "VIEWPOINT" => {}
            "FIELDS" => names = Some(rest.iter().map(|s| s.to_string()).collect::<Vec<_>>()),
            "SIZE" => sizes = Some(integers(&key, &rest)?),
            "TYPE" => {
                types = Some(
                    rest.iter()
                        .map(|s| s.chars().next().unwrap_or('?'))
                        .collect::<Vec<_>>(),
                )
            }
            "COUNT" => counts = Some(integers(&key, &rest)?),
            "WIDTH" => width = Some(number("WIDTH")?),
            "HEIGHT" => height = Some(number("HEIGHT")?),
            "POINTS" => points = Some(number("POINTS")?),
            "DATA" => {
                let names = names.ok_or("no FIELDS line before DATA")?;
                let sizes = sizes.ok_or("no SIZE line before DATA")?;
                let types = types.ok_or("no TYPE line before DATA")?;
                let counts = counts.unwrap_or_else(|| vec![1; names.len()]);
                if sizes.len() != names.len()
                    || types.len() != names.len()
                    || counts.len() != names.len()
                {
                    return Err(format!(
                        "FIELDS, SIZE, TYPE and COUNT disagree: {} / {} / {} / {} entries",
                        names.len(),
                        sizes.len(),
                        types.len(),
                        counts.len()
                    ));
                }
                let mut fields = Vec::new();
                for (((name, size), kind), count) in
                    names.into_iter().zip(sizes).zip(types).zip(counts)
                {
                    if !matches!((kind, size), ('F', 4 | 8) | ('U' | 'I', 1 | 2 | 4)) {
                        return Err(format!(
                            "field {name}: TYPE {kind} SIZE {size} is not a PCD type"
                        ));
                    }
                    if count == 0 || count > 1024 {
                        return Err(format!("field {name}: COUNT {count} out of range 1..=1024"));
                    }
                    fields.push(Field {
                        name,
                        size,
                        kind,
                        count,
                    });
                }
                let organised = width
                    .zip(height)
                    .map(|(w, h)| w.checked_mul(h).ok_or("WIDTH x HEIGHT overflows"))
                    .transpose()?;
                let points = points
                    .or(organised)
                    .ok_or("no POINTS (or WIDTH and HEIGHT) line")?;
                if organised.is_some_and(|n| n != points) {
                    return Err(format!(
                        "POINTS {points} differs from WIDTH x HEIGHT = {}",
                        organised.unwrap_or_default()
                    ));
                }
                return Ok(Header {
                    fields,
                    points,
                    data: rest.first().unwrap_or(&"").to_ascii_lowercase(),
                });
            }
            other => return Err(format!("unknown header line {other:?}")),
        }
    }
    Err("no DATA line: not a PCD file, or its header is truncated".into())
}

/// Parses PCD bytes into a cloud (fields `x y z`, and `rgb` / `rgba` when present).
pub fn parse_pcd(bytes: &[u8]) -> Result<PointCloud, DecodeError> {
    // The header is ASCII and ends with the DATA line.
    let data_at =
        find_data_start(bytes).ok_or("no DATA line: not a PCD file, or its header is truncated")?;
    let header_text =
        std::str::from_utf8(&bytes[..data_at]).map_err(|_| "the header is not ASCII")?;
    let header = parse_header(&mut header_text.lines())?;
    if header.points > MAX_CLOUD_POINTS {
        return Err(DecodeError::TooLarge(format!(
            "POINTS {} is over the {MAX_CLOUD_POINTS}-point limit: crop or downsample the cloud first",
            header.points
        )));
    }
    let at = |name: &str| {
        let mut offset = 0;
        for f in &header.fields {
            if f.name == name {
                return Some((offset, f.clone()));
            }
            offset += f.bytes();
        }
        None
    };
    let (x, y, z) = match (at("x"), at("y"), at("z")) {
        (Some(x), Some(y), Some(z)) => (x, y, z),
        _ => {
            let names: Vec<_> = header.fields.iter().map(|f| f.name.as_str()).collect();
            return Err(format!("fields {names:?} lack one of x, y, z").into());
        }
    };
    let rgb = at("rgb")
        .or_else(|| at("rgba"))
        .filter(|(_, f)| f.size == 4);
    let stride: usize = header.fields.iter().map(Field::bytes).sum();
    let body = &bytes[data_at..];
    let n = header.points;
    let record = match header.data.as_str() {
        "binary" => {
            let need = n
                .checked_mul(stride)
                .ok_or("POINTS x point size overflows")?;
            if body.len() < need {
                return Err(format!(
                    "truncated: {n} points of {stride} bytes need {need} bytes, {} follow the header",
                    body.len()
                ).into());
            }
            Record::Rows(&body[..need], stride)
        }
        "binary_compressed" => {
            let word = |i: usize| {
                body.get(i..i + 4)
                    .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
                    .ok_or("truncated: no compressed / uncompressed sizes after DATA")
            };
            let (packed, unpacked) = (word(0)?, word(4)?);
            let need = n
                .checked_mul(stride)
                .ok_or("POINTS x point size overflows")?;
            if unpacked != need {
                return Err(format!(
                    "the compressed block inflates to {unpacked} bytes, {n} points of {stride} bytes are {need}"
                ).into());
            }
            let data = body.get(8..8 + packed).ok_or_else(|| {
                format!(
                    "truncated: the compressed block is {packed} bytes, {} follow",
                    body.len().saturating_sub(8)
                )
            })?;
            Record::Columns(crate::lzf::decompress(data, unpacked)?, n)
        }
        "ascii" => {
            let text = std::str::from_utf8(body).map_err(|_| "ASCII data is not text")?;
            return Ok(parse_ascii(text, &header, n, [&x, &y, &z], rgb.as_ref())?);
        }
        other => {
            return Err(
                format!("DATA {other:?}: expected ascii, binary or binary_compressed").into(),
            )
        }
    };
    let mut cloud = PointCloud::with_capacity(n, rgb.is_some());
    for i in 0..n {
        let get = |(offset, f): &(usize, Field)| -> &[u8] {
            match &record {
                Record::Rows(b, stride) => &b[i * stride + offset..i * stride + offset + f.size],
                // Column-major: each field's values for all points, in field order.
                Record::Columns(b, n) => {
                    let start = offset * n + i * f.bytes();
                    &b[start..start + f.size]
                }
            }
        };
        cloud.points.push(Point3::new(
            x.1.value(get(&x)),
            y.1.value(get(&y)),
            z.1.value(get(&z)),
        ));
        if let (Some(c), Some(colors)) = (&rgb, cloud.colors.as_mut()) {
            colors.push(unpack_rgb(get(c)));
        }
    }
    Ok(cloud)
}

/// Where a binary body's values lie.
enum Record<'a> {
    /// Point after point, `stride` bytes each.
    Rows(&'a [u8], usize),
    /// Field after field (`binary_compressed`), `n` points.
    Columns(Vec<u8>, usize),
}

/// PCL packs colour as `0x00RRGGBB` in a 4-byte field (typed F or U).
fn unpack_rgb(b: &[u8]) -> [u8; 3] {
    let v = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
    [(v >> 16) as u8, (v >> 8) as u8, v as u8]
}

fn parse_ascii(
    text: &str,
    header: &Header,
    n: usize,
    xyz: [&(usize, Field); 3],
    rgb: Option<&(usize, Field)>,
) -> Result<PointCloud, String> {
    // Column index of each field's first value.
    let column = |name: &str| {
        let mut c = 0;
        for f in &header.fields {
            if f.name == name {
                return c;
            }
            c += f.count;
        }
        c
    };
    let [cx, cy, cz] = xyz.map(|(_, f)| column(&f.name));
    let crgb = rgb.map(|(_, f)| column(&f.name));
    let mut cloud = PointCloud::with_capacity(n.min(text.len() / 6), rgb.is_some());
    for (line_no, line) in text.lines().filter(|l| !l.trim().is_empty()).enumerate() {
        if line_no >= n {
            return Err(format!("more data lines than POINTS {n}"));
        }
        let words: Vec<&str> = line.split_whitespace().collect();
        let num = |c: usize| -> Result<f64, String> {
            let w = words
                .get(c)
                .ok_or_else(|| format!("point {line_no}: {} values, expected more", words.len()))?;
            // PCL writes missing points as "nan".
            w.parse::<f64>()
                .map_err(|e| format!("point {line_no}: {w:?}: {e}"))
        };
        cloud.points.push(Point3::new(num(cx)?, num(cy)?, num(cz)?));
        if let (Some(c), Some(colors)) = (crgb, cloud.colors.as_mut()) {
            let v = num(c)?;
            // Packed as a float's bits (TYPE F) or as an integer (TYPE U).
            let bits = if rgb.is_some_and(|(_, f)| f.kind == 'F') {
                (v as f32).to_bits()
            } else {
                v as u32
            };
            colors.push(unpack_rgb(&bits.to_le_bytes()));
        }
    }
    if cloud.points.len() != n {
        return Err(format!(
            "truncated: {} data lines, POINTS says {n}",
            cloud.points.len()
        ));
    }
    Ok(cloud)
}

/// The byte after the header's `DATA ...` line.
fn find_data_start(bytes: &[u8]) -> Option<usize> {
    let mut start = 0;
    // PCD headers are a dozen short lines; do not scan a binary body for ever.
    let limit = bytes.len().min(64 << 10);
    while start < limit {
        let end = bytes[start..limit]
            .iter()
            .position(|&b| b == b'\n')
            .map(|e| start + e)?;
        let line = &bytes[start..end];
        if line.len() >= 4 && line[..4].eq_ignore_ascii_case(b"DATA") {
            return Some(end + 1);
        }
        start = end + 1;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEAD: &str = "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F U\nCOUNT 1 1 1 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\n";

    fn binary_body() -> Vec<u8> {
        let mut b = Vec::new();
        for (p, c) in [
            ([0.1f32, 0.2, 0.5], 0x00ff_8000u32),
            ([-0.1, 0.0, 0.6], 0x0000_00ffu32),
        ] {
            for v in p {
                b.extend_from_slice(&v.to_le_bytes());
            }
            b.extend_from_slice(&c.to_le_bytes());
        }
        b
    }

    #[test]
    fn ascii_and_binary_agree() {
        let ascii = format!(
            "{HEAD}DATA ascii\n0.1 0.2 0.5 {}\n-0.1 0 0.6 {}\n",
            0x00ff_8000u32, 0xffu32
        );
        let a = parse_pcd(ascii.as_bytes()).unwrap();
        let mut bin = format!("{HEAD}DATA binary\n").into_bytes();
        bin.extend(binary_body());
        let b = parse_pcd(&bin).unwrap();
        assert_eq!(a.points.len(), 2);
        for (p, q) in a.points.iter().zip(&b.points) {
            assert!((p - q).norm() < 1e-6);
        }
        assert_eq!(a.colors, b.colors);
        assert_eq!(b.colors.unwrap(), vec![[255, 128, 0], [0, 0, 255]]);
    }

    #[test]
    fn binary_compressed_reads_column_major() {
        // Column-major body as PCL lays it out, stored as one LZF literal run per <= 32 bytes.
        let rows = binary_body();
        let mut cols = Vec::new();
        for f in 0..4 {
            for p in 0..2 {
                cols.extend_from_slice(&rows[p * 16 + f * 4..p * 16 + f * 4 + 4]);
            }
        }
        let mut lzf = Vec::new();
        for chunk in cols.chunks(32) {
            lzf.push((chunk.len() - 1) as u8);
            lzf.extend_from_slice(chunk);
        }
        let mut bytes = format!("{HEAD}DATA binary_compressed\n").into_bytes();
        bytes.extend((lzf.len() as u32).to_le_bytes());
        bytes.extend((cols.len() as u32).to_le_bytes());
        bytes.extend(lzf);
        let c = parse_pcd(&bytes).unwrap();
        assert!((c.points[1] - Point3::new(-0.1, 0.0, 0.6)).norm() < 1e-6);
        assert_eq!(c.colors.unwrap()[0], [255, 128, 0]);
    }

    #[test]
    fn lying_headers_are_errors() {
        let bin = format!("{HEAD}DATA binary\n").into_bytes();
        assert!(parse_pcd(&bin)
            .unwrap_err()
            .to_string()
            .contains("truncated"));
        let huge = HEAD
            .replace("POINTS 2", "POINTS 99999999999")
            .replace("WIDTH 2", "WIDTH 99999999999");
        let e = parse_pcd(format!("{huge}DATA binary\n").as_bytes()).unwrap_err();
        assert!(
            matches!(&e, DecodeError::TooLarge(m) if m.contains("limit")),
            "{e}"
        );
        assert!(parse_pcd(b"VERSION 0.7\nFIELDS a b\n").is_err());
        let no_xyz = HEAD.replace("FIELDS x y z rgb", "FIELDS a b c d");
        assert!(parse_pcd(format!("{no_xyz}DATA ascii\n").as_bytes())
            .unwrap_err()
            .to_string()
            .contains("x, y, z"));
    }
}
