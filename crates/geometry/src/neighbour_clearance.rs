//! Approaches that keep clear of the neighbours. The evaluator's gripper check
//! ([`crate::gripper`]) looks at the closed grasp only, and only 2 cm of finger behind the grasp
//! point. A real gripper comes down along its approach, opened wider than the grasp, with full-length
//! fingers and a palm as wide as its stroke: a tall neighbour beside the target, or one a few
//! millimetres from where a finger lands, is pushed aside even when the grasp itself passes. In the
//! simulation, of the neighbours moved by first attempts that lifted the right object, half had
//! moved before the lift, on the gripper's approach or closing (docs/simulation.md, 2026-12-24,
//! twenty-fifth session).
//!
//! This is the swept volume of the open gripper, grown by a margin, against points of other objects.

use nalgebra::Point3;

use crate::gripper_spec::GripperSpec;
use crate::table_clearance::{FINGER_LENGTH_M, OPENING_MARGIN_M};
use crate::Grasp;

/// How far back along the approach the gripper comes from, m (the simulator's pre-grasp distance).
pub const SWEEP_M: f64 = 0.2;
/// Palm thickness along the approach behind the fingers' base, and its extent along the height
/// axis, m (the simulator's gripper).
pub const PALM_THICKNESS_M: f64 = 0.02;
pub const PALM_HEIGHT_M: f64 = 0.02;

/// The open gripper swept along its approach (gripper frame, [`crate::gripper`]: x approach, y
/// closing, z height; the fingertips at `x = depth`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ApproachSweep {
    /// Opening beyond the grasp's width, and the widest opening, m.
    pub opening_margin_m: f64,
    pub max_opening_m: f64,
    /// Finger length (palm face to tip), thickness along y and extent along z, m.
    pub finger_length_m: f64,
    pub finger_thickness_m: f64,
    pub finger_height_m: f64,
    /// Palm thickness along x and extent along z, m; along y it spans the whole stroke and both
    /// fingers.
    pub palm_thickness_m: f64,
    pub palm_height_m: f64,
    /// Distance the gripper travels along its approach to the grasp, m.
    pub sweep_m: f64,
}

impl Default for ApproachSweep {
    /// The default gripper ([`GripperSpec`]) with the simulator's fingers, palm and approach.
    fn default() -> Self {
        let spec = GripperSpec::default();
        Self {
            opening_margin_m: OPENING_MARGIN_M,
            max_opening_m: spec.max_width_m,
            finger_length_m: FINGER_LENGTH_M,
            finger_thickness_m: spec.finger_width_m,
            finger_height_m: spec.finger_height_m,
            palm_thickness_m: PALM_THICKNESS_M,
            palm_height_m: PALM_HEIGHT_M,
            sweep_m: SWEEP_M,
        }
    }
}

impl ApproachSweep {
    /// Whether some point of `points` (the grasp's frame) lies within `margin_m` of the gripper
    /// of `g` on its way in: the open fingers swept from [`Self::sweep_m`] back to the grasp, the
    /// space between them at the grasp (what closes on it), and the palm swept behind them.
    pub fn crowds(&self, g: &Grasp, points: &[Point3<f64>], margin_m: f64) -> bool {
        let half_open = (g.width + self.opening_margin_m).min(self.max_opening_m) / 2.0;
        let outer = half_open + self.finger_thickness_m + margin_m;
        let palm_outer = self.max_opening_m / 2.0 + self.finger_thickness_m + margin_m;
        let base = g.depth - self.finger_length_m;
        // Along x: the fingers from their base swept back to their tips; the palm behind.
        let fingers = (base - self.sweep_m - margin_m, g.depth + margin_m);
        let palm = (
            base - self.palm_thickness_m - self.sweep_m - margin_m,
            base + margin_m,
        );
        let within = |v: f64, (lo, hi): (f64, f64)| v >= lo && v <= hi;
        let r = g.rotation;
        points.iter().any(|p| {
            let q = p - g.translation;
            let [x, y, z] = [0, 1, 2].map(|c| r.column(c).dot(&q));
            let (y, z) = (y.abs(), z.abs());
            let finger_z = z <= self.finger_height_m / 2.0 + margin_m;
            // Between the fingers at the grasp, or in a finger's path.
            let closing = within(x, (base - margin_m, g.depth + margin_m)) && y <= outer;
            let finger = within(x, fingers) && y >= half_open - margin_m && y <= outer;
            let in_palm =
                within(x, palm) && y <= palm_outer && z <= self.palm_height_m / 2.0 + margin_m;
            (finger_z && (closing || finger)) || in_palm
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};

    /// Straight down (-z) onto a point 5 cm above the table, closing along x.
    fn top_down() -> Grasp {
        let x = -Vector3::z();
        let y = Vector3::x();
        Grasp::new(
            Matrix3::from_columns(&[x, y, x.cross(&y)]),
            Point3::new(0.0, 0.0, 0.05),
            0.04,
            0.02,
        )
    }

    #[test]
    fn a_neighbour_beside_a_finger_crowds_and_one_beyond_the_margin_does_not() {
        let s = ApproachSweep::default();
        let g = top_down();
        // The finger's outer face: half the opening (3 cm) plus its thickness, 4 cm out along x.
        let at = |x: f64, z: f64| vec![Point3::new(x, 0.0, z)];
        assert!(s.crowds(&g, &at(0.035, 0.04), 0.0), "inside the finger");
        assert!(!s.crowds(&g, &at(0.043, 0.04), 0.0));
        assert!(s.crowds(&g, &at(0.043, 0.04), 0.005), "3 mm off the finger");
        assert!(!s.crowds(&g, &at(0.05, 0.04), 0.005) && s.crowds(&g, &at(0.05, 0.04), 0.02));
        assert!(!s.crowds(&g, &at(0.07, 0.04), 0.02));
        // The evaluator's model stops 2 cm behind the grasp point; the swept finger goes on up.
        assert!(s.crowds(&g, &at(0.035, 0.2), 0.0), "a tall neighbour");
        // Along the height axis (y here) beyond the finger's 1 cm but within the margin.
        let side = vec![Point3::new(0.035, 0.013, 0.04)];
        assert!(!s.crowds(&g, &side, 0.0) && s.crowds(&g, &side, 0.005));
    }

    #[test]
    fn the_palm_spans_the_stroke_and_what_lies_between_the_fingers_is_caught() {
        let s = ApproachSweep::default();
        let g = top_down();
        // Base of the fingers: 4 cm above the grasp point (depth 2 cm, fingers 6 cm); the palm
        // spans |x| up to 6 cm across whatever the opening, 1 cm along y.
        let palm = vec![Point3::new(0.055, 0.0, 0.05 + 0.05)];
        assert!(s.crowds(&g, &palm, 0.0));
        let outside_palm = vec![Point3::new(0.055, 0.015, 0.05 + 0.05)];
        assert!(!s.crowds(&g, &outside_palm, 0.0));
        // Between the fingers at the grasp: closed on.
        assert!(s.crowds(&g, &[Point3::new(0.0, 0.0, 0.04)], 0.0));
        // Below the fingertips (2 cm past the grasp point, 3 cm above the table): clear.
        assert!(!s.crowds(&g, &[Point3::new(0.0, 0.0, 0.02)], 0.0));
    }
}
