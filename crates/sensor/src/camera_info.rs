//! ROS `sensor_msgs/CameraInfo` as YAML, read into a [`CameraFile`]: the calibration file that
//! `camera_calibration` writes (`image_width`, `camera_matrix: {rows, cols, data}`,
//! `distortion_coefficients`, ...) and what `rostopic echo` / `ros2 topic echo` print (`width`,
//! `height`, `K` / `k`, `D` / `d`, `header`, `roi`, ...; a trailing `---` is fine).
//!
//! CameraInfo carries no depth unit. REP 118 fixes it: 16-bit depth images (16UC1) are millimetres,
//! so `depth_scale` defaults to 0.001; float depth (32FC1) is metres whatever the scale. mmgrasp's own
//! keys (`depth_scale`, `factor_depth`, `min_depth_m`, `max_depth_m`, `base_from_camera`) may be added
//! to the file. Binned or cropped streams (`binning_x` > 1, a region of interest smaller than the image)
//! are refused: the intrinsics then describe another image than the one sent.

use yaml_rust2::{Yaml, YamlLoader};

use crate::camera::{CameraFile, IntrinsicMatrix};
use crate::error::SensorError;

/// REP 118: a 16-bit depth image of a ROS driver holds millimetres.
pub const ROS_DEPTH_SCALE_M: f64 = 0.001;

/// Keys of CameraInfo (both spellings) and of the calibration file that carry nothing mmgrasp uses.
const IGNORED: [&str; 12] = [
    "header",
    "camera_name",
    "distortion_model",
    "R",
    "r",
    "P",
    "p",
    "rectification_matrix",
    "projection_matrix",
    "binning_x",
    "binning_y",
    "roi",
];

/// Whether `text` reads as YAML rather than TOML or JSON: its first line that is not blank, a
/// comment or a document marker is `key: value` (TOML writes `key = value`, JSON starts with `{`).
pub fn looks_like_yaml(text: &str) -> bool {
    let first = text.lines().map(str::trim).find(|l| {
        !l.is_empty() && !l.starts_with('#') && !l.starts_with("---") && !l.starts_with("%YAML")
    });
    first.is_some_and(|l| {
        let colon = l.find(':');
        let equals = l.find('=');
        !l.starts_with('{')
            && !l.starts_with('[')
            && colon.is_some_and(|c| equals.is_none_or(|e| c < e))
    })
}

/// Parses a CameraInfo YAML into the camera file it means (not yet checked: see [`CameraFile::check`]).
pub fn parse_camera_info(input: &str, text: &str) -> Result<CameraFile, SensorError> {
    let format = |m: String| SensorError::format(input, format!("YAML camera_info: {m}"));
    let docs = YamlLoader::load_from_str(text).map_err(|e| format(e.to_string()))?;
    let Some(Yaml::Hash(map)) = docs.into_iter().find(|d| !d.is_null()) else {
        return Err(format(
            "expected a mapping of keys (width, height, K, ...)".into(),
        ));
    };
    let mut file = CameraFile::empty();
    let mut k = None;
    for (key, value) in &map {
        let Some(key) = key.as_str() else {
            return Err(format(format!("key {key:?} is not a name")));
        };
        let number =
            |v: &Yaml| number(v).ok_or_else(|| format(format!("{key}: expected a number")));
        match key {
            "width" | "image_width" => file.width = size(input, key, value)?,
            "height" | "image_height" => file.height = size(input, key, value)?,
            "K" | "k" | "camera_matrix" => k = Some(matrix(input, key, value)?),
            "D" | "d" | "distortion_coefficients" => file.distortion = numbers(input, key, value)?,
            "depth_scale" => file.depth_scale = Some(number(value)?),
            "factor_depth" => file.factor_depth = Some(number(value)?),
            "min_depth_m" => file.min_depth_m = Some(number(value)?),
            "max_depth_m" => file.max_depth_m = Some(number(value)?),
            "base_from_camera" => file.base_from_camera = Some(rows4(input, value)?),
            "binning_x" | "binning_y" => {
                if value.as_i64().is_some_and(|b| b > 1) {
                    return Err(SensorError::invalid(
                        input,
                        format!("{key} = {value:?}: a binned stream; send the full-resolution image its K describes"),
                    ));
                }
            }
            "roi" => check_roi(input, value)?,
            _ if IGNORED.contains(&key) => {}
            _ => return Err(format(format!("unknown field `{key}`"))),
        }
    }
    for (name, value) in [("width", file.width), ("height", file.height)] {
        if value == 0 {
            return Err(format(format!(
                "missing field `{name}` (or `image_{name}`)"
            )));
        }
    }
    file.k = k;
    if file.depth_scale.is_none() && file.factor_depth.is_none() {
        file.depth_scale = Some(ROS_DEPTH_SCALE_M);
    }
    Ok(file)
}

fn number(v: &Yaml) -> Option<f64> {
    match v {
        Yaml::Real(_) => v.as_f64(),
        Yaml::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

fn numbers(input: &str, key: &str, v: &Yaml) -> Result<Vec<f64>, SensorError> {
    // The calibration file nests the values: `{rows: 3, cols: 3, data: [...]}`.
    let list = match v {
        Yaml::Hash(h) => h.get(&Yaml::String("data".into())).unwrap_or(&Yaml::Null),
        other => other,
    };
    let Yaml::Array(items) = list else {
        return Err(SensorError::format(
            input,
            format!("YAML camera_info: {key}: expected a list of numbers"),
        ));
    };
    items
        .iter()
        .map(|x| {
            number(x).ok_or_else(|| {
                SensorError::format(
                    input,
                    format!("YAML camera_info: {key}: {x:?} is not a number"),
                )
            })
        })
        .collect()
}

fn matrix(input: &str, key: &str, v: &Yaml) -> Result<IntrinsicMatrix, SensorError> {
    let values = numbers(input, key, v)?;
    let flat: [f64; 9] = values.as_slice().try_into().map_err(|_| {
        SensorError::format(
            input,
            format!(
                "YAML camera_info: {key}: expected 9 values (3x3 row-major), got {}",
                values.len()
            ),
        )
    })?;
    Ok(IntrinsicMatrix::Flat(flat))
}

fn size(input: &str, key: &str, v: &Yaml) -> Result<u32, SensorError> {
    v.as_i64()
        .and_then(|n| u32::try_from(n).ok())
        .ok_or_else(|| {
            SensorError::format(
                input,
                format!("YAML camera_info: {key}: expected a whole number of pixels"),
            )
        })
}

fn rows4(input: &str, v: &Yaml) -> Result<[[f64; 4]; 4], SensorError> {
    let bad = || {
        SensorError::format(
            input,
            "YAML camera_info: base_from_camera: expected 4 rows of 4 numbers",
        )
    };
    let Yaml::Array(rows) = v else {
        return Err(bad());
    };
    if rows.len() != 4 {
        return Err(bad());
    }
    let mut m = [[0.0; 4]; 4];
    for (i, row) in rows.iter().enumerate() {
        let r = numbers(input, "base_from_camera", row)?;
        m[i] = r.as_slice().try_into().map_err(|_| bad())?;
    }
    Ok(m)
}

/// A region of interest is fine when it is unset (all zero) or the whole image.
fn check_roi(input: &str, v: &Yaml) -> Result<(), SensorError> {
    let field = |name: &str| v[name].as_i64().unwrap_or(0);
    if field("x_offset") != 0 || field("y_offset") != 0 {
        return Err(SensorError::invalid(
            input,
            format!(
                "roi at ({}, {}): a cropped stream; send the full image its K describes",
                field("x_offset"),
                field("y_offset")
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::parse_camera;

    /// What `camera_calibration` writes (ost.yaml), for a 640x480 depth-aligned stream.
    const CALIBRATION: &str = "image_width: 640
image_height: 480
camera_name: camera
camera_matrix:
  rows: 3
  cols: 3
  data: [615.0, 0.0, 320.0, 0.0, 615.0, 240.0, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.0, 0.0, 0.0, 0.0, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [615.0, 0.0, 320.0, 0.0, 0.0, 615.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0]
";

    /// What `ros2 topic echo --once /camera/aligned_depth_to_color/camera_info` prints.
    const ECHO: &str = "header:
  stamp:
    sec: 1700000000
    nanosec: 5
  frame_id: camera_color_optical_frame
height: 480
width: 640
distortion_model: plumb_bob
d:
- 0.0
- 0.0
- 0.0
- 0.0
- 0.0
k:
- 615.0
- 0.0
- 320.0
- 0.0
- 615.0
- 240.0
- 0.0
- 0.0
- 1.0
r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
p: [615.0, 0.0, 320.0, 0.0, 0.0, 615.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0]
binning_x: 0
binning_y: 0
roi:
  x_offset: 0
  y_offset: 0
  height: 0
  width: 0
  do_rectify: false
---
";

    const D435: &str = "width = 640\nheight = 480\nfx = 615.0\nfy = 615.0\nppx = 320.0\nppy = 240.0\ndepth_scale = 0.001\n";

    #[test]
    fn calibration_files_and_topic_echoes_read_as_the_same_camera() {
        let toml = parse_camera("cam.toml", D435).unwrap();
        assert_eq!(parse_camera("ost.yaml", CALIBRATION).unwrap(), toml);
        assert_eq!(parse_camera("camera", ECHO).unwrap(), toml);
        // ROS 1 spells the matrices in capitals; mmgrasp's own keys may be added.
        let ros1 = ECHO.replace("\nk:", "\nK:").replace("\nd:", "\nD:");
        let with_scale = ros1.replace("---\n", "depth_scale: 0.00025\n");
        let c = parse_camera("info.yaml", &with_scale).unwrap();
        assert_eq!(c.intrinsics, toml.intrinsics);
        assert_eq!(c.factor_depth, 4000.0);
    }

    #[test]
    fn yaml_is_told_from_toml_and_json() {
        assert!(looks_like_yaml(CALIBRATION) && looks_like_yaml(ECHO));
        assert!(looks_like_yaml("# a comment\n---\nwidth: 640\n"));
        assert!(!looks_like_yaml(D435));
        assert!(!looks_like_yaml("{\"width\": 640}"));
        assert!(!looks_like_yaml("url = \"a:b\"\n"));
    }

    #[test]
    fn what_mmgrasp_cannot_use_is_named() {
        let e = parse_camera(
            "c.yaml",
            &CALIBRATION.replace("0.0, 0.0, 0.0, 0.0, 0.0]", "0.1, 0.0, 0.0, 0.0, 0.0]"),
        )
        .unwrap_err();
        assert!(e.message.contains("rectify"), "{e}");
        let e = parse_camera("c.yaml", &ECHO.replace("binning_x: 0", "binning_x: 2")).unwrap_err();
        assert!(e.message.contains("binned"), "{e}");
        let e = parse_camera("c.yaml", &ECHO.replace("x_offset: 0", "x_offset: 16")).unwrap_err();
        assert!(e.message.contains("cropped"), "{e}");
        let e = parse_camera("c.yaml", &format!("{CALIBRATION}fxx: 1\n")).unwrap_err();
        assert!(e.message.contains("unknown field `fxx`"), "{e}");
        let e = parse_camera(
            "c.yaml",
            &CALIBRATION.replace(", 0.0, 0.0, 1.0]\ndistortion_model", "]\ndistortion_model"),
        )
        .unwrap_err();
        assert!(e.message.contains("expected 9 values"), "{e}");
        let e = parse_camera("c.yaml", "width: [\n").unwrap_err();
        assert!(e.message.contains("YAML camera_info"), "{e}");
    }
}
