//! A candidate squared up to the object it closes on, from the observed points alone.
//!
//! The rotation head's angle bins are 15° apart and its grasp point is a surface point, so a
//! predicted grasp often closes across a box's corner or on the edge of an object's top: in the
//! simulation 31 % of the candidates on a correct object came up empty ("missed"), the fingers
//! closing on a diagonal or on nothing (docs/simulation.md). This refinement keeps the grasp's
//! place on the object along the fingers' height, stands it straight down when it is nearly so,
//! turns it about its approach to close across a side of the object's tightest rectangle seen
//! along the approach (a box's faces), centres it across, sets its width to the object's and
//! reaches as deep as it may. It offers its variants best first (deeper, straight down, either
//! way round); the caller checks them as it checks any candidate (collision, table, the arm) and
//! takes the first that passes (`mmgrasp_semantic::square_up`).

use crate::gripper::GripperModel;
use crate::views::DEPTHS_M;
use crate::{Grasp, Matrix3, Point3, Vector3};

/// Step of the turns about the approach searched for the object's tightest rectangle, rad (2°).
pub const TURN_STEP_RAD: f64 = std::f64::consts::PI / 90.0;
/// An approach within this angle of straight down is tried straight down too, rad (40°).
pub const TOP_DOWN_WITHIN_RAD: f64 = 0.698;
/// Width added to the extent of the object points between the fingers, m: the evaluator's
/// fingers have no clearance of their own (the gripper opens wider still before it closes).
pub const WIDTH_PAD_M: f64 = 0.008;
/// Sides of the object's rectangle closer in width than this count as equal, m.
pub const SAME_WIDTH_M: f64 = 0.01;
/// Fewer object points than this decide nothing.
pub const MIN_POINTS: usize = 10;
/// The object's extent along an axis is taken between these quantiles of its points, so that a
/// few stray points (sensor noise, a neighbour's edge) do not widen it.
pub const EXTENT_QUANTILE: f64 = 0.02;

/// What the refinement may do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Refinement {
    /// Straight down (unit, the grasps' frame): the table's inward normal; None tries no tilt.
    pub down: Option<Vector3<f64>>,
    /// The widest grasp the gripper makes, m.
    pub max_width_m: f64,
    /// The fingers' size.
    pub gripper: GripperModel,
}

/// The `q` and `1 - q` quantiles of `v` (not empty).
fn spread(mut v: Vec<f64>, q: f64) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    let at = |f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
    (at(q), at(1.0 - q))
}

/// `s` refined on `object` about its own approach at each of `depths`: see [`square_up`].
fn square_about_approach(
    s: &Grasp,
    object: &[Point3<f64>],
    r: &Refinement,
    depths: &[f64],
) -> Vec<Option<Grasp>> {
    let x = s.approach();
    let (u, v) = (s.closing_axis(), x.cross(&s.closing_axis()));
    let rel: Vec<Vector3<f64>> = object.iter().map(|p| p - s.translation).collect();
    let along = |axis: &Vector3<f64>| -> (f64, f64) {
        spread(rel.iter().map(|d| d.dot(axis)).collect(), EXTENT_QUANTILE)
    };
    // The object's tightest rectangle seen along the approach (a box's faces; any for a round
    // object, where the first turn, the grasp's own, is kept).
    let steps = (std::f64::consts::FRAC_PI_2 / TURN_STEP_RAD).round() as usize;
    let axes = |k: usize| {
        let (sin, cos) = (k as f64 * TURN_STEP_RAD).sin_cos();
        (u * cos + v * sin, v * cos - u * sin)
    };
    let area = |k: usize| {
        let (a, b) = axes(k);
        let ((a0, a1), (b0, b1)) = (along(&a), along(&b));
        (a1 - a0) * (b1 - b0)
    };
    let Some((best, _)) = (0..steps)
        .map(|k| (k, area(k)))
        .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
    else {
        return vec![None; depths.len()];
    };
    let (a, b) = axes(best);
    let (ea, eb) = (along(&a), along(&b));
    // Close across the rectangle's narrower side (more room in the opening, a shorter lever), or
    // the one nearer the grasp's own closing axis where the two are about as wide (a round or
    // square object), if the gripper spans it; else across the other.
    let mut sides = [(a, b, ea, eb), (b, a, eb, ea)];
    let width = |e: (f64, f64)| e.1 - e.0;
    if (width(ea) - width(eb)).abs() < SAME_WIDTH_M {
        sides.sort_by(|p, q| q.0.dot(&u).abs().total_cmp(&p.0.dot(&u).abs()));
    } else {
        sides.sort_by(|p, q| width(p.2).total_cmp(&width(q.2)));
    }
    let h = r.gripper.height / 2.0;
    // What does not depend on the depth, per side the gripper spans: the closing and third axes,
    // the place along the fingers' height (where the grasp was, inside the object) and along the
    // approach (the nearest object point across the rectangle there).
    let placed: Vec<(Vector3<f64>, Vector3<f64>, f64, f64)> = sides
        .iter()
        .filter(|(_, _, ec, _)| width(*ec) + WIDTH_PAD_M <= r.max_width_m)
        .filter_map(|&(closing, third, (c0, c1), (t0, t1))| {
            let w = if t1 - t0 > 2.0 * h {
                0f64.clamp(t0 + h, t1 - h)
            } else {
                (t0 + t1) / 2.0
            };
            let top = rel
                .iter()
                .filter(|d| (d.dot(&third) - w).abs() < h)
                .filter(|d| d.dot(&closing) >= c0 && d.dot(&closing) <= c1)
                .map(|d| d.dot(&x))
                .fold(f64::INFINITY, f64::min);
            top.is_finite().then_some((closing, third, w, top))
        })
        .collect();
    let at_depth = |depth: f64| {
        placed.iter().find_map(|&(closing, third, w, top)| {
            // The fingers must clear every object point between them along their length, strays
            // included: the width is their whole extent across (not the trimmed rectangle's).
            let (lo, hi) = rel
                .iter()
                .filter(|d| (d.dot(&third) - w).abs() < h)
                .filter(|d| {
                    let a = d.dot(&x) - top;
                    a > -r.gripper.depth_base && a < depth
                })
                .map(|d| d.dot(&closing))
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), c| {
                    (lo.min(c), hi.max(c))
                });
            let width = hi - lo + WIDTH_PAD_M;
            if !width.is_finite() || width > r.max_width_m {
                return None;
            }
            let closing = closing.normalize();
            Some(Grasp {
                rotation: Matrix3::from_columns(&[x, closing, x.cross(&closing)]),
                translation: s.translation + closing * ((lo + hi) / 2.0) + third * w + x * top,
                width,
                depth,
                ..*s
            })
        })
    };
    depths.iter().map(|&d| at_depth(d)).collect()
}

/// `g` (the frame of `object`, m) squared up to `object`'s points: turned about its approach to
/// close across a side of their tightest rectangle seen along it (the narrower the gripper spans;
/// of two about as wide, the one nearer its own closing axis), kept where it was along the
/// fingers' height, its grasp point moved along the approach to the nearest object point between
/// the fingers, centred on and as wide as the object points between them plus [`WIDTH_PAD_M`]. With `refinement.down` set and the approach
/// within [`TOP_DOWN_WITHIN_RAD`] of it, the straight-down grasp at the same point is preferred.
/// None when `object` has fewer than [`MIN_POINTS`] points or is too wide for the gripper either
/// way. The depth is the deepest of [`DEPTHS_M`] (see [`square_ups`] for the others); the score is
/// kept.
pub fn square_up(g: &Grasp, object: &[Point3<f64>], refinement: &Refinement) -> Option<Grasp> {
    square_ups(g, object, refinement).into_iter().next()
}

/// Every squared-up grasp [`square_up`] considers, preferred first: at each of GraspNet's depths,
/// deepest first, straight down (where the approach is near it), then about the grasp's own
/// approach, each also turned half a turn about its approach (the same grasp, the wrist on the
/// other side). A caller whose checks reject the first can take the next.
pub fn square_ups(g: &Grasp, object: &[Point3<f64>], refinement: &Refinement) -> Vec<Grasp> {
    if object.len() < MIN_POINTS {
        return Vec::new();
    }
    let mut starts = Vec::with_capacity(2);
    if let Some(down) = refinement.down {
        if g.approach().angle(&down) <= TOP_DOWN_WITHIN_RAD {
            let y = g.closing_axis();
            if let Some(y) = (y - down * y.dot(&down)).try_normalize(1e-9) {
                let r = Matrix3::from_columns(&[down, y, down.cross(&y)]);
                starts.push(Grasp { rotation: r, ..*g });
            }
        }
    }
    starts.push(*g);
    // Deepest first: fingertips that stop above a round object's widest line squeeze it out
    // (a marker lying on the table, taken from above 1 cm deep, came up empty); the caller's
    // table check turns down those that reach the table.
    let depths: Vec<f64> = DEPTHS_M.iter().rev().copied().collect();
    let each: Vec<Vec<Option<Grasp>>> = starts
        .iter()
        .map(|s| square_about_approach(s, object, refinement, &depths))
        .collect();
    // A parallel jaw closes alike turned half a turn about its approach, but the arm's wrist then
    // sits on the other side: where it would touch a neighbour in one, it may not in the other.
    let flipped = |g: Grasp| {
        let mut r = g.rotation;
        r.set_column(1, &-g.rotation.column(1));
        r.set_column(2, &-g.rotation.column(2));
        Grasp { rotation: r, ..g }
    };
    (0..depths.len())
        .flat_map(|i| each.iter().filter_map(move |e| e[i]))
        .flat_map(|g| [g, flipped(g)])
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Rotation3;

    /// A box's top, `sx` × `sy` m at height `h` (z up), turned `yaw` about z, on a 2 mm grid, and
    /// its sides down to the table.
    fn box_points(sx: f64, sy: f64, h: f64, yaw: f64) -> Vec<Point3<f64>> {
        let r = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
        let mut pts = Vec::new();
        let n = |s: f64| (s / 0.002).round() as i32;
        for i in 0..=n(sx) {
            for j in 0..=n(sy) {
                let (x, y) = (
                    f64::from(i) * 0.002 - sx / 2.0,
                    f64::from(j) * 0.002 - sy / 2.0,
                );
                pts.push(r * Point3::new(x, y, h));
                if i == 0 || j == 0 || i == n(sx) || j == n(sy) {
                    for k in 0..n(h) {
                        pts.push(r * Point3::new(x, y, f64::from(k) * 0.002));
                    }
                }
            }
        }
        pts
    }

    fn refinement() -> Refinement {
        Refinement {
            down: Some(-Vector3::z()),
            max_width_m: 0.1,
            gripper: GripperModel::default(),
        }
    }

    /// A top-down grasp (approach -z) closing along `closing` (horizontal) at `at`.
    fn top_down(closing: Vector3<f64>, at: Point3<f64>, width: f64) -> Grasp {
        let x = -Vector3::z();
        let y = closing.normalize();
        Grasp::new(Matrix3::from_columns(&[x, y, x.cross(&y)]), at, width, 0.02)
    }

    #[test]
    fn a_diagonal_grasp_on_a_box_is_turned_square_and_centred() {
        // A 4 × 8 cm box 6 cm high, turned 30°: its narrow side is 4 cm along (cos 30°, sin 30°).
        let yaw = 30f64.to_radians();
        let pts = box_points(0.04, 0.08, 0.06, yaw);
        let g = top_down(
            Vector3::new(1.0, 1.0, 0.0),
            Point3::new(0.008, -0.004, 0.06),
            0.07,
        );
        let s = square_up(&g, &pts, &refinement()).unwrap();
        let narrow = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
        let turn = s.closing_axis().dot(&narrow).abs().acos().to_degrees();
        assert!(turn < 5.1, "closing {turn:.1}° off the narrow side");
        assert!(
            (s.width - (0.04 + WIDTH_PAD_M)).abs() < 0.003,
            "width {}",
            s.width
        );
        // Centred across the narrow side, still on the top, the approach straight down.
        let off = (s.translation - Point3::new(0.0, 0.0, 0.06)).dot(&narrow);
        assert!(off.abs() < 0.002, "off centre {off}");
        assert!((s.translation.z - 0.06).abs() < 1e-9);
        assert!((s.approach() + Vector3::z()).norm() < 1e-9);
        assert_eq!((s.depth, s.score), (0.04, g.score));
    }

    #[test]
    fn a_tilted_grasp_near_vertical_is_stood_up() {
        let pts = box_points(0.04, 0.08, 0.06, 0.0);
        let tilt = Rotation3::from_axis_angle(&Vector3::y_axis(), 0.4);
        let g = top_down(Vector3::x(), Point3::new(0.0, 0.0, 0.06), 0.06);
        let tilted = Grasp {
            rotation: tilt.matrix() * g.rotation,
            ..g
        };
        let s = square_up(&tilted, &pts, &refinement()).unwrap();
        assert!((s.approach() + Vector3::z()).norm() < 1e-9);
        // Without "down", the tilt stays.
        let kept = square_up(
            &tilted,
            &pts,
            &Refinement {
                down: None,
                ..refinement()
            },
        )
        .unwrap();
        assert!((kept.approach() - tilted.approach()).norm() < 1e-9);
        // Every variant comes with its half-turn twin, the same jaw positions.
        let all = square_ups(&tilted, &pts, &refinement());
        assert_eq!(all.len() % 2, 0);
        for pair in all.chunks(2) {
            assert!((pair[1].closing_axis() + pair[0].closing_axis()).norm() < 1e-9);
            assert!((pair[1].approach() - pair[0].approach()).norm() < 1e-9);
            assert_eq!(pair[1].translation, pair[0].translation);
        }
    }

    #[test]
    fn too_few_points_or_too_wide_is_no_refinement() {
        let pts = box_points(0.04, 0.08, 0.06, 0.0);
        let g = top_down(Vector3::x(), Point3::new(0.0, 0.0, 0.06), 0.06);
        assert_eq!(square_up(&g, &pts[..MIN_POINTS - 1], &refinement()), None);
        let wide = box_points(0.12, 0.12, 0.06, 0.0);
        assert_eq!(square_up(&g, &wide, &refinement()), None);
    }

    #[test]
    fn a_long_object_is_grasped_across_where_the_grasp_was() {
        // A 2 × 16 cm bar 3 cm high along x; the grasp 5 cm from its middle, closing along it.
        let pts = box_points(0.16, 0.02, 0.03, 0.0);
        let g = top_down(Vector3::x(), Point3::new(0.05, 0.004, 0.03), 0.07);
        let s = square_up(&g, &pts, &refinement()).unwrap();
        assert!(
            s.closing_axis().y.abs() > 0.999,
            "closing {:?}",
            s.closing_axis()
        );
        assert!((s.translation.x - 0.05).abs() < 0.002 && s.translation.y.abs() < 0.002);
        assert!(
            (s.width - (0.02 + WIDTH_PAD_M)).abs() < 0.003,
            "width {}",
            s.width
        );
        // Past the end of the bar, the fingers move in to lie on it whole.
        let end = top_down(Vector3::x(), Point3::new(0.078, 0.0, 0.03), 0.07);
        let s = square_up(&end, &pts, &refinement()).unwrap();
        assert!(
            (s.translation.x - 0.07).abs() < 0.002,
            "at {:?}",
            s.translation
        );
    }
}
