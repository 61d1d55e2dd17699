//! The workspace box: only points inside it are grasped (in the camera or the base frame).

use mmgrasp_geometry::Point3;
use serde::{Deserialize, Serialize};

use crate::error::SensorError;
use crate::transform::BaseFromCamera;

/// Which frame a box or an output is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Frame {
    /// The camera's optical frame (OpenCV: x right, y down, z forward), m.
    #[default]
    Camera,
    /// The robot's base frame, through the hand-eye transform, m.
    Base,
}

/// An axis-aligned box, m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Workspace {
    /// Lower corner, m.
    pub min: [f64; 3],
    /// Upper corner, m.
    pub max: [f64; 3],
    /// The frame of the corners.
    #[serde(default)]
    pub frame: Frame,
}

impl Workspace {
    /// Parses `x0,y0,z0,x1,y1,z1` (camera frame; prefix `base:` for the base frame).
    ///
    /// ```
    /// use mmgrasp_sensor::{Frame, Workspace};
    /// let table = Workspace::parse("base:0.2,-0.4,-0.02,0.9,0.4,0.4")?;
    /// assert_eq!(table.frame, Frame::Base);
    /// assert!(Workspace::parse("0,0,0,1").is_err()); // 4 numbers: the error says 6 are needed
    /// # Ok::<(), mmgrasp_sensor::SensorError>(())
    /// ```
    pub fn parse(text: &str) -> Result<Self, SensorError> {
        let (frame, rest) = match text.strip_prefix("base:") {
            Some(r) => (Frame::Base, r),
            None => (Frame::Camera, text.strip_prefix("camera:").unwrap_or(text)),
        };
        let v: Vec<f64> = rest
            .split(',')
            .map(|s| s.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|e| {
                SensorError::format(
                    "workspace",
                    format!("{text:?}: {e}; expected x0,y0,z0,x1,y1,z1 in metres"),
                )
            })?;
        let [a, b, c, d, e, f] = v[..] else {
            return Err(SensorError::format(
                "workspace",
                format!(
                    "{text:?}: {} numbers, expected 6 (x0,y0,z0,x1,y1,z1)",
                    v.len()
                ),
            ));
        };
        let w = Self {
            min: [a, b, c],
            max: [d, e, f],
            frame,
        };
        w.check()?;
        Ok(w)
    }

    /// A box must be finite with `min < max` on every axis.
    pub fn check(&self) -> Result<(), SensorError> {
        let ok = (0..3).all(|i| {
            self.min[i].is_finite() && self.max[i].is_finite() && self.min[i] < self.max[i]
        });
        if ok {
            Ok(())
        } else {
            Err(SensorError::invalid(
                "workspace",
                format!("box {:?}..{:?} is empty or not finite", self.min, self.max),
            ))
        }
    }

    /// Whether a camera-frame point lies inside.
    pub fn contains(&self, p: &Point3<f64>, base: Option<&BaseFromCamera>) -> bool {
        let q = match (self.frame, base) {
            (Frame::Base, Some(t)) => t.0 * p,
            _ => *p,
        };
        (0..3).all(|i| q[i] >= self.min[i] && q[i] <= self.max[i])
    }

    /// The indices of camera-frame `points` inside; a base-frame box needs the hand-eye transform.
    pub fn select(
        &self,
        points: &[Point3<f64>],
        base: Option<&BaseFromCamera>,
    ) -> Result<Vec<usize>, SensorError> {
        if self.frame == Frame::Base && base.is_none() {
            return Err(SensorError::invalid(
                "workspace",
                "a base-frame box needs base_from_camera in the camera file",
            ));
        }
        let keep: Vec<usize> = (0..points.len())
            .filter(|&i| self.contains(&points[i], base))
            .collect();
        if keep.is_empty() {
            return Err(SensorError::invalid(
                "workspace",
                format!(
                    "no point of the {} lies inside the box {:?}..{:?} ({:?} frame)",
                    points.len(),
                    self.min,
                    self.max,
                    self.frame
                ),
            ));
        }
        Ok(keep)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_selects() {
        let w = Workspace::parse("-0.1,-0.1,0.3,0.1,0.1,0.8").unwrap();
        let pts = [Point3::new(0.0, 0.0, 0.5), Point3::new(0.0, 0.0, 1.5)];
        assert_eq!(w.select(&pts, None).unwrap(), vec![0]);
        assert!(Workspace::parse("1,2,3").is_err());
        assert!(Workspace::parse("0,0,0,0,1,1").is_err());
        let b = Workspace::parse("base:0,0,0,1,1,1").unwrap();
        assert!(b
            .select(&pts, None)
            .unwrap_err()
            .message
            .contains("base_from_camera"));
    }
}
