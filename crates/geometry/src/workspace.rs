//! The workspace of a tabletop scene: the dominant plane (the table) found by RANSAC, and the points on
//! or near the objects standing on it. A camera frame is ~90 % table and floor; sampling a few
//! thousand points from all of it leaves ~50 per object, too few to see a grasp. Cropping to the
//! workspace (what graspnet-baseline does with its workspace mask, here without labels) keeps the
//! objects and the table around them, which grasps must clear.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Point3, Unit, Vector3};
use rand::{Rng, SeedableRng};
use rayon::prelude::*;

/// A point this far from the plane counts as on it, m.
pub const PLANE_INLIER_M: f64 = 0.005;
/// Points farther above the table than this belong to objects, m.
pub const OBJECT_HEIGHT_M: f64 = 0.008;
/// Table points within this distance of an object point stay in the workspace, m.
pub const TABLE_MARGIN_M: f64 = 0.03;
/// RANSAC hypotheses.
pub const RANSAC_ITERATIONS: usize = 200;
/// Points scored per hypothesis (a random subset: the inlier fraction, not the count, matters).
const RANSAC_SCORED: usize = 4000;

/// A plane `n · p = d` with `n` pointing towards the camera (the origin).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// Unit normal, towards the camera.
    pub normal: Unit<Vector3<f64>>,
    /// Offset: `n · p` of the plane's points, m.
    pub offset: f64,
}

impl Plane {
    /// Signed height of `p` above the plane (positive on the camera's side), m.
    pub fn height(&self, p: &Point3<f64>) -> f64 {
        self.normal.dot(&p.coords) - self.offset
    }
}

/// The plane with the most inliers within [`PLANE_INLIER_M`], by RANSAC with `seed`, refined by a
/// least-squares fit to its inliers. `None` for fewer than 3 points or no non-degenerate triple.
pub fn fit_table_plane(points: &[Point3<f64>], seed: u64) -> Option<Plane> {
    if points.len() < 3 {
        return None;
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let scored: Vec<Point3<f64>> = (0..RANSAC_SCORED.min(points.len()))
        .map(|_| points[rng.random_range(0..points.len())])
        .collect();
    let mut best: Option<(usize, Plane)> = None;
    for _ in 0..RANSAC_ITERATIONS {
        let [a, b, c] = [0; 3].map(|_| points[rng.random_range(0..points.len())]);
        let Some(plane) = plane_through(&a, &b, &c) else {
            continue;
        };
        let n = scored
            .iter()
            .filter(|p| plane.height(p).abs() < PLANE_INLIER_M)
            .count();
        if best.is_none_or(|(m, _)| n > m) {
            best = Some((n, plane));
        }
    }
    let (_, plane) = best?;
    let inliers: Vec<Point3<f64>> = points
        .iter()
        .filter(|p| plane.height(p).abs() < PLANE_INLIER_M)
        .copied()
        .collect();
    Some(refine(&inliers).unwrap_or(plane))
}

fn oriented(normal: Vector3<f64>, on: &Point3<f64>) -> Option<Plane> {
    let n = Unit::try_new(normal, 1e-12)?;
    let n = if n.dot(&on.coords) > 0.0 { -n } else { n };
    Some(Plane {
        normal: n,
        offset: n.dot(&on.coords),
    })
}

fn plane_through(a: &Point3<f64>, b: &Point3<f64>, c: &Point3<f64>) -> Option<Plane> {
    oriented((b - a).cross(&(c - a)), a)
}

/// Least-squares plane: the normal is the covariance's smallest eigenvector.
fn refine(points: &[Point3<f64>]) -> Option<Plane> {
    if points.len() < 3 {
        return None;
    }
    let mean = points.iter().map(|p| p.coords).sum::<Vector3<f64>>() / points.len() as f64;
    let cov = points
        .iter()
        .map(|p| (p.coords - mean) * (p.coords - mean).transpose())
        .sum::<nalgebra::Matrix3<f64>>();
    let eig = cov.symmetric_eigen();
    let i = eig.eigenvalues.imin();
    oriented(eig.eigenvectors.column(i).into_owned(), &Point3::from(mean))
}

/// Indices of the workspace points: those more than [`OBJECT_HEIGHT_M`] above the table, and the
/// points within [`TABLE_MARGIN_M`] of one of them. All points when no plane is found or nothing
/// stands on it.
pub fn workspace_indices(points: &[Point3<f64>], seed: u64) -> Vec<usize> {
    workspace_and_table(points, seed).0
}

/// [`workspace_indices`] and the table plane they were cropped by (`None`: no plane found).
pub fn workspace_and_table(points: &[Point3<f64>], seed: u64) -> (Vec<usize>, Option<Plane>) {
    let plane = fit_table_plane(points, seed);
    let ws = match plane {
        Some(p) => crop(points, &p),
        None => (0..points.len()).collect(),
    };
    (ws, plane)
}

fn crop(points: &[Point3<f64>], plane: &Plane) -> Vec<usize> {
    let all = || (0..points.len()).collect();
    let above: Vec<[f64; 3]> = points
        .iter()
        .filter(|p| plane.height(p) > OBJECT_HEIGHT_M)
        .map(|p| [p.x, p.y, p.z])
        .collect();
    if above.is_empty() {
        return all();
    }
    let tree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(&above);
    let r2 = TABLE_MARGIN_M * TABLE_MARGIN_M;
    // In parallel; rayon's collect keeps the index order.
    (0..points.len())
        .into_par_iter()
        .filter(|&i| {
            let p = &points[i];
            plane.height(p) > OBJECT_HEIGHT_M
                || (plane.height(p) > -TABLE_MARGIN_M
                    && tree
                        .nearest_one::<SquaredEuclidean>(&[p.x, p.y, p.z])
                        .distance
                        < r2)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tilted table 0.6 m from the camera with the 4 x 4 cm top of a 2 cm high box on it.
    fn scene() -> (Vec<Point3<f64>>, Vector3<f64>) {
        let n = Vector3::new(0.0, -0.5, -1.0).normalize();
        let u = n.cross(&Vector3::x()).normalize();
        let v = n.cross(&u);
        let origin = Point3::new(0.0, 0.0, 0.6);
        let mut pts = Vec::new();
        for i in 0..60 {
            for j in 0..60 {
                let (a, b) = (i as f64 * 0.01 - 0.3, j as f64 * 0.01 - 0.3);
                pts.push(origin + u * a + v * b);
            }
        }
        for i in 0..10 {
            for j in 0..10 {
                let (a, b) = (i as f64 * 0.004, j as f64 * 0.004);
                pts.push(origin + u * a + v * b + n * 0.02);
            }
        }
        (pts, n)
    }

    #[test]
    fn finds_the_table_facing_the_camera() {
        let (pts, n) = scene();
        let plane = fit_table_plane(&pts, 7).unwrap();
        assert!(plane.normal.dot(&n) > 0.999, "{:?}", plane.normal);
        assert!(plane.height(&Point3::new(0.0, 0.0, 0.6)).abs() < 1e-9);
        assert_eq!(fit_table_plane(&pts, 7), Some(plane), "seeded");
    }

    #[test]
    fn workspace_keeps_the_object_and_the_table_around_it() {
        let (pts, _) = scene();
        let ws = workspace_indices(&pts, 0);
        assert!(
            ws.iter().filter(|&&i| i >= 3600).count() == 100,
            "the box top"
        );
        let table = ws.iter().filter(|&&i| i < 3600).count();
        // Within 3 cm of the box top 2 cm up: its footprint plus ~2.2 cm, some 8 x 8 cm of the table.
        assert!((30..150).contains(&table), "{table} table points kept");
        assert_eq!(
            workspace_indices(&pts[..3], 0).len(),
            3,
            "too small to crop"
        );
    }
}
