//! Float depth images as image files: 32-bit TIFF (what OpenCV's `imwrite` and ROS tools save of a
//! `32FC1` image) and OpenEXR (simulators, Blender), in metres; 16-bit TIFF holds the camera's unit
//! as a 16-bit PNG does. Both go through [`depth_from_metres`], so they get the `.npy` reader's
//! range check and 0.1 mm readings.

use std::io::Cursor;

use mmgrasp_data::image::Image;
use mmgrasp_data::DecodeError;

use crate::depth_npy::{depth_from_metres, NpyDepth};
use crate::limits::MAX_IMAGE_PIXELS;

/// Whether `bytes` are a TIFF file (either byte order).
pub fn is_tiff(bytes: &[u8]) -> bool {
    bytes.starts_with(b"II*\0") || bytes.starts_with(b"MM\0*")
}

/// Whether `bytes` are an OpenEXR file.
pub fn is_exr(bytes: &[u8]) -> bool {
    bytes.starts_with(&[0x76, 0x2f, 0x31, 0x01])
}

fn check_size(width: u32, height: u32) -> Result<(), DecodeError> {
    let pixels = u64::from(width) * u64::from(height);
    if pixels > MAX_IMAGE_PIXELS {
        return Err(DecodeError::TooLarge(format!(
            "{width}x{height} pixels, over the {MAX_IMAGE_PIXELS}-pixel limit"
        )));
    }
    Ok(())
}

/// Decodes a one-channel TIFF: 16-bit unsigned (the camera's unit) or 32 / 64-bit float (metres).
pub fn parse_depth_tiff(bytes: &[u8]) -> Result<NpyDepth, DecodeError> {
    use tiff::decoder::{Decoder, DecodingResult};
    let tiff_error = |e: tiff::TiffError| format!("TIFF: {e}");
    let mut decoder = Decoder::new(Cursor::new(bytes)).map_err(tiff_error)?;
    let (width, height) = decoder.dimensions().map_err(tiff_error)?;
    check_size(width, height)?;
    let colour = decoder.colortype().map_err(tiff_error)?;
    if !matches!(colour, tiff::ColorType::Gray(_)) {
        return Err(format!("a depth TIFF must have one channel, found {colour:?}").into());
    }
    let pixels = (width as usize) * (height as usize);
    let exact = |n: usize| -> Result<(), String> {
        if n == pixels {
            Ok(())
        } else {
            Err(format!("TIFF: {n} values for a {width}x{height} image"))
        }
    };
    match decoder.read_image().map_err(tiff_error)? {
        DecodingResult::U16(data) => {
            exact(data.len())?;
            Ok(NpyDepth {
                image: Image { width, height, data },
                unit_m: None,
            })
        }
        DecodingResult::F32(v) => {
            exact(v.len())?;
            depth_from_metres(width, height, &v.iter().map(|&x| f64::from(x)).collect::<Vec<_>>())
        }
        DecodingResult::F64(v) => {
            exact(v.len())?;
            depth_from_metres(width, height, &v)
        }
        _ => Err(format!(
            "a depth TIFF must be 16-bit unsigned (the camera's unit) or float (metres), found {colour:?}"
        )
        .into()),
    }
}

/// Decodes an OpenEXR depth image (metres): its one channel, or the one named `Z`, `Y`, `R` or
/// `depth` when it has several (in that order).
pub fn parse_depth_exr(bytes: &[u8]) -> Result<NpyDepth, DecodeError> {
    use exr::prelude::*;
    let exr_error = |e: exr::error::Error| format!("OpenEXR: {e}");
    // The header first: the image size is checked before any pixel is allocated.
    let meta =
        exr::meta::MetaData::read_from_buffered(Cursor::new(bytes), false).map_err(exr_error)?;
    let header = meta.headers.first().ok_or("OpenEXR: no layer")?;
    let size = header.layer_size;
    let (width, height) = (
        u32::try_from(size.width()).map_err(|_| "OpenEXR: too wide")?,
        u32::try_from(size.height()).map_err(|_| "OpenEXR: too tall")?,
    );
    check_size(width, height)?;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_buffered(Cursor::new(bytes))
        .map_err(exr_error)?;
    let channels = &image.layer_data.channel_data.list;
    let names: Vec<String> = channels.iter().map(|c| c.name.to_string()).collect();
    let chosen = if channels.len() == 1 {
        Some(&channels[0])
    } else {
        ["Z", "Y", "R", "depth"]
            .iter()
            .find_map(|want| channels.iter().find(|c| c.name.to_string() == *want))
    };
    let channel = chosen.ok_or_else(|| {
        format!("OpenEXR: which channel is depth? found {names:?}, want one channel or one named Z, Y, R or depth")
    })?;
    let values: Vec<f64> = channel.sample_data.values_as_f32().map(f64::from).collect();
    depth_from_metres(width, height, &values)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::depth_npy::FLOAT_DEPTH_UNIT_M;

    fn tiff<C: tiff::encoder::colortype::ColorType>(w: u32, h: u32, data: &[C::Inner]) -> Vec<u8>
    where
        [C::Inner]: tiff::encoder::TiffValue,
    {
        let mut out = Cursor::new(Vec::new());
        tiff::encoder::TiffEncoder::new(&mut out)
            .unwrap()
            .write_image::<C>(w, h, data)
            .unwrap();
        out.into_inner()
    }

    #[test]
    fn float_and_16_bit_tiffs_read() {
        use tiff::encoder::colortype::{Gray16, Gray32Float, RGB8};
        let f = tiff::<Gray32Float>(3, 2, &[0.6, f32::NAN, 0.0, 0.61, 0.62, 0.6]);
        assert!(is_tiff(&f));
        let d = parse_depth_tiff(&f).unwrap();
        assert_eq!(
            (d.image.width, d.image.height, d.unit_m),
            (3, 2, Some(FLOAT_DEPTH_UNIT_M))
        );
        assert_eq!(d.image.data[..4], [6000, 0, 0, 6100]);
        let u = parse_depth_tiff(&tiff::<Gray16>(2, 2, &[600; 4])).unwrap();
        assert_eq!((u.unit_m, u.image.data[3]), (None, 600));
        let e = parse_depth_tiff(&tiff::<Gray32Float>(2, 1, &[600.0, 610.0]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("read as metres") && e.contains("= 0.001"), "{e}");
        let e = parse_depth_tiff(&tiff::<RGB8>(1, 1, &[1, 2, 3]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("one channel"), "{e}");
        let e = parse_depth_tiff(&f[..f.len() / 2]).unwrap_err().to_string();
        assert!(e.starts_with("TIFF"), "{e}");
    }

    #[test]
    fn exr_depth_reads() {
        use exr::prelude::*;
        let values = [0.6f32, 0.0, 0.61, 0.62, 0.6, f32::NAN];
        let channel = AnyChannel::new("Z", FlatSamples::F32(values.to_vec()));
        let layer = Layer::new(
            (3, 2),
            LayerAttributes::default(),
            Encoding::UNCOMPRESSED,
            AnyChannels::sort(SmallVec::from_vec(vec![channel])),
        );
        let mut out = Cursor::new(Vec::new());
        Image::from_layer(layer)
            .write()
            .to_buffered(&mut out)
            .unwrap();
        let bytes = out.into_inner();
        assert!(is_exr(&bytes));
        let d = parse_depth_exr(&bytes).unwrap();
        assert_eq!((d.image.width, d.image.height), (3, 2));
        assert_eq!(d.image.data, [6000, 0, 6100, 6200, 6000, 0]);
        assert!(parse_depth_exr(&bytes[..40])
            .unwrap_err()
            .to_string()
            .starts_with("OpenEXR"));
    }
}
