//! An RGB-D frame from PNGs and a camera: depth (16-bit, in the camera's depth unit), an optional
//! registered RGB image and an optional mask, back-projected to a cloud in the camera frame.

use mmgrasp_data::camera::depth_to_cloud;
use mmgrasp_data::image::{parse_depth, parse_label, parse_rgb, DepthImage, RgbImage};

use crate::camera::Camera;
use crate::cloud::PointCloud;
use crate::error::SensorError;

/// The median reading of a sound depth image lies in this range, m: tabletop cameras see the table
/// at 0.2-2 m; a median outside says the depth unit is wrong.
pub const PLAUSIBLE_MEDIAN_DEPTH_M: (f64, f64) = (0.05, 10.0);

/// Depth units that sensors use, metres per unit, tried when the stated one is implausible.
const COMMON_DEPTH_SCALES: [(f64, &str); 4] = [
    (0.001, "millimetres (RealSense D4xx, GraspNet, Kinect)"),
    (0.000_25, "quarter millimetres (RealSense L515)"),
    (0.000_1, "0.1 mm (Zivid, Photoneo)"),
    (1.0, "metres"),
];

/// The decoded images of a frame.
#[derive(Debug, Clone)]
pub struct RgbdImages {
    /// Depth, in the camera's unit (0 = no reading).
    pub depth: DepthImage,
    /// RGB registered to the depth image.
    pub rgb: Option<RgbImage>,
    /// Pixels to keep (non-zero), same size as the depth image.
    pub mask: Option<mmgrasp_data::image::LabelImage>,
}

/// A frame's cloud: its points (camera frame, m, coloured when RGB was given) and each point's
/// pixel (row-major index into the depth image).
#[derive(Debug, Clone)]
pub struct FrameCloud {
    /// The cloud.
    pub cloud: PointCloud,
    /// Pixel index of each point.
    pub pixels: Vec<usize>,
}

/// Decodes the frame's PNGs; each error names the image.
pub fn decode_images(
    depth: &[u8],
    rgb: Option<&[u8]>,
    mask: Option<&[u8]>,
) -> Result<RgbdImages, SensorError> {
    // The decoder refuses images over MAX_IMAGE_PIXELS before allocating them.
    let decode_error = |name: &str, m: String| {
        if m.contains("-pixel limit") {
            SensorError::too_large(name, m)
        } else {
            SensorError::format(name, m)
        }
    };
    let depth = parse_depth(depth).map_err(|m| decode_error("depth", m))?;
    let rgb = rgb
        .map(|b| parse_rgb(b).map_err(|m| decode_error("rgb", m)))
        .transpose()?;
    let mask = mask
        .map(|b| parse_label(b).map_err(|m| decode_error("mask", format!("a mask {m}"))))
        .transpose()?;
    for (name, size) in [
        ("rgb", rgb.as_ref().map(|i| (i.width, i.height))),
        ("mask", mask.as_ref().map(|i| (i.width, i.height))),
    ] {
        if let Some((w, h)) = size {
            if (w, h) != (depth.width, depth.height) {
                return Err(SensorError::invalid(
                    name,
                    format!(
                        "{w}x{h} pixels, but the depth image is {}x{}: it must be registered (aligned) to the depth image",
                        depth.width, depth.height
                    ),
                ));
            }
        }
    }
    Ok(RgbdImages { depth, rgb, mask })
}

impl RgbdImages {
    /// Back-projects the readings (inside the camera's depth range, and the mask) to the camera
    /// frame. Refuses a depth image of another size than the camera's, one with no readings, and
    /// one whose median reading is implausible in the stated unit (naming the unit that fits).
    pub fn cloud(&self, camera: &Camera) -> Result<FrameCloud, SensorError> {
        let d = &self.depth;
        if (d.width, d.height) != camera.size {
            return Err(SensorError::invalid(
                "depth",
                format!(
                    "{}x{} pixels, but the camera file is for {}x{}: intrinsics of another stream or resolution?",
                    d.width, d.height, camera.size.0, camera.size.1
                ),
            ));
        }
        let mut readings: Vec<u16> = d.data.iter().copied().filter(|&v| v > 0).collect();
        if readings.is_empty() {
            return Err(SensorError::invalid(
                "depth",
                "no pixel has a depth reading (all zero)",
            ));
        }
        let mid = readings.len() / 2;
        let median = f64::from(*readings.select_nth_unstable(mid).1) / camera.factor_depth;
        let (lo, hi) = PLAUSIBLE_MEDIAN_DEPTH_M;
        if !(lo..=hi).contains(&median) {
            let raw = median * camera.factor_depth;
            let fits = COMMON_DEPTH_SCALES
                .iter()
                .find(|(s, _)| (0.2..=3.0).contains(&(raw * s)))
                .map_or(String::new(), |(s, name)| {
                    format!("; the readings fit {name}: depth_scale = {s}")
                });
            return Err(SensorError::invalid(
                "depth",
                format!(
                    "median depth {median:.4} m at depth_scale {} m per unit is outside the plausible {lo}-{hi} m: wrong depth unit{fits}",
                    1.0 / camera.factor_depth
                ),
            ));
        }
        let (near, far) = camera.depth_range;
        let mut cloud = PointCloud::with_capacity(readings.len(), self.rgb.is_some());
        let mut pixels = Vec::with_capacity(readings.len());
        for (i, p) in depth_to_cloud(d, &camera.intrinsics, camera.factor_depth) {
            if p.z < near || p.z > far || self.mask.as_ref().is_some_and(|m| m.data[i] == 0) {
                continue;
            }
            cloud.points.push(p);
            if let (Some(rgb), Some(c)) = (&self.rgb, cloud.colors.as_mut()) {
                c.push([rgb.data[3 * i], rgb.data[3 * i + 1], rgb.data[3 * i + 2]]);
            }
            pixels.push(i);
        }
        if cloud.points.is_empty() {
            return Err(SensorError::invalid(
                "depth",
                "no reading is left inside the depth range and the mask",
            ));
        }
        Ok(FrameCloud { cloud, pixels })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mmgrasp_data::image::Image;
    use mmgrasp_data::Intrinsics;

    fn camera(scale: f64) -> Camera {
        Camera {
            size: (4, 2),
            intrinsics: Intrinsics {
                fx: 100.0,
                fy: 100.0,
                cx: 2.0,
                cy: 1.0,
            },
            factor_depth: 1.0 / scale,
            depth_range: (0.0, f64::INFINITY),
            base_from_camera: None,
        }
    }

    fn images(v: u16) -> RgbdImages {
        RgbdImages {
            depth: Image {
                width: 4,
                height: 2,
                data: vec![v; 8],
            },
            rgb: None,
            mask: None,
        }
    }

    #[test]
    fn a_wrong_depth_unit_names_the_one_that_fits() {
        // 600 mm read as metres: 600 m.
        let e = images(600).cloud(&camera(1.0)).unwrap_err();
        assert!(
            e.message.contains("wrong depth unit") && e.message.contains("depth_scale = 0.001"),
            "{e}"
        );
        let c = images(600).cloud(&camera(0.001)).unwrap();
        assert_eq!(c.cloud.points.len(), 8);
        assert!((c.cloud.points[0].z - 0.6).abs() < 1e-12);
    }

    #[test]
    fn masks_and_sizes_are_checked() {
        let mut im = images(700);
        im.mask = Some(Image {
            width: 4,
            height: 2,
            data: vec![0, 1, 0, 0, 0, 0, 0, 1],
        });
        let c = im.cloud(&camera(0.001)).unwrap();
        assert_eq!(c.pixels, vec![1, 7]);
        let mut cam = camera(0.001);
        cam.size = (8, 2);
        assert!(images(700)
            .cloud(&cam)
            .unwrap_err()
            .message
            .contains("camera file is for 8x2"));
        assert!(images(0)
            .cloud(&camera(0.001))
            .unwrap_err()
            .message
            .contains("no pixel"));
    }
}
