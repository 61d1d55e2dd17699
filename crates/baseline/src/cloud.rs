//! The observed cloud of a frame and its local geometry (normals by PCA, the dominant plane).

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use mmgrasp_data::camera::{depth_to_cloud, GRASPNET_FACTOR_DEPTH};
use mmgrasp_data::image::DepthImage;
use mmgrasp_data::Intrinsics;
use mmgrasp_geometry::voxel::voxel_downsample;
use mmgrasp_geometry::{Matrix3, Point3, Vector3};
use nalgebra::SymmetricEigen;
use rand::{Rng, SeedableRng};

/// Depth readings outside this range are dropped, m.
pub const DEPTH_RANGE_M: (f64, f64) = (0.1, 1.5);
/// Neighbours used for a normal.
pub const NORMAL_NEIGHBOURS: usize = 16;
/// RANSAC inlier distance for the table plane, m.
const PLANE_INLIER_M: f64 = 0.006;
/// RANSAC iterations.
const PLANE_ITERATIONS: usize = 200;

/// A cloud with normals (oriented toward the camera at the origin) and a k-d tree.
pub struct Cloud {
    /// Points, camera frame.
    pub points: Vec<Point3<f64>>,
    /// Unit normals.
    pub normals: Vec<Vector3<f64>>,
    /// Whether each point lies on the dominant plane (the table).
    pub on_plane: Vec<bool>,
    tree: ImmutableKdTree<f64, 3>,
}

impl Cloud {
    /// Back-projects a depth image, voxel-downsamples it and estimates normals and the table plane.
    pub fn from_depth(depth: &DepthImage, k: &Intrinsics, voxel: f64, seed: u64) -> Self {
        let raw: Vec<Point3<f64>> = depth_to_cloud(depth, k, GRASPNET_FACTOR_DEPTH)
            .into_iter()
            .map(|(_, p)| p)
            .filter(|p| p.z > DEPTH_RANGE_M.0 && p.z < DEPTH_RANGE_M.1)
            .collect();
        Self::from_points(voxel_downsample(&raw, voxel), seed)
    }

    /// Builds normals, the plane mask and the tree for a cloud.
    pub fn from_points(points: Vec<Point3<f64>>, seed: u64) -> Self {
        let coords: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let tree = ImmutableKdTree::new_from_slice(&coords);
        let normals = points
            .iter()
            .map(|p| {
                let nn = tree.nearest_n::<SquaredEuclidean>(
                    &[p.x, p.y, p.z],
                    std::num::NonZero::new(NORMAL_NEIGHBOURS).expect("k > 0"),
                );
                let nbrs: Vec<Point3<f64>> = nn.iter().map(|n| points[n.item as usize]).collect();
                let mean =
                    nbrs.iter().fold(Vector3::zeros(), |a, q| a + q.coords) / nbrs.len() as f64;
                let cov = nbrs.iter().fold(Matrix3::zeros(), |a, q| {
                    let d = q.coords - mean;
                    a + d * d.transpose()
                });
                let e = SymmetricEigen::new(cov);
                let mut n: Vector3<f64> = e.eigenvectors.column(e.eigenvalues.imin()).into_owned();
                if n.dot(&p.coords) > 0.0 {
                    n = -n;
                }
                n
            })
            .collect();
        let on_plane = dominant_plane(&points, seed);
        Self {
            points,
            normals,
            on_plane,
            tree,
        }
    }

    /// Indices of the points within `radius` of `q`.
    pub fn within(&self, q: &Point3<f64>, radius: f64) -> Vec<usize> {
        self.tree
            .within_unsorted::<SquaredEuclidean>(&[q.x, q.y, q.z], radius * radius)
            .into_iter()
            .map(|n| n.item as usize)
            .collect()
    }
}

/// RANSAC for the plane with the most inliers; returns the inlier mask.
fn dominant_plane(points: &[Point3<f64>], seed: u64) -> Vec<bool> {
    let mut best = vec![false; points.len()];
    if points.len() < 3 {
        return best;
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut best_count = 0;
    for _ in 0..PLANE_ITERATIONS {
        let [a, b, c] = [0, 1, 2].map(|_| points[rng.random_range(0..points.len())]);
        let Some(n) = (b - a).cross(&(c - a)).try_normalize(1e-12) else {
            continue;
        };
        let count = points
            .iter()
            .filter(|p| (*p - a).dot(&n).abs() < PLANE_INLIER_M)
            .count();
        if count > best_count {
            best_count = count;
            best = points
                .iter()
                .map(|p| (p - a).dot(&n).abs() < PLANE_INLIER_M)
                .collect();
        }
    }
    best
}
