//! What the object reasoner knows of each object box: a descriptor of its colour, shape and place,
//! and the image encoder's features of a crop around it.
//!
//! Why not the image tokens alone: the encoder's 384 x 224 input gives a 12 x 7 token map, so a
//! 5 cm object covers about one token, shared with its neighbours and the table. The descriptor
//! states what instructions name — colour words (hue, saturation and value statistics of the
//! object's own pixels), shapes (the spread of its points along their principal axes), and where it
//! stands in the [`ReferenceFrame`] that "left of" refers to — and the crop gives the encoder the
//! object at a useful size.

use candle_core::{Device, Tensor, D};
use mmgrasp_data::image::RgbImage;
use mmgrasp_data::Intrinsics;
use mmgrasp_geometry::workspace::Plane;
use mmgrasp_geometry::{Point3, Vector3};

use crate::boxes::{pixel_colour, ObjectBox, BOX_FEATURES, EXTENT_COLUMN};
use crate::error::Result;
use crate::image_encoder::{resize_rgb, ImageEncoder};
use crate::reference::ReferenceFrame;

/// Hue bins of the colour histogram (30 degrees each, the first centred on red) for saturated,
/// bright enough pixels; centred bins keep orange (30 degrees) and yellow (50) apart.
pub const HUE_BINS: usize = 12;
/// Bins for pixels without a hue: dark, grey, white.
pub const ACHROMATIC_BINS: usize = 3;
/// Below this value (HSV V in [0, 1]) a pixel is dark whatever its hue.
pub const DARK_VALUE: f64 = 0.2;
/// Below this saturation a bright pixel is grey or white.
pub const GREY_SATURATION: f64 = 0.2;
/// Above this value an unsaturated pixel is white.
pub const WHITE_VALUE: f64 = 0.75;
/// The descriptor's first column of the centroid (x, y, z; reference frame, [`SHAPE_UNITS_PER_M`]),
/// right after the box features.
pub const CENTROID_COLUMN: usize = BOX_FEATURES;
/// Shape and place: centroid (3) relative to the boxes' mean and extent (3) in the reference
/// frame, principal standard deviations (3, largest first), all in [`SHAPE_UNITS_PER_M`]; log10 of
/// the point count (1).
pub const SHAPE_FEATURES: usize = 10;
/// Lengths in the shape features are in decimetres, so that they span about the same range as the
/// colour fractions (objects are 2-25 cm).
pub const SHAPE_UNITS_PER_M: f64 = 10.0;
/// Colour: the histogram and the mean saturation and value.
pub const COLOUR_FEATURES: usize = HUE_BINS + ACHROMATIC_BINS + 2;
/// Features of an object's descriptor: the box features of eq. 1, shape and place, colour.
pub const OBJECT_FEATURES: usize = BOX_FEATURES + SHAPE_FEATURES + COLOUR_FEATURES;
/// Side (pixels) of the square crop the image encoder sees for each object (a 3 x 3 map).
pub const CROP_PX: usize = 96;
/// The crop's side is this many times the larger side of the object's image box.
pub const CROP_MARGIN: f64 = 1.25;
/// Smallest crop side in the original image (pixels), so tiny boxes keep some context.
pub const MIN_CROP_PX: f64 = 24.0;

/// The object reasoner's inputs of one frame.
#[derive(Debug, Clone)]
pub struct ObjectInputs {
    /// Object boxes from the cloud, largest first.
    pub boxes: Vec<ObjectBox>,
    /// Their descriptors `[N_b, OBJECT_FEATURES]`.
    pub descriptors: Tensor,
    /// Their crops' appearance `[N_b, 1280]`.
    pub appearance: Tensor,
}

/// Boxes, descriptors and appearance of a workspace cloud (camera frame, m) and its RGB image;
/// `table` is the plane the workspace was cropped by (fitted on the whole cloud:
/// [`mmgrasp_geometry::workspace::workspace_and_table`]; None clusters the workspace whole);
/// `reference` None takes the camera's view of that table ([`ReferenceFrame::from_view`]);
/// `colour_split` splits touching objects by colour ([`crate::boxes::object_boxes_split`]).
#[allow(clippy::too_many_arguments)]
pub fn object_inputs(
    workspace: &[Point3<f64>],
    rgb: &RgbImage,
    k: &Intrinsics,
    reference: Option<ReferenceFrame>,
    encoder: &ImageEncoder,
    table: Option<&Plane>,
    colour_split: Option<f64>,
    device: &Device,
) -> Result<ObjectInputs> {
    // The whole cloud's plane, not one refitted on the workspace: the workspace keeps only a few
    // centimetres of table around the objects, so there a large face or a stack of tops can hold
    // more inliers than the table. Refitted, the plane was over 5° or 1 cm off the dataset's table
    // in 102 of the 720 test frames (0 on the whole cloud), and the objects below it had no box
    // (`examples/unreachable.rs`, 2026-12-25).
    let boxes = crate::boxes::object_boxes_split(workspace, table, k, Some(rgb), colour_split);
    let reference = reference.unwrap_or_else(|| ReferenceFrame::from_view(table));
    Ok(ObjectInputs {
        descriptors: descriptors(&boxes, workspace, rgb, k, &reference, device)?,
        appearance: appearance(encoder, rgb, &boxes, device)?,
        boxes,
    })
}

/// HSV of an RGB colour in [0, 1]: hue in degrees [0, 360), saturation and value in [0, 1].
pub fn hsv([r, g, b]: [f64; 3]) -> (f64, f64, f64) {
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let c = max - min;
    let h = if c <= 0.0 {
        0.0
    } else if max == r {
        60.0 * ((g - b) / c).rem_euclid(6.0)
    } else if max == g {
        60.0 * ((b - r) / c + 2.0)
    } else {
        60.0 * ((r - g) / c + 4.0)
    };
    let s = if max > 0.0 { c / max } else { 0.0 };
    (h, s, max)
}

/// The histogram bin of a colour: a hue bin, or `HUE_BINS + {0: dark, 1: grey, 2: white}`.
pub fn colour_bin(rgb: [f64; 3]) -> usize {
    let (h, s, v) = hsv(rgb);
    if v < DARK_VALUE {
        HUE_BINS
    } else if s < GREY_SATURATION {
        HUE_BINS + if v > WHITE_VALUE { 2 } else { 1 }
    } else {
        let width = 360.0 / HUE_BINS as f64;
        (((h + width / 2.0).rem_euclid(360.0) / width) as usize).min(HUE_BINS - 1)
    }
}

/// The descriptors of a frame's boxes `[N_b, OBJECT_FEATURES]` (rows as in `boxes`): `cloud` is
/// what the boxes' point indices refer to (camera frame, m), `rgb` the image `k` projects into.
pub fn descriptors(
    boxes: &[ObjectBox],
    cloud: &[Point3<f64>],
    rgb: &RgbImage,
    k: &Intrinsics,
    reference: &ReferenceFrame,
    device: &Device,
) -> Result<Tensor> {
    let centroids: Vec<Point3<f64>> = boxes.iter().map(|b| reference.point(&b.centroid)).collect();
    let mean =
        centroids.iter().fold(Vector3::zeros(), |a, c| a + c.coords) / boxes.len().max(1) as f64;
    let mut rows = Vec::with_capacity(boxes.len() * OBJECT_FEATURES);
    for (b, c) in boxes.iter().zip(&centroids) {
        rows.extend(b.features((rgb.width, rgb.height)));
        let pts: Vec<Vector3<f64>> = b
            .points
            .iter()
            .map(|&i| reference.point(&cloud[i]).coords)
            .collect();
        let (mut lo, mut hi) = (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(f64::NEG_INFINITY),
        );
        for p in &pts {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        let rel = c.coords - mean;
        let spread = principal_spread(&pts);
        let lengths = [
            rel.x,
            rel.y,
            rel.z,
            hi.x - lo.x,
            hi.y - lo.y,
            hi.z - lo.z,
            spread[0],
            spread[1],
            spread[2],
        ]
        .map(|v| v * SHAPE_UNITS_PER_M);
        rows.extend(lengths.map(|v| v as f32));
        let shape = [(pts.len().max(1) as f64).log10()];
        rows.extend(shape.map(|v| v as f32));
        rows.extend(colour_features(b, cloud, rgb, k).map(|v| v as f32));
    }
    Ok(Tensor::from_vec(
        rows,
        (boxes.len(), OBJECT_FEATURES),
        device,
    )?)
}

/// Descriptor columns that are lengths of the object itself: the camera-frame extent of the box
/// features ([`EXTENT_COLUMN`]..+3), the reference-frame extent and principal spreads (shape columns 3-8).
const SIZE_COLUMNS: [usize; 9] = [
    EXTENT_COLUMN,
    EXTENT_COLUMN + 1,
    EXTENT_COLUMN + 2,
    CENTROID_COLUMN + 3,
    CENTROID_COLUMN + 4,
    CENTROID_COLUMN + 5,
    CENTROID_COLUMN + 6,
    CENTROID_COLUMN + 7,
    CENTROID_COLUMN + 8,
];
/// The image box's columns (u0, v0, u1, v1), scaled about their centre.
const IMAGE_BOX_COLUMNS: usize = 4;
/// The log10 point count's column (points on a surface grow with its area).
const POINT_COUNT_COLUMN: usize = CENTROID_COLUMN + 9;

/// The training size jitter of `train --stage 2 --size-jitter` (a log factor: sizes × 0.74-1.35).
pub const SIZE_JITTER: f64 = 0.3;

/// Training augmentation of descriptors `[N_b, OBJECT_FEATURES]`: each object drawn a size factor
/// `s = exp(u)`, u uniform in `[-max_log, max_log]`, and its lengths (extents, spreads, image box
/// about its centre, point count as an area) scaled by it, each length column by a further
/// `exp(u')` with u' in `[-max_log / 3, max_log / 3]` (aspect). Place and colour stay. So that an
/// object's name is not learned as the exact size of the few training instances of its category
/// (names on the Similar split, the same categories resized, were grounded 57 % against 89 % on
/// the Seen split). Deterministic in `seed`.
pub fn jitter_sizes(descriptors: &Tensor, max_log: f64, seed: u64) -> Result<Tensor> {
    use rand::{Rng, SeedableRng};
    if max_log <= 0.0 {
        // Exactly the input: resizing the image box by 1 would still round it.
        return Ok(descriptors.clone());
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut rows: Vec<Vec<f32>> = descriptors.to_vec2()?;
    let factor = |r: &mut rand_chacha::ChaCha8Rng, m: f64| r.random_range(-m..=m).exp();
    for row in &mut rows {
        let s = factor(&mut rng, max_log);
        for &c in &SIZE_COLUMNS {
            row[c] *= (s * factor(&mut rng, max_log / 3.0)) as f32;
        }
        for axis in 0..IMAGE_BOX_COLUMNS / 2 {
            let (lo, hi) = (row[axis], row[axis + 2]);
            let (mid, half) = ((lo + hi) / 2.0, (hi - lo) / 2.0 * s as f32);
            row[axis] = mid - half;
            row[axis + 2] = mid + half;
        }
        row[POINT_COUNT_COLUMN] += (2.0 * s.log10()) as f32;
    }
    let n = rows.len();
    Ok(Tensor::from_vec(
        rows.concat(),
        (n, OBJECT_FEATURES),
        descriptors.device(),
    )?)
}

/// Standard deviations of points along their principal axes, largest first (m).
fn principal_spread(pts: &[Vector3<f64>]) -> [f64; 3] {
    if pts.len() < 2 {
        return [0.0; 3];
    }
    let n = pts.len() as f64;
    let mean = pts.iter().fold(Vector3::zeros(), |a, p| a + p) / n;
    let cov = pts.iter().fold(mmgrasp_geometry::Matrix3::zeros(), |a, p| {
        let d = p - mean;
        a + d * d.transpose()
    }) / n;
    let mut e: Vec<f64> = cov
        .symmetric_eigenvalues()
        .iter()
        .map(|v| v.max(0.0).sqrt())
        .collect();
    e.sort_by(|a, b| b.total_cmp(a));
    [e[0], e[1], e[2]]
}

/// The colour histogram (fractions of the box's pixels), mean saturation and mean value.
fn colour_features(
    b: &ObjectBox,
    cloud: &[Point3<f64>],
    rgb: &RgbImage,
    k: &Intrinsics,
) -> [f64; COLOUR_FEATURES] {
    let mut out = [0.0; COLOUR_FEATURES];
    let mut n = 0usize;
    for &i in &b.points {
        let Some(c) = k
            .project(&cloud[i])
            .and_then(|(u, v)| pixel_colour(rgb, u, v))
        else {
            continue;
        };
        out[colour_bin(c)] += 1.0;
        let (_, s, v) = hsv(c);
        out[HUE_BINS + ACHROMATIC_BINS] += s;
        out[HUE_BINS + ACHROMATIC_BINS + 1] += v;
        n += 1;
    }
    out.iter_mut().for_each(|v| *v /= n.max(1) as f64);
    out
}

/// A square crop of `rgb` around an image box `[u0, v0, u1, v1]` (pixels), [`CROP_MARGIN`] times
/// its larger side (at least [`MIN_CROP_PX`]), resampled to `side` x `side`; parts outside the
/// image are black.
pub fn crop_square(rgb: &RgbImage, image_box: [f64; 4], side: usize) -> Result<RgbImage> {
    let [u0, v0, u1, v1] = image_box;
    let half = ((u1 - u0).max(v1 - v0) * CROP_MARGIN).max(MIN_CROP_PX) / 2.0;
    let (cu, cv) = ((u0 + u1) / 2.0, (v0 + v1) / 2.0);
    let n = (2.0 * half).ceil().max(1.0) as usize;
    let (left, top) = ((cu - half).round() as i64, (cv - half).round() as i64);
    let mut data = vec![0u8; n * n * 3];
    for r in 0..n {
        let y = top + r as i64;
        if y < 0 || y >= i64::from(rgb.height) {
            continue;
        }
        for c in 0..n {
            let x = left + c as i64;
            if x < 0 || x >= i64::from(rgb.width) {
                continue;
            }
            let src = 3 * (y as usize * rgb.width as usize + x as usize);
            data[3 * (r * n + c)..3 * (r * n + c) + 3].copy_from_slice(&rgb.data[src..src + 3]);
        }
    }
    let crop = RgbImage {
        width: n as u32,
        height: n as u32,
        data,
    };
    resize_rgb(&crop, side, side)
}

/// The image encoder's pooled features of each box's crop, `[N_b, 1280]` (a mean over the crop's
/// 3 x 3 map; zero rows for no boxes).
pub fn appearance(
    encoder: &ImageEncoder,
    rgb: &RgbImage,
    boxes: &[ObjectBox],
    device: &Device,
) -> Result<Tensor> {
    if boxes.is_empty() {
        return Ok(Tensor::zeros(
            (0, crate::image_encoder::HEAD_CHANNELS),
            candle_core::DType::F32,
            device,
        )?);
    }
    let crops = boxes
        .iter()
        .map(|b| {
            let c = crop_square(rgb, b.image, CROP_PX)?;
            encoder.input(&c.data, (CROP_PX, CROP_PX))
        })
        .collect::<Result<Vec<_>>>()?;
    let x = Tensor::cat(&crops, 0)?;
    let f = encoder.features(&x)?;
    Ok(f.map.mean(D::Minus1)?.mean(D::Minus1)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn size_jitter_resizes_lengths_and_keeps_place_and_colour() {
        let dev = Device::Cpu;
        let x = Tensor::rand(0.1f32, 1.0, (4, OBJECT_FEATURES), &dev).unwrap();
        let before: Vec<Vec<f32>> = x.to_vec2().unwrap();
        let j = jitter_sizes(&x, SIZE_JITTER, 7).unwrap();
        let after: Vec<Vec<f32>> = j.to_vec2().unwrap();
        assert_eq!(
            after,
            jitter_sizes(&x, SIZE_JITTER, 7)
                .unwrap()
                .to_vec2::<f32>()
                .unwrap()
        );
        assert_ne!(
            after,
            jitter_sizes(&x, SIZE_JITTER, 8)
                .unwrap()
                .to_vec2::<f32>()
                .unwrap()
        );
        let bound = (SIZE_JITTER * 4.0 / 3.0).exp() as f32 + 1e-5;
        for (b, a) in before.iter().zip(&after) {
            for c in 0..OBJECT_FEATURES {
                let length = SIZE_COLUMNS.contains(&c);
                let image = c < IMAGE_BOX_COLUMNS;
                if length {
                    let r = a[c] / b[c];
                    assert!(r <= bound && r >= 1.0 / bound, "column {c}: x{r}");
                    assert_ne!(a[c], b[c], "column {c} resized");
                } else if image {
                    let axis = c % 2;
                    let mid = |r: &[f32]| r[axis] + r[axis + 2];
                    assert!(
                        (mid(a) - mid(b)).abs() < 1e-5,
                        "the image box keeps its centre"
                    );
                } else if c != POINT_COUNT_COLUMN {
                    assert_eq!(a[c], b[c], "column {c} (place or colour) unchanged");
                }
            }
        }
        assert_eq!(
            jitter_sizes(&x, 0.0, 7).unwrap().to_vec2::<f32>().unwrap(),
            before,
            "no jitter, no change"
        );
        let empty = Tensor::zeros((0, OBJECT_FEATURES), candle_core::DType::F32, &dev).unwrap();
        assert_eq!(
            jitter_sizes(&empty, SIZE_JITTER, 1).unwrap().dims(),
            &[0, OBJECT_FEATURES]
        );
    }

    #[test]
    fn colour_words_fall_into_their_bins() {
        let bin = |c: [u8; 3]| colour_bin(c.map(|v| f64::from(v) / 255.0));
        // The library's colours (mmgrasp_synth::objects::category).
        assert_eq!(bin([220, 30, 30]), 0, "red");
        assert_eq!(bin([240, 130, 20]), 1, "orange");
        assert_eq!(bin([235, 205, 40]), 2, "yellow");
        assert_eq!(bin([30, 200, 40]), 4, "green");
        assert_eq!(bin([30, 60, 220]), 8, "blue");
        assert_eq!(bin([130, 50, 160]), 9, "purple");
        assert_eq!(bin([240, 130, 170]), 11, "pink");
        assert_eq!(bin([10, 10, 12]), HUE_BINS, "black");
        assert_eq!(bin([128, 128, 128]), HUE_BINS + 1, "grey");
        assert_eq!(bin([245, 245, 245]), HUE_BINS + 2, "white");
        let (h, s, v) = hsv([1.0, 0.0, 1.0]);
        assert!((h - 300.0).abs() < 1e-9 && s == 1.0 && v == 1.0, "magenta");
    }

    #[test]
    fn crops_are_square_centred_and_black_outside_the_image() {
        let mut rgb = RgbImage {
            width: 100,
            height: 80,
            data: vec![100; 100 * 80 * 3],
        };
        // A grey image with a white 10 x 10 square at (40..50, 30..40).
        for y in 30..40 {
            for x in 40..50 {
                let i = 3 * (y * 100 + x);
                rgb.data[i..i + 3].copy_from_slice(&[255, 255, 255]);
            }
        }
        let c = crop_square(&rgb, [40.0, 30.0, 50.0, 40.0], 32).unwrap();
        assert_eq!((c.width, c.height), (32, 32));
        let at = |x: usize, y: usize| c.data[3 * (y * 32 + x)];
        assert_eq!(at(16, 16), 255, "the box in the middle");
        assert_eq!(at(1, 1), 100, "grey around it");
        // A box at the image's corner: the 24 px crop starts 10 px outside the image, which is black.
        let c = crop_square(&rgb, [0.0, 0.0, 4.0, 4.0], 24).unwrap();
        assert_eq!(c.width, 24);
        let at = |x: usize, y: usize| c.data[3 * (y * 24 + x)];
        assert_eq!(at(2, 2), 0, "outside the image");
        assert_eq!(at(20, 20), 100, "inside it");
    }

    #[test]
    fn descriptors_state_shape_and_place_in_the_reference_frame() {
        let k = Intrinsics {
            fx: 500.0,
            fy: 500.0,
            cx: 50.0,
            cy: 40.0,
        };
        let rgb = RgbImage {
            width: 100,
            height: 80,
            data: [200u8, 20, 20].repeat(100 * 80),
        };
        // Two boxes of points: a long thin one at the image's left, a small cube at its right.
        let mut cloud = Vec::new();
        let mut long = Vec::new();
        for i in 0..40 {
            long.push(cloud.len());
            cloud.push(Point3::new(-0.03, -0.02 + i as f64 * 0.001, 0.5));
        }
        let mut cube = Vec::new();
        for i in 0..5 {
            for j in 0..5 {
                cube.push(cloud.len());
                cloud.push(Point3::new(0.03 + i as f64 * 0.002, j as f64 * 0.002, 0.5));
            }
        }
        let make = |points: Vec<usize>| {
            let c = points
                .iter()
                .fold(Vector3::zeros(), |a, &i| a + cloud[i].coords)
                / points.len() as f64;
            ObjectBox {
                points,
                image: [10.0, 10.0, 20.0, 20.0],
                centroid: Point3::from(c),
                extent: Vector3::zeros(),
                colour: [0.8, 0.1, 0.1],
            }
        };
        let boxes = [make(long), make(cube)];
        let d = descriptors(
            &boxes,
            &cloud,
            &rgb,
            &k,
            &ReferenceFrame::from_view(None),
            &Device::Cpu,
        )
        .unwrap();
        let d: Vec<Vec<f32>> = d.to_vec2().unwrap();
        let s = BOX_FEATURES;
        assert!(
            d[0][s + 1] > 0.0 && d[1][s + 1] < 0.0,
            "the left one has +y"
        );
        assert!(
            (d[0][s + 1] + d[1][s + 1]).abs() < 1e-6,
            "relative to the mean"
        );
        assert!(d[0][s + 6] > 3.0 * d[0][s + 7], "the long one is elongated");
        assert!(d[1][s + 6] < 2.0 * d[1][s + 7], "the cube is not");
        let c = s + SHAPE_FEATURES;
        assert!((d[0][c] - 1.0).abs() < 1e-6, "all red");
    }
}
