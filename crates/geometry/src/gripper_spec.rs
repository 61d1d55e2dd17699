//! A user's parallel-jaw gripper: stroke, fingers and tool centre point, used alike by prediction
//! (grasps it cannot make are dropped), collision filtering (its fingers and palm) and output
//! (the pose of its TCP).

use serde::{Deserialize, Serialize};

use crate::grasp::Grasp;
use crate::gripper::GripperModel;

/// Widest GraspNet grasp label, m (the default stroke).
pub const GRASPNET_MAX_WIDTH_M: f64 = 0.1;

/// Which gripper axis the output pose calls the approach.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ApproachAxis {
    /// GraspNet's convention: x approach, y closing, z = x × y.
    #[default]
    X,
    /// The common robot-tool convention: z approach, y closing, x = y × z.
    Z,
}

/// The gripper, m. The defaults are GraspNet's evaluator gripper (fingers 1 cm thick and 2 cm
/// high, reaching 2 cm behind the grasp point, 10 cm stroke), TCP at the grasp point.
///
/// ```
/// use mmgrasp_geometry::gripper_spec::{ApproachAxis, GripperSpec};
/// use mmgrasp_geometry::{Grasp, Matrix3, Point3};
/// // A Robotiq-2F-85-sized gripper whose tool frame has z along the approach.
/// let robotiq = GripperSpec {
///     max_width_m: 0.085,
///     finger_length_m: Some(0.045),
///     approach_axis: ApproachAxis::Z,
///     ..GripperSpec::default()
/// };
/// robotiq.check().unwrap();
/// let wide = Grasp::new(Matrix3::identity(), Point3::origin(), 0.09, 0.02);
/// assert!(!robotiq.can_make(&wide));
/// // Its collision model: the palm 2.5 cm behind a grasp 2 cm deep.
/// let narrow = Grasp::new(Matrix3::identity(), Point3::origin(), 0.05, 0.02);
/// assert!((robotiq.model_for(&narrow).depth_base - 0.025).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GripperSpec {
    /// Widest opening, m: wider grasps are dropped.
    pub max_width_m: f64,
    /// Finger length from the palm face to the tip, m; `None`: GraspNet's model (the palm
    /// 2 cm behind the grasp point whatever the grasp's depth).
    pub finger_length_m: Option<f64>,
    /// Finger thickness along the closing axis (and the palm's along the approach), m.
    pub finger_width_m: f64,
    /// Finger extent along the third axis, m.
    pub finger_height_m: f64,
    /// Distance from the grasp point back along the approach to the robot's TCP, m: the TCP pose
    /// of the output is the grasp pose moved back by it.
    pub tcp_offset_m: f64,
    /// The approach axis of the output poses.
    pub approach_axis: ApproachAxis,
}

impl Default for GripperSpec {
    fn default() -> Self {
        let m = GripperModel::default();
        Self {
            max_width_m: GRASPNET_MAX_WIDTH_M,
            finger_length_m: None,
            finger_width_m: m.finger_width,
            finger_height_m: m.height,
            tcp_offset_m: 0.0,
            approach_axis: ApproachAxis::X,
        }
    }
}

impl GripperSpec {
    /// Checks the sizes are finite and positive (offset: finite).
    pub fn check(&self) -> Result<(), String> {
        let positive = [
            ("max_width_m", self.max_width_m),
            ("finger_width_m", self.finger_width_m),
            ("finger_height_m", self.finger_height_m),
        ];
        for (name, v) in positive
            .into_iter()
            .chain(self.finger_length_m.map(|l| ("finger_length_m", l)))
        {
            if !(v.is_finite() && v > 0.0 && v < 1.0) {
                return Err(format!("{name} = {v}: must be a positive length under 1 m"));
            }
        }
        if !self.tcp_offset_m.is_finite() || self.tcp_offset_m.abs() > 1.0 {
            return Err(format!(
                "tcp_offset_m = {}: must be a length under 1 m",
                self.tcp_offset_m
            ));
        }
        Ok(())
    }

    /// Whether this gripper can make `g`: its opening fits the stroke and its fingers reach the
    /// grasp's depth.
    pub fn can_make(&self, g: &Grasp) -> bool {
        g.width <= self.max_width_m && self.finger_length_m.is_none_or(|l| g.depth < l)
    }

    /// The collision model of this gripper for grasp `g` (the palm sits `finger_length` behind
    /// the fingertips at `g.depth`).
    pub fn model_for(&self, g: &Grasp) -> GripperModel {
        let base = GripperModel::default();
        GripperModel {
            height: self.finger_height_m,
            finger_width: self.finger_width_m,
            depth_base: self
                .finger_length_m
                .map_or(base.depth_base, |l| (l - g.depth).max(0.0)),
            empty_thresh: base.empty_thresh,
        }
    }

    /// How far from a grasp point this gripper's parts reach, m.
    pub fn reach_m(&self) -> f64 {
        let half = self.max_width_m / 2.0 + self.finger_width_m;
        let along = self.finger_length_m.unwrap_or(0.06) + self.finger_width_m;
        (half * half + along * along + self.finger_height_m * self.finger_height_m).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Point3};

    #[test]
    fn defaults_are_the_evaluator_gripper() {
        let g = Grasp::new(Matrix3::identity(), Point3::origin(), 0.05, 0.03);
        assert_eq!(
            GripperSpec::default().model_for(&g),
            GripperModel::default()
        );
        let short = GripperSpec {
            finger_length_m: Some(0.04),
            max_width_m: 0.085,
            ..Default::default()
        };
        assert!((short.model_for(&g).depth_base - 0.01).abs() < 1e-12);
        assert!(short.can_make(&g));
        assert!(!short.can_make(&Grasp::new(
            Matrix3::identity(),
            Point3::origin(),
            0.09,
            0.03
        )));
        assert!(GripperSpec {
            max_width_m: -1.0,
            ..Default::default()
        }
        .check()
        .is_err());
    }
}
