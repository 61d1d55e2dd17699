//! An RGB-D frame and a camera: depth (a 16-bit PNG, TIFF or uint16 `.npy` in the camera's depth
//! unit, or a float `.npy`, TIFF or OpenEXR in metres), an optional registered RGB image and an optional mask,
//! back-projected to a cloud in the camera frame.

use mmgrasp_data::camera::depth_to_cloud;
use mmgrasp_data::image::{parse_depth, parse_label, parse_rgb, DepthImage, RgbImage};

use crate::camera::Camera;
use crate::cloud::PointCloud;
use crate::depth_float::{is_exr, is_tiff, parse_depth_exr, parse_depth_tiff};
use crate::depth_npy::{is_npy, parse_depth_npy};
use crate::error::SensorError;
use crate::plausible::{units_that_fit, PLAUSIBLE_MEDIAN_RANGE_M};

/// The decoded images of a frame.
#[derive(Debug, Clone)]
pub struct RgbdImages {
    /// Depth, in the camera's unit (0 = no reading).
    pub depth: DepthImage,
    /// RGB registered to the depth image.
    pub rgb: Option<RgbImage>,
    /// Pixels to keep (non-zero), same size as the depth image.
    pub mask: Option<mmgrasp_data::image::LabelImage>,
    /// Metres per depth reading when the file fixed it (float metres in a `.npy`); `None`: the
    /// camera file's depth unit.
    pub depth_unit_m: Option<f64>,
}

/// A frame's cloud: its points (camera frame, m, coloured when RGB was given), each point's pixel
/// (row-major index into the depth image) and, with a mask, which points it keeps.
#[derive(Debug, Clone)]
pub struct FrameCloud {
    /// Every reading inside the depth range, the mask's or not: what the gripper can hit.
    pub cloud: PointCloud,
    /// Pixel index of each point.
    pub pixels: Vec<usize>,
    /// Per point, whether the mask keeps it (`None`: no mask). The mask chooses where grasps may
    /// be; collisions are checked against the whole `cloud`.
    pub in_mask: Option<Vec<bool>>,
}

impl FrameCloud {
    /// The points the mask keeps (all of them without a mask).
    pub fn masked(&self) -> PointCloud {
        match &self.in_mask {
            None => self.cloud.clone(),
            Some(keep) => self.cloud.select(keep),
        }
    }
}

/// Decodes the frame's PNGs; each error names the image.
pub fn decode_images(
    depth: &[u8],
    rgb: Option<&[u8]>,
    mask: Option<&[u8]>,
) -> Result<RgbdImages, SensorError> {
    // The decoders refuse images over MAX_IMAGE_PIXELS before allocating them.
    let decode_error = SensorError::decode;
    let float_image = if is_npy(depth) {
        Some(parse_depth_npy(depth))
    } else if is_tiff(depth) {
        Some(parse_depth_tiff(depth))
    } else if is_exr(depth) {
        Some(parse_depth_exr(depth))
    } else {
        None
    };
    let (depth, depth_unit_m) = if let Some(d) = float_image {
        let d = d.map_err(|m| decode_error("depth", m))?;
        (d.image, d.unit_m)
    } else {
        (
            parse_depth(depth).map_err(|m| decode_error("depth", m))?,
            None,
        )
    };
    let rgb = rgb
        .map(|b| parse_rgb(b).map_err(|m| decode_error("rgb", m)))
        .transpose()?;
    let mask = mask
        .map(|b| {
            parse_label(b).map_err(|e| {
                let mut e = decode_error("mask", e);
                e.message = format!("a mask {}", e.message);
                e
            })
        })
        .transpose()?;
    RgbdImages::new(depth, rgb, mask, depth_unit_m)
}

impl RgbdImages {
    /// The images of a frame, refusing an RGB image or a mask of another size than the depth
    /// image (they must be registered to it).
    pub fn new(
        depth: DepthImage,
        rgb: Option<RgbImage>,
        mask: Option<mmgrasp_data::image::LabelImage>,
        depth_unit_m: Option<f64>,
    ) -> Result<Self, SensorError> {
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
        Ok(Self {
            depth,
            rgb,
            mask,
            depth_unit_m,
        })
    }

    /// Back-projects the readings inside the camera's depth range to the camera frame, marking
    /// those the mask keeps. Refuses a depth image of another size than the camera's, one with no readings, and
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
        // Readings per metre: the file's own unit (float metres), else the camera file's.
        let factor_depth = self.depth_unit_m.map_or(camera.factor_depth, |u| 1.0 / u);
        let mut readings: Vec<u16> = d.data.iter().copied().filter(|&v| v > 0).collect();
        if readings.is_empty() {
            return Err(SensorError::invalid(
                "depth",
                "no pixel has a depth reading (all zero)",
            ));
        }
        let mid = readings.len() / 2;
        let median = f64::from(*readings.select_nth_unstable(mid).1) / factor_depth;
        let (lo, hi) = PLAUSIBLE_MEDIAN_RANGE_M;
        if !(lo..=hi).contains(&median) {
            let raw = median * factor_depth;
            return Err(SensorError::invalid(
                "depth",
                format!(
                    "median depth {median:.4} m at depth_scale {} m per unit is outside the plausible {lo}-{hi} m of a tabletop view: wrong depth unit{}",
                    1.0 / factor_depth,
                    units_that_fit(raw, "depth_scale")
                ),
            ));
        }
        let (near, far) = camera.depth_range;
        let mut cloud = PointCloud::with_capacity(readings.len(), self.rgb.is_some());
        let mut pixels = Vec::with_capacity(readings.len());
        for (i, p) in depth_to_cloud(d, &camera.intrinsics, factor_depth) {
            if p.z < near || p.z > far {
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
                "no reading is left inside the depth range",
            ));
        }
        let in_mask: Option<Vec<bool>> = self
            .mask
            .as_ref()
            .map(|m| pixels.iter().map(|&i| m.data[i] != 0).collect());
        if in_mask.as_ref().is_some_and(|k| !k.contains(&true)) {
            return Err(SensorError::invalid(
                "mask",
                "keeps no pixel with a depth reading inside the depth range",
            ));
        }
        Ok(FrameCloud {
            cloud,
            pixels,
            in_mask,
        })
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
            depth_unit_m: None,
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
        // The whole frame stays (the gripper can hit it); the mask marks where grasps may be.
        assert_eq!(c.pixels, (0..8).collect::<Vec<_>>());
        assert_eq!(c.masked().points.len(), 2);
        let keep = c.in_mask.as_ref().unwrap();
        assert_eq!((0..8).filter(|&i| keep[i]).collect::<Vec<_>>(), vec![1, 7]);
        im.mask.as_mut().unwrap().data = vec![0; 8];
        assert!(im
            .cloud(&camera(0.001))
            .unwrap_err()
            .message
            .contains("keeps no pixel"));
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
