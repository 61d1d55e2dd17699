//! Jaw contacts on an SDF: dex-net's `close_fingers` / `find_contact` / `Contact3D`.
//!
//! Each jaw starts at `center ± (width/2)·axis` and marches toward the centre in samples half a voxel
//! apart; the first sample with `|sdf| < resolution·√2/2` is refined by a quadratic fit through three
//! neighbouring samples, and the contact normal comes from a plane fitted to nearby surface samples.

use nalgebra::{Point3, Unit, Vector3};

use crate::sdf::{GridPoint, Sdf};

/// Line-of-action samples per voxel (dex-net `Grasp.samples_per_grid`).
const SAMPLES_PER_GRID: f64 = 2.0;
/// A line of action has at least this many samples.
const MIN_LINE_SAMPLES: usize = 3;
/// The refined zero crossing must lie within this many grid units of its first sample.
const ZERO_CROSSING_EPS: f64 = 1.0;
/// Quadratic coefficient below which dex-net rejects a zero crossing (the "planar" quirk).
const PLANAR_COEFF: f64 = 1e-10;
/// Roots farther than this along the fit are ignored, grid units.
const MAX_ROOT_T: f64 = 10.0;

/// Choices where the official code has a quirk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ContactOptions {
    /// Official: a quadratic fit with `|a| < 1e-10` (an exactly planar SDF) yields no contact, so
    /// squarely antipodal grasps on analytic flat faces fail. `false` falls back to the linear root.
    pub reject_planar_zero_crossing: bool,
}

impl Default for ContactOptions {
    fn default() -> Self {
        Self {
            reject_planar_zero_crossing: true,
        }
    }
}

/// A jaw contact in the object frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Contact point, m.
    pub point: Point3<f64>,
    /// Outward surface normal (unit).
    pub normal: Unit<Vector3<f64>>,
    /// Direction the jaw travelled (unit).
    pub in_direction: Unit<Vector3<f64>>,
}

/// Closes both jaws of a grasp (object frame: jaw centre, closing axis, opening width in m).
/// `None` when either jaw finds no contact.
pub fn close_jaws(
    sdf: &Sdf,
    center: &Point3<f64>,
    axis: &Unit<Vector3<f64>>,
    width: f64,
    options: ContactOptions,
) -> Option<(Contact, Contact)> {
    let num_samples = (SAMPLES_PER_GRID * sdf.length_to_grid(width) / 2.0) as usize;
    let g1 = center - (width / 2.0) * axis.into_inner();
    let g2 = center + (width / 2.0) * axis.into_inner();
    let line1 = line_of_action(sdf, &g1, &axis.into_inner(), width, num_samples);
    let line2 = line_of_action(sdf, &g2, &-axis.into_inner(), width, num_samples);
    let c1 = find_contact(sdf, &line1, options)?;
    let c2 = find_contact(sdf, &line2, options)?;
    Some((c1, c2))
}

/// Grid points a jaw passes from `start` along `dir` over `width/2` (numpy `linspace` spacing).
fn line_of_action(
    sdf: &Sdf,
    start: &Point3<f64>,
    dir: &Vector3<f64>,
    width: f64,
    num_samples: usize,
) -> Vec<GridPoint> {
    let n = num_samples.max(MIN_LINE_SAMPLES);
    let stop = width / 2.0;
    let step = stop / (n - 1) as f64;
    (0..n)
        .map(|i| {
            let t = if i == n - 1 { stop } else { i as f64 * step };
            sdf.to_grid(&(start + t * dir))
        })
        .collect()
}

/// The first surface crossing along a line of action, refined and with its normal (dex-net
/// `find_contact`, non-strict).
fn find_contact(sdf: &Sdf, line: &[GridPoint], options: ContactOptions) -> Option<Contact> {
    let n = line.len();
    let mut found = false;
    let mut zero_crossing = None;
    let (mut sdf_here, mut sdf_before) = (0.0, 0.0);
    let mut i = 0;
    while i < n && !found {
        let sdf_before_before = sdf_before;
        sdf_before = sdf_here;
        let (on, v) = sdf.on_surface(&line[i]);
        sdf_here = v;
        if on {
            found = true;
            if i == 0 {
                let after = sdf.value(&line[1]);
                let after_after = sdf.value(&line[2]);
                zero_crossing = quadratic_zero_crossing(
                    [&line[0], &line[1], &line[2]],
                    [sdf_here, after, after_after],
                    options,
                );
                if zero_crossing.is_none() || after.abs() < sdf_here.abs() {
                    found = false;
                }
            } else if i == n - 1 {
                zero_crossing = quadratic_zero_crossing(
                    [&line[i - 2], &line[i - 1], &line[i]],
                    [sdf_before_before, sdf_before, sdf_here],
                    options,
                );
                if zero_crossing.is_none() {
                    found = false;
                }
            } else {
                let after = sdf.value(&line[i + 1]);
                zero_crossing = quadratic_zero_crossing(
                    [&line[i - 1], &line[i], &line[i + 1]],
                    [sdf_before, sdf_here, after],
                    options,
                );
                if zero_crossing.is_none() || after.abs() < sdf_here.abs() {
                    found = false;
                }
            }
        }
        i += 1;
    }
    if !found {
        return None;
    }
    let point = sdf.to_object(&zero_crossing?);
    let in_direction = Unit::try_new(line[n - 1].0 - line[0].0, 0.0)?;
    // Contact3D: the refined point must itself be on the surface to get a normal.
    let as_grid = sdf.to_grid(&point);
    if !sdf.on_surface(&as_grid).0 {
        return None;
    }
    let mut normal = sdf.surface_normal(&as_grid)?;
    if in_direction.dot(&normal) > 0.0 {
        normal = -normal;
    }
    Some(Contact {
        point,
        normal: Unit::try_new(normal, 0.0)?,
        in_direction,
    })
}

/// dex-net `find_zero_crossing_quadratic(x1, y1, x2, y2, x3, y3, eps=1)`: fits `y = a t² + b t + c`
/// along the line through three samples (t in grid units from the first) and returns the root it picks.
fn quadratic_zero_crossing(
    x: [&GridPoint; 3],
    y: [f64; 3],
    options: ContactOptions,
) -> Option<GridPoint> {
    let d = x[1].0 - x[0].0;
    let v = d / d.norm();
    let axis = (0..3).find(|&a| v[a] != 0.0)?;
    if !v[axis].is_finite() {
        return None;
    }
    let t2 = (x[1].0[axis] - x[0].0[axis]) / v[axis];
    let t3 = (x[2].0[axis] - x[0].0[axis]) / v[axis];
    let w = solve3([[0.0, 0.0, 1.0], [t2 * t2, t2, 1.0], [t3 * t3, t3, 1.0]], y)?;
    // numpy.roots lists the larger-magnitude root first; dex-net keeps the last one in [0, 10].
    let mut t_zc = None;
    for r in real_roots(w) {
        if (0.0..=MAX_ROOT_T).contains(&r) {
            t_zc = Some(r);
        }
    }
    let t_zc = if w[0].abs() < PLANAR_COEFF {
        if options.reject_planar_zero_crossing || w[1] == 0.0 {
            return None;
        }
        -w[2] / w[1]
    } else {
        t_zc.unwrap_or(-w[1] / (2.0 * w[0]))
    };
    if !(-ZERO_CROSSING_EPS..=ZERO_CROSSING_EPS).contains(&t_zc) {
        return None;
    }
    Some(GridPoint(x[0].0 + t_zc * v))
}

/// Real roots of `a t² + b t + c` in numpy.roots' order (larger magnitude first).
fn real_roots(w: [f64; 3]) -> Vec<f64> {
    let [a, b, c] = w;
    if a == 0.0 {
        return if b != 0.0 { vec![-c / b] } else { vec![] };
    }
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return vec![];
    }
    let q = -0.5 * (b + if b >= 0.0 { disc.sqrt() } else { -disc.sqrt() });
    if q == 0.0 {
        return vec![0.0, 0.0];
    }
    let (r1, r2) = (q / a, c / q);
    if r1.abs() >= r2.abs() {
        vec![r1, r2]
    } else {
        vec![r2, r1]
    }
}

/// Solves a 3x3 system by Gaussian elimination with partial pivoting (LAPACK `gesv`'s method).
fn solve3(mut m: [[f64; 3]; 3], mut y: [f64; 3]) -> Option<[f64; 3]> {
    for col in 0..3 {
        let piv = (col..3).max_by(|&a, &b| m[a][col].abs().total_cmp(&m[b][col].abs()))?;
        if m[piv][col] == 0.0 || !m[piv][col].is_finite() {
            return None;
        }
        m.swap(col, piv);
        y.swap(col, piv);
        let inv = 1.0 / m[col][col];
        for r in col + 1..3 {
            let f = m[r][col] * inv;
            let pivot_row = m[col];
            for (v, p) in m[r].iter_mut().zip(pivot_row).skip(col) {
                *v -= f * p;
            }
            y[r] -= f * y[col];
        }
    }
    let mut x = [0.0; 3];
    for r in (0..3).rev() {
        let mut s = y[r];
        for c in r + 1..3 {
            s -= m[r][c] * x[c];
        }
        x[r] = s / m[r][r];
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sdf::tests::box_sdf;

    #[test]
    fn roots_follow_numpy_order() {
        assert_eq!(real_roots([1.0, -3.0, 2.0]), vec![2.0, 1.0]);
        assert_eq!(real_roots([2.0, -1.0, -1.0]), vec![1.0, -0.5]);
        assert!(real_roots([1.0, 0.0, 1.0]).is_empty());
    }

    #[test]
    fn solve3_solves() {
        let x = solve3(
            [[0.0, 0.0, 1.0], [0.25, 0.5, 1.0], [1.0, 1.0, 1.0]],
            [1.0, 2.0, 5.0],
        )
        .unwrap();
        assert!(
            (x[0] - 4.0).abs() < 1e-12 && x[1].abs() < 1e-12 && (x[2] - 1.0).abs() < 1e-12,
            "{x:?}"
        );
    }

    #[test]
    fn jaws_find_the_box_faces() {
        let h = Vector3::new(0.03, 0.02, 0.05);
        let sdf = box_sdf(h, 0.0015, 0.01, 1e-6, 7);
        let axis = Unit::new_normalize(Vector3::y());
        let (c1, c2) = close_jaws(
            &sdf,
            &Point3::new(0.0, 0.0, 0.03),
            &axis,
            0.08,
            ContactOptions::default(),
        )
        .unwrap();
        assert!((c1.point.y + 0.02).abs() < 2e-4, "{}", c1.point);
        assert!((c2.point.y - 0.02).abs() < 2e-4, "{}", c2.point);
        assert!(c1.normal.dot(&-Vector3::y()) > 0.999);
        assert!(c2.normal.dot(&Vector3::y()) > 0.999);
    }

    #[test]
    fn planar_quirk_rejects_noise_free_faces_and_option_accepts_them() {
        let sdf = box_sdf(Vector3::new(0.03, 0.02, 0.05), 0.0015, 0.01, 0.0, 7);
        let axis = Unit::new_normalize(Vector3::y());
        let center = Point3::new(0.0, 0.0, 0.03);
        assert!(close_jaws(&sdf, &center, &axis, 0.08, ContactOptions::default()).is_none());
        let fixed = ContactOptions {
            reject_planar_zero_crossing: false,
        };
        assert!(close_jaws(&sdf, &center, &axis, 0.08, fixed).is_some());
    }

    #[test]
    fn jaws_in_free_space_find_nothing() {
        let sdf = box_sdf(Vector3::new(0.03, 0.02, 0.05), 0.0015, 0.01, 1e-6, 7);
        let axis = Unit::new_normalize(Vector3::y());
        assert!(close_jaws(
            &sdf,
            &Point3::new(0.0, 0.0, 0.09),
            &axis,
            0.08,
            ContactOptions::default()
        )
        .is_none());
    }
}
