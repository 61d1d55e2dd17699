//! Grasps from below the support: a grasp whose approach (the direction the gripper travels into
//! the grasp, GraspNet's rotation column 0) points up out of the table plane would bring the hand up
//! through the table. Such grasps are refused by angle: the angle between the approach and straight
//! down into the table (the plane's normal reversed) may be at most a limit, 90° by default
//! (horizontal approaches allowed, anything rising refused).

use crate::workspace::Plane;
use crate::Grasp;

/// Default largest angle between a grasp's approach and straight down into the table, degrees.
pub const DEFAULT_MAX_APPROACH_DEG: f64 = 90.0;

/// The angle between `grasp`'s approach and straight down into `table`, degrees (0: from directly
/// above; 90: parallel to the table; 180: from directly below).
pub fn approach_angle_deg(grasp: &Grasp, table: &Plane) -> f64 {
    let a = grasp.approach();
    let down = -table.normal.into_inner();
    let cos = (a.dot(&down) / a.norm().max(f64::MIN_POSITIVE)).clamp(-1.0, 1.0);
    cos.acos().to_degrees()
}

/// Whether `grasp` approaches within `max_deg` of straight down into `table`.
pub fn within_approach_cone(grasp: &Grasp, table: &Plane, max_deg: f64) -> bool {
    approach_angle_deg(grasp, table) <= max_deg
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::views::approach_to_rotation;
    use nalgebra::{Point3, Unit, Vector3};

    fn grasp_along(approach: Vector3<f64>) -> Grasp {
        Grasp::new(
            approach_to_rotation(&approach.normalize(), 0.0),
            Point3::new(0.0, 0.0, 0.5),
            0.05,
            0.02,
        )
    }

    #[test]
    fn angles_from_above_level_and_below() {
        // Camera looking down +z at a table whose normal points back at the camera (-z).
        let table = Plane {
            normal: Unit::new_normalize(Vector3::new(0.0, 0.0, -1.0)),
            offset: -0.6,
        };
        let down = grasp_along(Vector3::z());
        let level = grasp_along(Vector3::x());
        let up = grasp_along(Vector3::new(0.0, 0.3, -1.0));
        assert!(approach_angle_deg(&down, &table) < 1e-6);
        assert!((approach_angle_deg(&level, &table) - 90.0).abs() < 1e-6);
        assert!(approach_angle_deg(&up, &table) > 150.0);
        assert!(within_approach_cone(
            &down,
            &table,
            DEFAULT_MAX_APPROACH_DEG
        ));
        assert!(within_approach_cone(
            &level,
            &table,
            DEFAULT_MAX_APPROACH_DEG
        ));
        assert!(!within_approach_cone(&up, &table, DEFAULT_MAX_APPROACH_DEG));
        // A 45° cone refuses the level grasp too.
        assert!(!within_approach_cone(&level, &table, 45.0));
    }
}
