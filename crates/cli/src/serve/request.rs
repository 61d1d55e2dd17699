//! A `POST /v1/grasps` body as a [`PredictRequest`]: multipart form data (files as they come off
//! the sensor) or JSON (points inline).

use mmgrasp_data::image::parse_label;
use mmgrasp_geometry::gripper_spec::GripperSpec;
use mmgrasp_geometry::Point3;
use mmgrasp_sensor::cloud::parse_cloud;
use mmgrasp_sensor::rgbd::decode_images;
use mmgrasp_sensor::{BaseFromCamera, Frame, NonFinite, PointCloud, SensorError, Workspace};
use serde::Deserialize;

use crate::service::{PredictRequest, Scene, DEFAULT_TOP_K};

/// Longest instruction accepted, characters.
pub const MAX_INSTRUCTION_CHARS: usize = 500;
/// Most grasps an answer may ask for.
pub const MAX_TOP_K: usize = 1000;

/// The `options` part (multipart) or field (JSON); every key optional, unknown keys refused.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Options {
    /// Only grasp inside this box.
    pub workspace: Option<Workspace>,
    /// Frame of the answer.
    pub frame: Frame,
    /// The gripper.
    pub gripper: GripperSpec,
    /// Grasps in the answer (default 50).
    pub top_k: Option<usize>,
    /// Drop NaN / Inf points instead of refusing the cloud.
    pub drop_non_finite: bool,
    /// Seed of the point sampling.
    pub seed: u64,
    /// Drop grasps whose gripper meets the cloud (default true).
    pub collision_filter: Option<bool>,
    /// Largest angle between a grasp's approach and straight down into the found table, degrees
    /// (default 90: nothing approaching from below the table).
    pub max_approach_deg: Option<f64>,
    /// The hand-eye transform for a cloud (an RGB-D camera file carries its own).
    pub base_from_camera: Option<[[f64; 4]; 4]>,
    /// Return the cloud (at most [`super::MAX_RETURNED_POINTS`], camera frame) for viewers.
    pub include_cloud: bool,
    /// Return the picture (PNG, base64).
    pub include_picture: bool,
    /// With a `segmentation` part: at most this many grasps per object.
    pub per_object: Option<usize>,
}

/// A JSON request body.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JsonBody {
    /// Points, camera frame, m.
    pub points: Vec<[f64; 3]>,
    /// Per-point RGB, optional: integers 0-255, or floats (0-1 as Open3D keeps them when every
    /// value is at most 1, else 0-255 as numpy's `tolist()` gives them); see [`json_colors`].
    #[serde(default)]
    pub colors: Option<Vec<[serde_json::Number; 3]>>,
    /// An instruction (needs an RGB-D request).
    #[serde(default)]
    pub instruction: Option<String>,
    /// Options.
    #[serde(default)]
    pub options: Options,
}

/// The parts of a multipart body, as they arrived.
#[derive(Debug, Default)]
pub struct Parts {
    /// `cloud`: a PLY / PCD / `.npy` file.
    pub cloud: Option<Vec<u8>>,
    /// `depth`: a 16-bit PNG.
    pub depth: Option<Vec<u8>>,
    /// `rgb`: an 8-bit PNG registered to the depth.
    pub rgb: Option<Vec<u8>>,
    /// `mask`: an 8-bit PNG.
    pub mask: Option<Vec<u8>>,
    /// `segmentation`: an 8-bit label PNG registered to the depth (0 = background).
    pub segmentation: Option<Vec<u8>>,
    /// `camera`: the camera file (TOML / JSON text).
    pub camera: Option<Vec<u8>>,
    /// `instruction`: text.
    pub instruction: Option<Vec<u8>>,
    /// `options`: JSON.
    pub options: Option<Vec<u8>>,
}

/// The multipart part names.
pub const PART_NAMES: [&str; 8] = [
    "cloud",
    "depth",
    "rgb",
    "mask",
    "segmentation",
    "camera",
    "instruction",
    "options",
];

impl Parts {
    /// Stores a part; an unknown or repeated name is an error naming it.
    pub fn put(&mut self, name: &str, bytes: Vec<u8>) -> Result<(), SensorError> {
        let slot = match name {
            "cloud" => &mut self.cloud,
            "depth" => &mut self.depth,
            "rgb" => &mut self.rgb,
            "mask" => &mut self.mask,
            "segmentation" => &mut self.segmentation,
            "camera" => &mut self.camera,
            "instruction" => &mut self.instruction,
            "options" => &mut self.options,
            other => {
                return Err(SensorError::format(
                    "body",
                    format!("unknown part {other:?}: expected one of {PART_NAMES:?}"),
                ))
            }
        };
        if slot.is_some() {
            return Err(SensorError::format(
                "body",
                format!("part {name:?} given twice"),
            ));
        }
        *slot = Some(bytes);
        Ok(())
    }
}

fn text(name: &str, bytes: &[u8]) -> Result<String, SensorError> {
    String::from_utf8(bytes.to_vec()).map_err(|_| SensorError::format(name, "not UTF-8 text"))
}

/// Checks an instruction's text: not over [`MAX_INSTRUCTION_CHARS`], no control characters.
pub fn check_instruction(s: &str) -> Result<String, SensorError> {
    if s.chars().count() > MAX_INSTRUCTION_CHARS {
        return Err(SensorError::too_large(
            "instruction",
            format!(
                "{} characters, over the {MAX_INSTRUCTION_CHARS}-character limit",
                s.chars().count()
            ),
        ));
    }
    if let Some(c) = s.chars().find(|c| c.is_control() && !c.is_whitespace()) {
        return Err(SensorError::invalid(
            "instruction",
            format!("holds the control character {c:?}"),
        ));
    }
    Ok(s.to_string())
}

/// Applies the options to a request.
pub fn apply(options: &Options, mut req: PredictRequest) -> Result<PredictRequest, SensorError> {
    req.workspace = options.workspace;
    req.frame = options.frame;
    req.gripper = options.gripper;
    let top_k = options.top_k.unwrap_or(DEFAULT_TOP_K);
    if top_k > MAX_TOP_K {
        return Err(SensorError::invalid(
            "options.top_k",
            format!("{top_k} is over {MAX_TOP_K}"),
        ));
    }
    req.top_k = top_k;
    req.non_finite = if options.drop_non_finite {
        NonFinite::Drop
    } else {
        NonFinite::Reject
    };
    req.seed = options.seed;
    req.per_object = options.per_object;
    req.collision_filter = options.collision_filter.unwrap_or(true);
    if let Some(a) = options.max_approach_deg {
        req.max_approach_deg = a;
    }
    if let Some(m) = &options.base_from_camera {
        req.base_from_camera = Some(BaseFromCamera::from_rows("options.base_from_camera", m)?);
    }
    Ok(req)
}

/// The request of a multipart body.
pub fn from_parts(p: &Parts) -> Result<(PredictRequest, Options), SensorError> {
    let options: Options = match &p.options {
        Some(b) => serde_json::from_slice(b)
            .map_err(|e| SensorError::format("options", format!("JSON: {e}")))?,
        None => Options::default(),
    };
    let scene = match (&p.cloud, &p.depth) {
        (Some(c), None) => {
            if p.rgb.is_some() || p.mask.is_some() || p.segmentation.is_some() {
                return Err(SensorError::invalid(
                    "body",
                    "rgb, mask and segmentation go with depth, not with cloud",
                ));
            }
            Scene::Cloud(parse_cloud("cloud", c)?)
        }
        (None, Some(d)) => {
            let cam = p.camera.as_ref().ok_or_else(|| {
                SensorError::invalid(
                    "camera",
                    "a depth image needs the camera part (intrinsics and depth unit)",
                )
            })?;
            let images = decode_images(d, p.rgb.as_deref(), p.mask.as_deref())?;
            // A camera file (TOML, JSON, camera_info YAML), or GraspNet's camK.npy (depth in mm).
            let camera = if mmgrasp_sensor::depth_npy::is_npy(cam) {
                let k = mmgrasp_sensor::rgbd_folder::parse_k_npy("camera", cam)?;
                let size = (images.depth.width, images.depth.height);
                mmgrasp_sensor::rgbd_folder::camera_from_k("camera", k, size)?
            } else {
                mmgrasp_sensor::camera::parse_camera("camera", &text("camera", cam)?)?
            };
            Scene::Rgbd { images, camera }
        }
        (Some(_), Some(_)) => {
            return Err(SensorError::invalid(
                "body",
                "give cloud or depth, not both",
            ))
        }
        (None, None) => {
            return Err(SensorError::invalid(
                "body",
                "no scene: give a cloud part, or depth + camera parts",
            ))
        }
    };
    let mut req = apply(&options, PredictRequest::new(scene))?;
    req.segmentation = p
        .segmentation
        .as_deref()
        .map(|b| parse_label(b).map_err(|e| SensorError::decode("segmentation", e)))
        .transpose()?;
    req.instruction = p
        .instruction
        .as_ref()
        .map(|b| text("instruction", b).and_then(|s| check_instruction(&s)))
        .transpose()?;
    Ok((req, options))
}

/// Colours as JSON numbers to 8-bit RGB. Integers are 0-255. Floats are 0-1 (Open3D's
/// `colors`) when no value exceeds 1, else 0-255 (numpy's `tolist()` of a float array); a 0-255
/// float cloud whose every value is at most 1 (all but black) would be read as 0-1.
pub fn json_colors(c: &[[serde_json::Number; 3]]) -> Result<Vec<[u8; 3]>, SensorError> {
    let value = |i: usize, n: &serde_json::Number| {
        n.as_f64()
            .filter(|v| v.is_finite() && *v >= 0.0)
            .ok_or_else(|| {
                SensorError::invalid(
                    "colors",
                    format!("colour {i}: {n} is not a non-negative number"),
                )
            })
    };
    let floats = c.iter().flatten().any(serde_json::Number::is_f64);
    let mut max = 0.0f64;
    for (i, rgb) in c.iter().enumerate() {
        for n in rgb {
            max = max.max(value(i, n)?);
        }
    }
    let scale = if floats && max <= 1.0 { 255.0 } else { 1.0 };
    c.iter()
        .enumerate()
        .map(|(i, rgb)| {
            let mut out = [0u8; 3];
            for (o, n) in out.iter_mut().zip(rgb) {
                let v = (value(i, n)? * scale).round();
                if v > 255.0 {
                    return Err(SensorError::invalid(
                        "colors",
                        format!("colour {i}: {n} is over 255 (give 0-255, or floats 0-1)"),
                    ));
                }
                *o = v as u8;
            }
            Ok(out)
        })
        .collect()
}

/// The request of a JSON body.
pub fn from_json(b: JsonBody) -> Result<(PredictRequest, Options), SensorError> {
    if let Some(c) = &b.colors {
        if c.len() != b.points.len() {
            return Err(SensorError::invalid(
                "colors",
                format!("{} colours for {} points", c.len(), b.points.len()),
            ));
        }
    }
    let cloud = PointCloud {
        points: b
            .points
            .iter()
            .map(|p| Point3::new(p[0], p[1], p[2]))
            .collect(),
        colors: b.colors.as_deref().map(json_colors).transpose()?,
    };
    let mut req = apply(&b.options, PredictRequest::new(Scene::Cloud(cloud)))?;
    req.instruction = b
        .instruction
        .as_deref()
        .map(check_instruction)
        .transpose()?;
    Ok((req, b.options))
}

#[cfg(test)]
mod tests {
    use super::json_colors;

    fn parse(json: &str) -> Result<Vec<[u8; 3]>, String> {
        let c: Vec<[serde_json::Number; 3]> = serde_json::from_str(json).unwrap();
        json_colors(&c).map_err(|e| e.message)
    }

    #[test]
    fn colours_as_integers_unit_floats_or_byte_floats() {
        assert_eq!(parse("[[255, 0, 1]]").unwrap(), vec![[255, 0, 1]]);
        // Open3D: 0-1 floats.
        assert_eq!(
            parse("[[1.0, 0.5, 0.0], [0.2, 0.2, 0.2]]").unwrap(),
            vec![[255, 128, 0], [51, 51, 51]]
        );
        // numpy's tolist() of a 0-255 float array.
        assert_eq!(parse("[[255.0, 12.0, 0.0]]").unwrap(), vec![[255, 12, 0]]);
        assert!(parse("[[256, 0, 0]]").unwrap_err().contains("over 255"));
        assert!(parse("[[0, -1, 0]]").unwrap_err().contains("colour 0"));
    }
}
