//! The parallel-jaw gripper model of the GraspNet evaluator and its collision / emptiness check.
//!
//! In the gripper frame (x approach, y closing, z height; origin at the grasp point) the gripper is
//! three boxes: two fingers of `finger_width` reaching from `x = -depth_base` to `x = depth` just
//! outside `|y| = width/2`, and a palm of thickness `finger_width` behind them. A grasp fails when any
//! scene point lies inside a finger or the palm, or when fewer than `empty_thresh` points lie between
//! the fingers. All inequalities are strict, except the inner region's `|y| <= width/2`.

use nalgebra::{Matrix3, Point3};

use crate::grasp::Grasp;
use crate::workspace::Plane;

/// The evaluator's gripper geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperModel {
    /// Finger extent along z, m (the evaluator fixes it, whatever the grasp's height column says).
    pub height: f64,
    /// Finger thickness along y and palm thickness along x, m.
    pub finger_width: f64,
    /// Length of finger behind the grasp point, m (the palm sits behind it).
    pub depth_base: f64,
    /// Minimum number of scene points between the fingers.
    pub empty_thresh: usize,
}

impl Default for GripperModel {
    /// graspnetAPI's `collision_detection`: height 0.02, finger width 0.01, depth base 0.02, 10 points.
    fn default() -> Self {
        Self {
            height: 0.02,
            finger_width: 0.01,
            depth_base: 0.02,
            empty_thresh: 10,
        }
    }
}

/// Outcome of the collision / emptiness check for one grasp.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GraspCheck {
    /// A scene point inside a finger or the palm.
    pub collision: bool,
    /// Fewer than `empty_thresh` points between the fingers.
    pub empty: bool,
}

impl GraspCheck {
    /// The grasp fails the check either way.
    pub fn failed(&self) -> bool {
        self.collision || self.empty
    }
}

impl GripperModel {
    /// Height above `table` of the lowest point of this model's fingers and palm at `grasp`, m
    /// (negative: below the table). The evaluator checks the model against its table too, where the
    /// camera often saw no table under the fingers; and every corner of the fingers' and palm's
    /// bounding box belongs to one of them, so the lowest corner of that box is the lowest point.
    pub fn lowest_height(&self, grasp: &Grasp, table: &Plane) -> f64 {
        let n = table.normal.into_inner();
        let [ax, ay, az] = [0, 1, 2].map(|c| grasp.rotation.column(c).dot(&n));
        let palm_back = -(self.depth_base + self.finger_width);
        let y_out = grasp.width / 2.0 + self.finger_width;
        table.height(&grasp.translation) + (palm_back * ax).min(grasp.depth * ax)
            - y_out * ay.abs()
            - self.height / 2.0 * az.abs()
    }

    /// Checks one grasp against scene points (same frame as the grasp).
    pub fn check(&self, grasp: &Grasp, points: &[Point3<f64>]) -> GraspCheck {
        let r: Matrix3<f64> = grasp.rotation;
        let t = grasp.translation;
        let (w, d) = (grasp.width, grasp.depth);
        let half_h = self.height / 2.0;
        let (y_in, y_out) = (w / 2.0, w / 2.0 + self.finger_width);
        let palm_back = -(self.depth_base + self.finger_width);
        let mut collision = false;
        let mut inner = 0usize;
        for p in points {
            let q = p - t;
            // Row vector times R, as numpy's `(p - t) @ R`.
            let x = q.x * r[(0, 0)] + q.y * r[(1, 0)] + q.z * r[(2, 0)];
            let y = q.x * r[(0, 1)] + q.y * r[(1, 1)] + q.z * r[(2, 1)];
            let z = q.x * r[(0, 2)] + q.y * r[(1, 2)] + q.z * r[(2, 2)];
            if !(z > -half_h && z < half_h) {
                continue;
            }
            let along_fingers = x > -self.depth_base && x < d;
            let left = y > -y_out && y < -y_in;
            let right = y < y_out && y > y_in;
            let in_finger = along_fingers && (left || right);
            let in_palm = x > palm_back && x < -self.depth_base && y > -y_out && y < y_out;
            if in_finger || in_palm {
                collision = true;
            } else if along_fingers && y >= -y_in && y <= y_in {
                inner += 1;
            }
        }
        GraspCheck {
            collision,
            empty: inner < self.empty_thresh,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Unit, Vector3};

    #[test]
    fn lowest_height_is_the_lowest_point_of_the_fingers_and_palm() {
        // Table z = 0 (normal +z); a top-down grasp (approach -z) 5 cm above it, 3 cm deep: the
        // fingertips 2 cm above the table, the finger's 1 cm thickness and 2 cm height horizontal.
        let table = Plane {
            normal: Unit::new_normalize(Vector3::z()),
            offset: 0.0,
        };
        let r = Matrix3::from_columns(&[-Vector3::z(), Vector3::y(), Vector3::x()]);
        let g = Grasp::new(r, Point3::new(0.0, 0.0, 0.05), 0.06, 0.03);
        let m = GripperModel::default();
        assert!((m.lowest_height(&g, &table) - 0.02).abs() < 1e-12);
        // Level approach, closing axis vertical: the lower finger's outer face at 5 - 3 - 1 cm, and
        // the grasp's depth does not matter.
        let side = Matrix3::from_columns(&[Vector3::x(), Vector3::z(), Vector3::y()]);
        for depth in [0.01, 0.04] {
            let g = Grasp::new(side, Point3::new(0.0, 0.0, 0.05), 0.06, depth);
            assert!((m.lowest_height(&g, &table) - 0.01).abs() < 1e-12);
        }
        // Brute force over points of the boxes' surfaces for a tilted grasp.
        let tilted = crate::views::approach_to_rotation(&Vector3::new(0.3, -0.2, -1.0), 0.7);
        let g = Grasp::new(tilted, Point3::new(0.0, 0.0, 0.08), 0.05, 0.02);
        let mut lowest = f64::INFINITY;
        let y_out = 0.025 + m.finger_width;
        for i in 0..=20 {
            for j in 0..=20 {
                for k in [-1.0, 1.0] {
                    let x = -(m.depth_base + m.finger_width)
                        + (0.02 + m.depth_base + m.finger_width) * i as f64 / 20.0;
                    let y = -y_out + 2.0 * y_out * j as f64 / 20.0;
                    let in_finger = y.abs() >= 0.025 || x <= -m.depth_base;
                    if !in_finger {
                        continue;
                    }
                    let p = g.translation + g.rotation * Vector3::new(x, y, k * m.height / 2.0);
                    lowest = lowest.min(table.height(&p));
                }
            }
        }
        assert!((m.lowest_height(&g, &table) - lowest).abs() < 1e-9);
    }

    /// A top-down grasp at the origin: approach +z, closing along +y.
    fn top_down(width: f64, depth: f64) -> Grasp {
        let r = Matrix3::from_columns(&[Vector3::z(), Vector3::y(), -Vector3::x()]);
        Grasp::new(r, Point3::origin(), width, depth)
    }

    /// Points filling a block `[lo, hi]` (gripper-free frame = world here) on a 2 mm grid.
    fn block(lo: [f64; 3], hi: [f64; 3]) -> Vec<Point3<f64>> {
        let mut v = Vec::new();
        let n = |a: usize| ((hi[a] - lo[a]) / 0.002).round() as usize;
        for i in 0..=n(0) {
            for j in 0..=n(1) {
                for k in 0..=n(2) {
                    v.push(Point3::new(
                        lo[0] + 0.002 * i as f64,
                        lo[1] + 0.002 * j as f64,
                        lo[2] + 0.002 * k as f64,
                    ));
                }
            }
        }
        v
    }

    #[test]
    fn the_four_cases() {
        let m = GripperModel::default();
        // An object 4 cm wide in y, from z = 0.001 to 0.05 below the grasp point.
        let obj = block([-0.01, -0.02, 0.001], [0.01, 0.02, 0.05]);
        let good = m.check(&top_down(0.06, 0.02), &obj);
        assert_eq!(
            good,
            GraspCheck {
                collision: false,
                empty: false
            }
        );
        let narrow = m.check(&top_down(0.03, 0.02), &obj);
        assert!(narrow.collision && !narrow.empty);
        // Grasp point 3 cm inside the object: the palm (x in (-0.03, -0.02)) meets it.
        let mut deep = top_down(0.06, 0.02);
        deep.translation.z = 0.045;
        assert!(m.check(&deep, &obj).collision);
        // Grasp 5 cm above the object: nothing between the fingers.
        let mut above = top_down(0.06, 0.02);
        above.translation.z = -0.05;
        assert_eq!(
            m.check(&above, &obj),
            GraspCheck {
                collision: false,
                empty: true
            }
        );
    }

    #[test]
    fn boundaries_are_strict() {
        let m = GripperModel {
            empty_thresh: 1,
            ..GripperModel::default()
        };
        let g = top_down(0.04, 0.02);
        // Exactly on the inner finger face |y| = w/2: inner, not collision.
        let on_face = [Point3::new(0.0, 0.02, 0.01)];
        assert_eq!(
            m.check(&g, &on_face),
            GraspCheck {
                collision: false,
                empty: false
            }
        );
        // Exactly at the finger tip x = depth: neither.
        let tip = [Point3::new(0.0, 0.025, 0.02)];
        assert_eq!(
            m.check(&g, &tip),
            GraspCheck {
                collision: false,
                empty: true
            }
        );
        // Just inside the finger.
        let inside = [Point3::new(0.0, 0.025, 0.019)];
        assert!(m.check(&g, &inside).collision);
        // Just past the height limit |z_gripper| = 0.01 (world x here).
        let high = [Point3::new(0.01, 0.025, 0.01)];
        assert!(!m.check(&g, &high).collision);
    }
}
