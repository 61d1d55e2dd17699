//! Is this a tabletop camera's view in metres, in the camera frame? Wrong units and wrong frames
//! give no error further on, only no grasps or grasps in the wrong place, so they are caught here
//! and answered with what to change.

use mmgrasp_geometry::Point3;

use crate::error::SensorError;

/// The median distance of a tabletop camera's readings lies in this range, m: such cameras see the
/// table at 0.2-2 m. Outside it the unit is wrong (or the camera is not looking at a table).
pub const PLAUSIBLE_MEDIAN_RANGE_M: (f64, f64) = (0.1, 4.0);

/// At least this share of a camera-frame cloud lies in front of the camera (z > 0).
pub const MIN_IN_FRONT_SHARE: f64 = 0.95;

/// Units that clouds and depth images come in, metres per unit, tried when the median is implausible.
pub const COMMON_UNITS: [(f64, &str); 5] = [
    (0.001, "millimetres (RealSense D4xx, GraspNet, Kinect)"),
    (0.000_25, "quarter millimetres (RealSense L515)"),
    (0.000_1, "0.1 mm (Zivid, Photoneo)"),
    (0.01, "centimetres"),
    (1.0, "metres"),
];

/// `"; the readings fit U1: NAME = s1, or U2: NAME = s2"` for the units in which a median `raw`
/// (in the given unit) would be plausible; empty when none fits.
pub fn units_that_fit(raw: f64, name: &str) -> String {
    let (lo, hi) = PLAUSIBLE_MEDIAN_RANGE_M;
    let fits: Vec<String> = COMMON_UNITS
        .iter()
        .filter(|(s, _)| (lo..=hi).contains(&(raw * s)))
        .map(|(s, unit)| format!("{unit}: {name} = {s}"))
        .collect();
    if fits.is_empty() {
        String::new()
    } else {
        format!("; the readings fit {}", fits.join(", or "))
    }
}

/// The median of `values` (not empty; the upper one of an even count).
pub fn median(mut values: Vec<f64>) -> f64 {
    let mid = values.len() / 2;
    *values.select_nth_unstable_by(mid, f64::total_cmp).1
}

/// Checks a finite, non-empty cloud given in the camera frame: its median distance from the camera
/// plausible in metres, and nearly all of it in front of the camera.
pub fn check_camera_cloud(input: &str, points: &[Point3<f64>]) -> Result<(), SensorError> {
    if points.is_empty() {
        return Ok(());
    }
    let range = median(points.iter().map(|p| p.coords.norm()).collect());
    let (lo, hi) = PLAUSIBLE_MEDIAN_RANGE_M;
    if !(lo..=hi).contains(&range) {
        return Err(SensorError::invalid(
            input,
            format!(
                "the median point is {range:.4} (metres?) from the camera, outside the plausible {lo}-{hi} m of a tabletop view: wrong unit{}; scale the points to metres",
                units_that_fit(range, "scale")
            ),
        ));
    }
    let in_front = points.iter().filter(|p| p.z > 0.0).count() as f64 / points.len() as f64;
    if in_front < MIN_IN_FRONT_SHARE {
        return Err(SensorError::invalid(
            input,
            format!(
                "only {:.0} % of the points lie in front of the camera (z > 0): clouds are read in the camera's optical frame (x right, y down, z forward; docs/frames.md). A cloud in a robot base frame (z up) must be mapped into the camera frame first (the inverse of base_from_camera)",
                100.0 * in_front
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A table 0.6 m in front of the camera, 40 cm square.
    fn table(scale: f64) -> Vec<Point3<f64>> {
        (0..400)
            .map(|i| {
                let (x, y) = (
                    f64::from(i % 20) * 0.02 - 0.2,
                    f64::from(i / 20) * 0.02 - 0.2,
                );
                Point3::new(x * scale, y * scale, 0.6 * scale)
            })
            .collect()
    }

    #[test]
    fn metres_in_the_camera_frame_pass() {
        check_camera_cloud("c", &table(1.0)).unwrap();
    }

    #[test]
    fn millimetres_are_named() {
        let e = check_camera_cloud("scan.ply", &table(1000.0)).unwrap_err();
        assert!(
            e.message.contains("wrong unit") && e.message.contains("scale = 0.001"),
            "{e}"
        );
        assert_eq!(e.input, "scan.ply");
    }

    #[test]
    fn a_base_frame_cloud_is_refused() {
        // The same table in a z-up base frame: z = 0 (with noise either side) under the robot.
        let base: Vec<Point3<f64>> = table(1.0)
            .iter()
            .enumerate()
            .map(|(i, p)| Point3::new(p.x + 0.5, p.y, if i % 2 == 0 { 0.001 } else { -0.001 }))
            .collect();
        let e = check_camera_cloud("c", &base).unwrap_err();
        assert!(e.message.contains("in front of the camera"), "{e}");
    }

    #[test]
    fn every_fitting_unit_is_offered() {
        // 6000 units: 6 m in mm (too far), 1.5 m in quarter mm, 0.6 m in 0.1 mm.
        let s = units_that_fit(6000.0, "depth_scale");
        assert!(
            !s.contains("= 0.001,") && s.contains("0.00025") && s.contains("0.0001"),
            "{s}"
        );
    }
}
