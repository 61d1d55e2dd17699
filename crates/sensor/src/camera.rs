//! The camera file: pinhole intrinsics, the depth unit, the hand-eye transform (TOML or JSON).
//!
//! ```toml
//! # Intel RealSense D435, depth aligned to colour, 640x480 (`rs2_intrinsics` names work too).
//! width = 640
//! height = 480
//! fx = 615.3
//! fy = 615.7
//! ppx = 326.1            # or cx
//! ppy = 240.9            # or cy
//! depth_scale = 0.001    # metres per depth unit (the device's get_depth_scale()); or
//! # factor_depth = 1000  # depth units per metre (GraspNet's meta.mat)
//! # base_from_camera = [[1, 0, 0, 0.5], [0, 1, 0, 0], [0, 0, 1, 0.6], [0, 0, 0, 1]]
//! ```
//!
//! Instead of `fx, fy, cx, cy`, a 3x3 intrinsic matrix `K` may be given, as rows
//! (`K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`, numpy's `K.tolist()`) or flat in row-major order
//! (ROS `CameraInfo.k`); `image_width` / `image_height` are read as `width` / `height`. A ROS
//! `camera_info.yaml` is read too ([`crate::camera_info`]).

use mmgrasp_data::Intrinsics;
use serde::Deserialize;

use crate::error::SensorError;
use crate::transform::BaseFromCamera;

/// Lens distortion larger than this (any coefficient) is refused: mmgrasp back-projects with the
/// pinhole model, so a distorted depth image would bend the cloud. RealSense depth streams report
/// zeros; rectify other images first.
pub const MAX_DISTORTION: f64 = 1e-6;

/// The camera file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraFile {
    /// Image columns the intrinsics are for, px (ROS: `image_width`).
    #[serde(alias = "image_width")]
    pub width: u32,
    /// Image rows, px (ROS: `image_height`).
    #[serde(alias = "image_height")]
    pub height: u32,
    /// Focal length along u, px.
    #[serde(default)]
    pub fx: Option<f64>,
    /// Focal length along v, px.
    #[serde(default)]
    pub fy: Option<f64>,
    /// Principal point u, px (RealSense: `ppx`).
    #[serde(default, alias = "ppx")]
    pub cx: Option<f64>,
    /// Principal point v, px (RealSense: `ppy`).
    #[serde(default, alias = "ppy")]
    pub cy: Option<f64>,
    /// The intrinsic matrix instead of `fx, fy, cx, cy`: rows or nine values row-major.
    #[serde(default, rename = "K", alias = "k", alias = "camera_matrix")]
    pub k: Option<IntrinsicMatrix>,
    /// Metres per depth unit (RealSense `get_depth_scale()`, 0.001 on D4xx, 0.00025 on L515).
    #[serde(default)]
    pub depth_scale: Option<f64>,
    /// Depth units per metre (GraspNet's `factor_depth`, 1000): the inverse of `depth_scale`.
    #[serde(default)]
    pub factor_depth: Option<f64>,
    /// Distortion coefficients (RealSense: `coeffs`), must be zero.
    #[serde(default, alias = "coeffs")]
    pub distortion: Vec<f64>,
    /// RealSense's distortion model name (informational).
    #[serde(default)]
    pub model: Option<String>,
    /// Readings nearer than this are dropped, m.
    #[serde(default)]
    pub min_depth_m: Option<f64>,
    /// Readings farther than this are dropped, m.
    #[serde(default)]
    pub max_depth_m: Option<f64>,
    /// The camera's pose in the robot base frame, row-major 4x4, m.
    #[serde(default)]
    pub base_from_camera: Option<[[f64; 4]; 4]>,
}

/// A 3x3 intrinsic matrix as files write it.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum IntrinsicMatrix {
    /// `[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`.
    Rows([[f64; 3]; 3]),
    /// `[fx, 0, cx, 0, fy, cy, 0, 0, 1]` (ROS `CameraInfo.k`).
    Flat([f64; 9]),
}

impl IntrinsicMatrix {
    fn matrix(&self) -> mmgrasp_geometry::Matrix3<f64> {
        match self {
            Self::Rows(r) => mmgrasp_geometry::Matrix3::from_fn(|i, j| r[i][j]),
            Self::Flat(f) => mmgrasp_geometry::Matrix3::from_fn(|i, j| f[3 * i + j]),
        }
    }
}

/// A checked camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Image size the intrinsics are for, px.
    pub size: (u32, u32),
    /// Pinhole intrinsics, px.
    pub intrinsics: Intrinsics,
    /// Depth units per metre (GraspNet's `factor_depth`): a reading `v` is `v / factor_depth`
    /// metres, computed as GraspNet computes it (dividing, so that a depth image and the cloud
    /// GraspNet's tools make of it agree to the bit).
    pub factor_depth: f64,
    /// Readings kept, m.
    pub depth_range: (f64, f64),
    /// Hand-eye transform, when given.
    pub base_from_camera: Option<BaseFromCamera>,
}

/// GraspNet-1Billion's RealSense D435 camera (`camK.npy` of its scenes, 1280x720, factor 1000).
pub fn graspnet_realsense() -> Camera {
    Camera {
        size: (1280, 720),
        intrinsics: Intrinsics {
            fx: 927.17,
            fy: 927.37,
            cx: 651.32,
            cy: 349.62,
        },
        factor_depth: 1000.0,
        depth_range: (0.0, f64::INFINITY),
        base_from_camera: None,
    }
}

impl CameraFile {
    /// A file with nothing set (a size of 0 x 0, which [`Self::check`] refuses).
    pub(crate) fn empty() -> Self {
        Self {
            width: 0,
            height: 0,
            fx: None,
            fy: None,
            cx: None,
            cy: None,
            k: None,
            depth_scale: None,
            factor_depth: None,
            distortion: Vec::new(),
            model: None,
            min_depth_m: None,
            max_depth_m: None,
            base_from_camera: None,
        }
    }

    /// The intrinsic matrix from `K` or from `fx, fy, cx, cy` (exactly one of the two), checked to
    /// be a pinhole matrix (no skew, last row 0 0 1).
    fn intrinsic_matrix(&self, input: &str) -> Result<mmgrasp_geometry::Matrix3<f64>, SensorError> {
        let bad = |m: &str| SensorError::invalid(input, m);
        let named = [self.fx, self.fy, self.cx, self.cy];
        let m = match (&self.k, named) {
            (Some(k), [None, None, None, None]) => k.matrix(),
            (None, [Some(fx), Some(fy), Some(cx), Some(cy)]) => {
                mmgrasp_geometry::Matrix3::new(fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0)
            }
            (Some(_), _) => return Err(bad("give K or fx, fy, cx, cy, not both")),
            (None, _) => {
                return Err(bad(
                    "intrinsics: give all of fx, fy, cx (ppx), cy (ppy), or the 3x3 matrix K",
                ))
            }
        };
        let pinhole = m[(0, 1)].abs() < 1e-9
            && m[(1, 0)].abs() < 1e-9
            && m[(2, 0)].abs() < 1e-9
            && m[(2, 1)].abs() < 1e-9
            && (m[(2, 2)] - 1.0).abs() < 1e-9;
        if !pinhole {
            return Err(SensorError::invalid(
                input,
                format!("K = {:?} is not a pinhole matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (skew, or a transposed or projection matrix?)", m.transpose().as_slice()),
            ));
        }
        Ok(m)
    }

    /// Checks the file: positive focal lengths, the principal point inside the image, exactly one
    /// depth unit, zero distortion, a rigid hand-eye transform.
    pub fn check(&self, input: &str) -> Result<Camera, SensorError> {
        let bad = |m: String| SensorError::invalid(input, m);
        if self.width == 0 || self.height == 0 {
            return Err(bad(format!(
                "image size {}x{} must be positive",
                self.width, self.height
            )));
        }
        let k = Intrinsics::from_matrix(&self.intrinsic_matrix(input)?).map_err(bad)?;
        if !(0.0..=f64::from(self.width)).contains(&k.cx)
            || !(0.0..=f64::from(self.height)).contains(&k.cy)
        {
            return Err(bad(format!(
                "principal point ({}, {}) lies outside the {}x{} image: are width/height or cx/cy swapped?",
                k.cx, k.cy, self.width, self.height
            )));
        }
        let depth_scale = match (self.depth_scale, self.factor_depth) {
            (Some(s), None) => s,
            (None, Some(f)) if f > 0.0 => 1.0 / f,
            (None, Some(f)) => return Err(bad(format!("factor_depth {f} must be positive"))),
            (None, None) => {
                return Err(bad(
                    "no depth unit: give depth_scale (metres per unit, RealSense 0.001) or factor_depth (units per metre, GraspNet 1000)".into(),
                ))
            }
            (Some(_), Some(_)) => {
                return Err(bad("give depth_scale or factor_depth, not both (one is the other's inverse)".into()))
            }
        };
        if !(depth_scale.is_finite() && depth_scale > 0.0) {
            return Err(bad(format!(
                "depth scale {depth_scale} must be a positive number of metres per unit"
            )));
        }
        if let Some(c) = self.distortion.iter().find(|c| c.abs() > MAX_DISTORTION) {
            return Err(bad(format!(
                "distortion coefficient {c}: mmgrasp back-projects with a pinhole model; rectify the images (or align depth to a rectified stream) first"
            )));
        }
        let range = (
            self.min_depth_m.unwrap_or(0.0),
            self.max_depth_m.unwrap_or(f64::INFINITY),
        );
        if !(range.0 >= 0.0 && range.1 > range.0) {
            return Err(bad(format!("depth range {range:?} m is empty")));
        }
        let base_from_camera = self
            .base_from_camera
            .as_ref()
            .map(|m| BaseFromCamera::from_rows(input, m))
            .transpose()?;
        Ok(Camera {
            size: (self.width, self.height),
            intrinsics: k,
            factor_depth: self.factor_depth.unwrap_or(1.0 / depth_scale),
            depth_range: range,
            base_from_camera,
        })
    }
}

/// Reads a camera file (TOML, JSON or ROS camera_info YAML), not yet checked.
pub fn read_camera_file(path: &std::path::Path) -> Result<CameraFile, SensorError> {
    let bytes = crate::error::read_bounded(path, crate::limits::MAX_CONFIG_BYTES)?;
    let input = path.display().to_string();
    parse_camera_file(&input, crate::config::utf8(&input, &bytes)?)
}

/// Reads and checks a camera file (TOML, JSON or ROS camera_info YAML).
pub fn read_camera(path: &std::path::Path) -> Result<Camera, SensorError> {
    read_camera_file(path)?.check(&path.display().to_string())
}

/// Parses a camera file's text: TOML or JSON, or a ROS `camera_info` YAML
/// ([`crate::camera_info`], told apart by its `key: value` lines).
pub fn parse_camera_file(input: &str, text: &str) -> Result<CameraFile, SensorError> {
    if crate::camera_info::looks_like_yaml(text) {
        crate::camera_info::parse_camera_info(input, text)
    } else {
        crate::config::parse_config::<CameraFile>(input, text)
    }
}

/// Parses and checks a camera file's text (see [`parse_camera_file`]).
pub fn parse_camera(input: &str, text: &str) -> Result<Camera, SensorError> {
    parse_camera_file(input, text)?.check(input)
}

#[cfg(test)]
mod tests {
    use super::*;

    const D435: &str = "width = 640\nheight = 480\nfx = 615.0\nfy = 615.0\nppx = 320.0\nppy = 240.0\ndepth_scale = 0.001\n";

    #[test]
    fn realsense_toml_and_graspnet_json_read() {
        let c = parse_camera("cam.toml", D435).unwrap();
        assert_eq!(c.intrinsics.cx, 320.0);
        let j = r#"{"width": 1280, "height": 720, "fx": 927.17, "fy": 927.37, "cx": 651.32, "cy": 349.62, "factor_depth": 1000}"#;
        let g = parse_camera("cam.json", j).unwrap();
        assert_eq!(g.factor_depth, 1000.0);
        assert_eq!(parse_camera("cam.toml", D435).unwrap().factor_depth, 1000.0);
    }

    #[test]
    fn mistakes_are_named() {
        let e = parse_camera("cam.toml", &format!("{D435}fxx = 1\n")).unwrap_err();
        assert!(e.message.contains("unknown field `fxx`"), "{e}");
        let e = parse_camera("cam.toml", &D435.replace("depth_scale = 0.001\n", "")).unwrap_err();
        assert!(e.message.contains("no depth unit"), "{e}");
        let e = parse_camera("cam.toml", &D435.replace("ppx = 320.0", "ppx = 900.0")).unwrap_err();
        assert!(e.message.contains("outside"), "{e}");
        let e =
            parse_camera("cam.toml", &format!("{D435}coeffs = [0.1, 0, 0, 0, 0]\n")).unwrap_err();
        assert!(e.message.contains("rectify"), "{e}");
        let e = parse_camera("cam.toml", "width = 640\n").unwrap_err();
        assert!(e.message.contains("missing field"), "{e}");
        let e = parse_camera("cam.toml", &D435.replace("fy = 615.0\n", "")).unwrap_err();
        assert!(e.message.contains("give all of fx"), "{e}");
    }

    #[test]
    fn an_intrinsic_matrix_reads_as_rows_or_flat() {
        let base = "width = 640\nheight = 480\ndepth_scale = 0.001\n";
        let named = parse_camera("cam.toml", D435).unwrap();
        let rows = parse_camera(
            "cam.toml",
            &format!("{base}K = [[615.0, 0, 320.0], [0, 615.0, 240.0], [0, 0, 1]]\n"),
        )
        .unwrap();
        assert_eq!(rows.intrinsics, named.intrinsics);
        let ros = r#"{"image_width": 640, "image_height": 480, "k": [615.0, 0, 320.0, 0, 615.0, 240.0, 0, 0, 1], "depth_scale": 0.001}"#;
        assert_eq!(
            parse_camera("info.json", ros).unwrap().intrinsics,
            named.intrinsics
        );
        let e = parse_camera(
            "cam.toml",
            &format!("{base}K = [[615.0, 0, 0], [0, 615.0, 0], [320.0, 240.0, 1]]\n"),
        )
        .unwrap_err();
        assert!(e.message.contains("not a pinhole matrix"), "{e}");
        let e = parse_camera(
            "cam.toml",
            &format!("{D435}K = [615.0, 0, 320.0, 0, 615.0, 240.0, 0, 0, 1]\n"),
        )
        .unwrap_err();
        assert!(e.message.contains("not both"), "{e}");
    }
}
