//! What the camera shows between a grasp's fingers: the observed object points in the region the
//! closing fingers sweep, and how they would meet the pads. The geometric branch's score is
//! GraspNet's label quality (force closure on the whole mesh); in the simulation a candidate on
//! the right object often still comes up empty, most on boxes, drills, bowls and mugs, where the
//! fingers close across an edge or on a sliver of the side (docs/simulation.md, 2026-12-24,
//! twenty-ninth session). These measures, read from one view, are the inputs of the hold model
//! that ranks candidates for execution (`mmgrasp_semantic::hold`).

use nalgebra::{Point3, Vector3};

use crate::gripper_spec::GripperSpec;
use crate::table_clearance::{FINGER_LENGTH_M, OPENING_MARGIN_M};
use crate::workspace::Plane;
use crate::Grasp;

/// Points within this distance of the outermost point on a side, along the closing axis, are where
/// that side's pad lands, m.
pub const PAD_BAND_M: f64 = 0.006;
/// Fewer points than this between the fingers leave the span and pads undefined (zeros).
pub const MIN_POINTS: usize = 3;

/// Number of measures in [`GripFeatures::as_array`].
pub const GRIP_FEATURES: usize = 16;

/// A grasp's measures (lengths in m; gripper frame: x approach, y closing, z height, the
/// fingertips at `x = depth`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GripFeatures {
    /// The geometric branch's score.
    pub score: f64,
    /// How straight down the approach is: `−approach · up` (1 = from above).
    pub down: f64,
    /// `|closing axis · up|` (0 = the fingers close level).
    pub closing_tilt: f64,
    pub depth: f64,
    pub width: f64,
    /// `ln(1 + n)` of the points between the opened fingers.
    pub log_points: f64,
    /// Span of those points along the closing axis, and that span over the width.
    pub span: f64,
    pub fill: f64,
    /// Their extremes along the approach, and the difference.
    pub x_max: f64,
    pub x_min: f64,
    pub x_span: f64,
    /// The smaller side's pad: `ln(1 + n)` of its points, and their extents along x and z.
    pub log_pad_points: f64,
    pub pad_x: f64,
    pub pad_z: f64,
    /// How far the points' mid-span lies off the grasp centre along the closing axis.
    pub off_centre: f64,
    /// Height of the grasp point above the table.
    pub height: f64,
}

impl GripFeatures {
    /// The measures of `g` among `points` (object points, the table removed; the grasp's frame),
    /// `table` giving "up" (its normal) and heights; the fingers are the default gripper's
    /// ([`GripperSpec`], the simulator's: 2 cm along the height axis).
    pub fn of(g: &Grasp, points: &[Point3<f64>], table: &Plane) -> Self {
        let finger_height = GripperSpec::default().finger_height_m;
        let up: Vector3<f64> = table.normal.into_inner();
        let (approach, closing) = (g.approach(), g.closing_axis());
        let height_axis = approach.cross(&closing);
        let half_open = g.width / 2.0 + OPENING_MARGIN_M / 2.0;
        let inside: Vec<[f64; 3]> = points
            .iter()
            .map(|p| {
                let r = p - g.translation;
                [r.dot(&approach), r.dot(&closing), r.dot(&height_axis)]
            })
            .filter(|[x, y, z]| {
                z.abs() < finger_height / 2.0
                    && *x > g.depth - FINGER_LENGTH_M
                    && *x < g.depth
                    && y.abs() < half_open
            })
            .collect();
        let mut f = Self {
            score: g.score,
            down: -approach.dot(&up),
            closing_tilt: closing.dot(&up).abs(),
            depth: g.depth,
            width: g.width,
            log_points: (inside.len() as f64).ln_1p(),
            height: table.height(&g.translation),
            ..Self::default()
        };
        if inside.len() < MIN_POINTS {
            return f;
        }
        let range = |k: usize, pts: &[[f64; 3]]| {
            pts.iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                    (lo.min(p[k]), hi.max(p[k]))
                })
        };
        let (y_lo, y_hi) = range(1, &inside);
        let (x_lo, x_hi) = range(0, &inside);
        f.span = y_hi - y_lo;
        f.fill = f.span / g.width.max(1e-3);
        f.x_max = x_hi;
        f.x_min = x_lo;
        f.x_span = x_hi - x_lo;
        f.off_centre = ((y_hi + y_lo) / 2.0).abs();
        let pad = |on_side: &dyn Fn(f64) -> bool| -> (usize, f64, f64) {
            let pts: Vec<[f64; 3]> = inside.iter().copied().filter(|p| on_side(p[1])).collect();
            let ((a, b), (c, d)) = (range(0, &pts), range(2, &pts));
            (pts.len(), b - a, d - c)
        };
        let hi = pad(&|y| y > y_hi - PAD_BAND_M);
        let lo = pad(&|y| y < y_lo + PAD_BAND_M);
        f.log_pad_points = (hi.0.min(lo.0) as f64).ln_1p();
        f.pad_x = hi.1.min(lo.1);
        f.pad_z = hi.2.min(lo.2);
        f
    }

    /// The measures in a fixed order (the hold model's inputs).
    pub fn as_array(&self) -> [f64; GRIP_FEATURES] {
        [
            self.score,
            self.down,
            self.closing_tilt,
            self.depth,
            self.width,
            self.log_points,
            self.span,
            self.fill,
            self.x_max,
            self.x_min,
            self.x_span,
            self.log_pad_points,
            self.pad_x,
            self.pad_z,
            self.off_centre,
            self.height,
        ]
    }

    /// The names of [`Self::as_array`]'s entries, in order.
    pub const NAMES: [&'static str; GRIP_FEATURES] = [
        "score",
        "down",
        "closing_tilt",
        "depth",
        "width",
        "log_points",
        "span",
        "fill",
        "x_max",
        "x_min",
        "x_span",
        "log_pad_points",
        "pad_x",
        "pad_z",
        "off_centre",
        "height",
    ];
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Unit};

    /// A 4 cm cube standing on the table (z up, the table at z = 0), its top and sides on a 2 mm
    /// grid (the faces a camera above and to the side would see).
    fn cube() -> Vec<Point3<f64>> {
        let mut pts = Vec::new();
        let n = 20;
        for i in 0..=n {
            for j in 0..=n {
                let (a, b) = (
                    -0.02 + 0.04 * f64::from(i) / f64::from(n),
                    0.04 * f64::from(j) / f64::from(n),
                );
                pts.push(Point3::new(a, -0.02, b));
                pts.push(Point3::new(a, 0.02, b));
                pts.push(Point3::new(-0.02 + b, a, 0.04));
            }
        }
        pts
    }

    fn table() -> Plane {
        Plane {
            normal: Unit::new_normalize(Vector3::z()),
            offset: 0.0,
        }
    }

    /// Straight down onto the cube's top centre, closing along `closing`, 2 cm deep.
    fn top_down(closing: Vector3<f64>) -> Grasp {
        let down = -Vector3::z();
        Grasp::new(
            Matrix3::from_columns(&[down, closing, down.cross(&closing)]),
            Point3::new(0.0, 0.0, 0.04),
            0.05,
            0.02,
        )
    }

    #[test]
    fn a_grasp_across_two_faces_meets_full_pads_and_one_across_an_edge_does_not() {
        let square = GripFeatures::of(&top_down(Vector3::y()), &cube(), &table());
        assert!((square.down - 1.0).abs() < 1e-12);
        assert!(square.closing_tilt < 1e-12);
        // The fingers close across the cube's 4 cm and meet both faces over their whole height.
        assert!((square.span - 0.04).abs() < 1e-9, "{square:?}");
        assert!((square.fill - 0.8).abs() < 1e-6);
        assert!(
            (square.pad_z - GripperSpec::default().finger_height_m).abs() < 0.0041,
            "{square:?}"
        );
        assert!(square.pad_x > 0.015, "{square:?}");
        assert!(square.off_centre < 1e-9);
        assert!((square.height - 0.04).abs() < 1e-12);
        // Turned 45°, the fingers meet the cube's vertical edges: the pads' bands hold the edges
        // and the top's corners, narrower along z, and the span reaches the diagonal.
        let diagonal = Vector3::new(1.0, 1.0, 0.0).normalize();
        let edge = GripFeatures::of(&top_down(diagonal), &cube(), &table());
        assert!(edge.pad_z < 0.8 * square.pad_z, "{edge:?}");
        assert!((edge.span - 0.04 * 2f64.sqrt()).abs() < 1e-9, "{edge:?}");
    }

    #[test]
    fn a_grasp_over_nothing_has_no_span() {
        let mut g = top_down(Vector3::y());
        g.translation = Point3::new(0.5, 0.5, 0.04);
        let f = GripFeatures::of(&g, &cube(), &table());
        assert_eq!(f.log_points, 0.0);
        assert_eq!((f.span, f.pad_x, f.pad_z), (0.0, 0.0, 0.0));
        assert_eq!(f.as_array().len(), GripFeatures::NAMES.len());
    }
}
