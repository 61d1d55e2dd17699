//! Depth (uint16 mm), label (uint8 object id + 1) and RGB images as PNG.

use std::io::BufWriter;
use std::path::Path;

use png::{BitDepth, ColorType, Transformations};

use crate::error::{DataError, DecodeError};

/// A row-major image of `width x height` pixels of `T`.
#[derive(Debug, Clone, PartialEq)]
pub struct Image<T> {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// `height · width · channels` values, row-major.
    pub data: Vec<T>,
}

/// Depth in millimetres (0 = no reading).
pub type DepthImage = Image<u16>;
/// Segmentation: object id + 1, 0 for background.
pub type LabelImage = Image<u8>;
/// RGB, 3 bytes a pixel.
pub type RgbImage = Image<u8>;

struct Decoded {
    width: u32,
    height: u32,
    color: ColorType,
    depth: BitDepth,
    bytes: Vec<u8>,
}

/// Largest image decoded, pixels (4096 x 4096): the png crate allocates the whole image from the
/// header's size before reading any data.
pub const MAX_PIXELS: u64 = 4096 * 4096;

/// Decodes PNG bytes; the png crate's limit (64 MiB of pixels) bounds the memory a lying header can
/// ask for.
fn decode_bytes(bytes: &[u8]) -> Result<Decoded, DecodeError> {
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    decoder.set_transformations(Transformations::EXPAND);
    let bad = |e: png::DecodingError| format!("not a readable PNG: {e}");
    let mut reader = decoder.read_info().map_err(bad)?;
    let (w, h) = (reader.info().width, reader.info().height);
    if u64::from(w) * u64::from(h) > MAX_PIXELS {
        return Err(DecodeError::TooLarge(format!(
            "{w}x{h} pixels, over the {MAX_PIXELS}-pixel limit"
        )));
    }
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| "PNG too large".to_string())?;
    let mut bytes = vec![0; size];
    let info = reader.next_frame(&mut bytes).map_err(bad)?;
    bytes.truncate(info.buffer_size());
    Ok(Decoded {
        width: info.width,
        height: info.height,
        color: info.color_type,
        depth: info.bit_depth,
        bytes,
    })
}

fn encode(
    path: &Path,
    width: u32,
    height: u32,
    color: ColorType,
    depth: BitDepth,
    bytes: &[u8],
) -> Result<(), DataError> {
    let f = std::fs::File::create(path).map_err(|e| DataError::io(path, e))?;
    let mut enc = png::Encoder::new(BufWriter::new(f), width, height);
    enc.set_color(color);
    enc.set_depth(depth);
    let err = |e: png::EncodingError| DataError::format(path, format!("cannot write PNG: {e}"));
    let mut w = enc.write_header().map_err(err)?;
    w.write_image_data(bytes).map_err(err)?;
    w.finish().map_err(err)
}

/// Reads a 16-bit single-channel depth PNG.
pub fn read_depth(path: &Path) -> Result<DepthImage, DataError> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    parse_depth(&bytes).map_err(|m| DataError::format(path, m.to_string()))
}

/// Decodes a 16-bit single-channel depth PNG from its bytes.
pub fn parse_depth(bytes: &[u8]) -> Result<DepthImage, DecodeError> {
    let d = decode_bytes(bytes)?;
    if d.color != ColorType::Grayscale || d.depth != BitDepth::Sixteen {
        return Err(format!(
            "depth must be 16-bit grayscale, found {:?} {:?}",
            d.color, d.depth
        )
        .into());
    }
    let data = d
        .bytes
        .chunks_exact(2)
        .map(|b| u16::from_be_bytes([b[0], b[1]]))
        .collect();
    Ok(Image {
        width: d.width,
        height: d.height,
        data,
    })
}

/// Writes a 16-bit depth PNG.
pub fn write_depth(path: &Path, img: &DepthImage) -> Result<(), DataError> {
    let bytes: Vec<u8> = img.data.iter().flat_map(|v| v.to_be_bytes()).collect();
    encode(
        path,
        img.width,
        img.height,
        ColorType::Grayscale,
        BitDepth::Sixteen,
        &bytes,
    )
}

/// Reads an 8-bit single-channel label PNG.
pub fn read_label(path: &Path) -> Result<LabelImage, DataError> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    parse_label(&bytes).map_err(|m| DataError::format(path, m.to_string()))
}

/// Decodes an 8-bit single-channel PNG (labels, masks) from its bytes.
pub fn parse_label(bytes: &[u8]) -> Result<LabelImage, DecodeError> {
    let d = decode_bytes(bytes)?;
    if d.color != ColorType::Grayscale || d.depth != BitDepth::Eight {
        return Err(format!("must be 8-bit grayscale, found {:?} {:?}", d.color, d.depth).into());
    }
    Ok(Image {
        width: d.width,
        height: d.height,
        data: d.bytes,
    })
}

/// Writes an 8-bit label PNG.
pub fn write_label(path: &Path, img: &LabelImage) -> Result<(), DataError> {
    encode(
        path,
        img.width,
        img.height,
        ColorType::Grayscale,
        BitDepth::Eight,
        &img.data,
    )
}

/// Reads an 8-bit RGB (or RGBA, alpha dropped) PNG.
pub fn read_rgb(path: &Path) -> Result<RgbImage, DataError> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    parse_rgb(&bytes).map_err(|m| DataError::format(path, m.to_string()))
}

/// Decodes an 8-bit RGB (or RGBA, alpha dropped) PNG from its bytes.
pub fn parse_rgb(bytes: &[u8]) -> Result<RgbImage, DecodeError> {
    let d = decode_bytes(bytes)?;
    let data = match (d.color, d.depth) {
        (ColorType::Rgb, BitDepth::Eight) => d.bytes,
        (ColorType::Rgba, BitDepth::Eight) => d
            .bytes
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect(),
        (c, b) => return Err(format!("RGB image must be 8-bit RGB(A), found {c:?} {b:?}").into()),
    };
    Ok(Image {
        width: d.width,
        height: d.height,
        data,
    })
}

/// An 8-bit RGB PNG's bytes (for answers over HTTP).
pub fn rgb_png_bytes(img: &RgbImage) -> Vec<u8> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, img.width, img.height);
        enc.set_color(ColorType::Rgb);
        enc.set_depth(BitDepth::Eight);
        let mut w = enc.write_header().expect("in-memory PNG header");
        w.write_image_data(&img.data)
            .expect("in-memory PNG data of the image's size");
    }
    out
}

/// Writes an 8-bit RGB PNG.
pub fn write_rgb(path: &Path, img: &RgbImage) -> Result<(), DataError> {
    encode(
        path,
        img.width,
        img.height,
        ColorType::Rgb,
        BitDepth::Eight,
        &img.data,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pngs_round_trip_and_kinds_are_checked() {
        let dir = tempfile::tempdir().unwrap();
        let d = Image {
            width: 3,
            height: 2,
            data: vec![0u16, 1, 500, 1000, 65535, 7],
        };
        let p = dir.path().join("d.png");
        write_depth(&p, &d).unwrap();
        assert_eq!(read_depth(&p).unwrap(), d);
        let rgb = Image {
            width: 2,
            height: 1,
            data: vec![255u8, 0, 0, 0, 255, 0],
        };
        let q = dir.path().join("c.png");
        write_rgb(&q, &rgb).unwrap();
        assert_eq!(read_rgb(&q).unwrap(), rgb);
        let err = read_depth(&q).unwrap_err().to_string();
        assert!(
            err.contains("16-bit grayscale") && err.contains("c.png"),
            "{err}"
        );
        std::fs::write(&q, b"garbage").unwrap();
        assert!(read_label(&q)
            .unwrap_err()
            .to_string()
            .contains("not a readable PNG"));
    }
}
