//! Fingers clear of the table: a parallel-jaw gripper opens wider than the grasp before it closes,
//! and its fingers reach back from the fingertips towards the palm. A grasp whose open fingers come
//! down to the support cannot be executed (a real arm, and `mmgrasp sim`, stops it), however well
//! it holds in the evaluator's model, whose fingers are only as far apart as the grasp's width.
//! This is the check that drops such a grasp, or picks a shallower depth that clears.

use crate::gripper_spec::GripperSpec;
use crate::workspace::Plane;
use crate::Grasp;

/// How much wider than the grasp's width the gripper opens before it closes, m (what the
/// simulator's controller does, as most real ones).
pub const OPENING_MARGIN_M: f64 = 0.02;
/// The lowest point of the open fingers must stay this far above the table, m.
pub const MIN_HEIGHT_M: f64 = 0.005;
/// Finger length from the palm face to the tip, m (the simulator's gripper; the evaluator's model
/// has no fixed length).
pub const FINGER_LENGTH_M: f64 = 0.06;

/// The open fingers' boxes and how far above the table they must stay.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TableClearance {
    /// The support, camera frame (normal towards the camera).
    pub table: Plane,
    /// Opening beyond the grasp's width, m.
    pub opening_margin_m: f64,
    /// Widest opening, m.
    pub max_opening_m: f64,
    /// Required height of the fingers' lowest point above the table, m.
    pub min_height_m: f64,
    /// Finger length (palm face to tip), thickness along the closing axis, extent along the third
    /// axis, m.
    pub finger_length_m: f64,
    pub finger_thickness_m: f64,
    pub finger_height_m: f64,
}

impl TableClearance {
    /// The defaults for `table`: the default gripper's stroke and fingers ([`GripperSpec`]: 10 cm,
    /// 1 cm thick, 2 cm high, as the simulator's) [`FINGER_LENGTH_M`] long, opened
    /// [`OPENING_MARGIN_M`] wider, [`MIN_HEIGHT_M`] above the table.
    pub fn new(table: Plane) -> Self {
        let spec = GripperSpec::default();
        Self {
            table,
            opening_margin_m: OPENING_MARGIN_M,
            max_opening_m: spec.max_width_m,
            min_height_m: MIN_HEIGHT_M,
            finger_length_m: FINGER_LENGTH_M,
            finger_thickness_m: spec.finger_width_m,
            finger_height_m: spec.finger_height_m,
        }
    }

    /// Height above the table of the lowest corner of the open fingers of `g` (both fingers,
    /// from the palm face at `depth - finger_length` to the tips at `depth` along the approach),
    /// m; negative below the table.
    pub fn lowest_height(&self, g: &Grasp) -> f64 {
        let n = self.table.normal.into_inner();
        // Heights change linearly over each finger box, so the lowest is at one of its corners.
        let [ax, ay, az] = [0, 1, 2].map(|c| g.rotation.column(c).dot(&n));
        let half = (g.width + self.opening_margin_m).min(self.max_opening_m) / 2.0;
        let centre = self.table.height(&g.translation);
        let along = [g.depth - self.finger_length_m, g.depth].map(|x| x * ax);
        let across = [
            -half - self.finger_thickness_m,
            -half,
            half,
            half + self.finger_thickness_m,
        ]
        .map(|y| y * ay);
        let up = [-0.5, 0.5].map(|s| s * self.finger_height_m * az);
        let lowest = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
        centre + lowest(&along) + lowest(&across) + lowest(&up)
    }

    /// Whether the open fingers of `g` stay [`Self::min_height_m`] above the table.
    pub fn clears(&self, g: &Grasp) -> bool {
        self.lowest_height(g) >= self.min_height_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::views::approach_to_rotation;
    use nalgebra::{Point3, Unit, Vector3};

    /// A camera 0.6 m above a table, looking straight down (+z into the table).
    fn table() -> Plane {
        Plane {
            normal: Unit::new_normalize(Vector3::new(0.0, 0.0, -1.0)),
            offset: -0.6,
        }
    }

    fn top_down(height_above_table: f64, width: f64, depth: f64) -> Grasp {
        Grasp::new(
            approach_to_rotation(&Vector3::z(), 0.0),
            Point3::new(0.0, 0.0, 0.6 - height_above_table),
            width,
            depth,
        )
    }

    #[test]
    fn a_top_down_grasp_clears_by_its_height_less_its_depth() {
        let c = TableClearance::new(table());
        // Grasp point 4 cm up, fingertips 3 cm ahead: the tips are 1 cm above the table.
        let g = top_down(0.04, 0.03, 0.03);
        assert!((c.lowest_height(&g) - 0.01).abs() < 1e-9);
        assert!(c.clears(&g));
        // 2 cm up with the same depth: 1 cm into the table.
        let low = top_down(0.02, 0.03, 0.03);
        assert!((c.lowest_height(&low) + 0.01).abs() < 1e-9);
        assert!(!c.clears(&low));
    }

    #[test]
    fn a_level_grasp_is_limited_by_its_opening() {
        let c = TableClearance::new(table());
        // Level approach, closing axis vertical: the lower jaw sits width/2 + margin/2 + thickness
        // below the grasp point.
        let r = nalgebra::Matrix3::from_columns(&[Vector3::x(), Vector3::z(), -Vector3::y()]);
        let g = Grasp::new(r, Point3::new(0.0, 0.0, 0.6 - 0.05), 0.04, 0.02);
        let expect = 0.05 - (0.04 + OPENING_MARGIN_M) / 2.0 - 0.01;
        assert!((c.lowest_height(&g) - expect).abs() < 1e-9);
    }
}
