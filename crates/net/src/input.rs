//! The network's input cloud: the workspace of the frame (the objects and the table around them,
//! found without labels), then a seeded random subset of at most `max_points` points.

use mmgrasp_geometry::workspace::workspace_indices;
use mmgrasp_geometry::Point3;
use rand::seq::SliceRandom;
use rand::SeedableRng;

/// Indices into `points` of the network's input: the workspace crop, shuffled with `seed`, truncated
/// to `max_points`. Training and inference both go through here, so they see the same kind of cloud.
pub fn input_indices(points: &[Point3<f64>], max_points: usize, seed: u64) -> Vec<usize> {
    split_input(workspace_indices(points, seed), max_points, seed)
}

fn split_input(mut workspace: Vec<usize>, max_points: usize, seed: u64) -> Vec<usize> {
    workspace.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(seed));
    workspace.truncate(max_points);
    workspace
}

/// The workspace points and the network's input drawn from them (as [`input_indices`]).
pub fn workspace_and_input(
    points: &[Point3<f64>],
    max_points: usize,
    seed: u64,
) -> (Vec<Point3<f64>>, Vec<Point3<f64>>) {
    let ws = workspace_indices(points, seed);
    let workspace = ws.iter().map(|&i| points[i]).collect();
    let input = split_input(ws, max_points, seed)
        .into_iter()
        .map(|i| points[i])
        .collect();
    (workspace, input)
}

/// The input points themselves.
pub fn input_cloud(points: &[Point3<f64>], max_points: usize, seed: u64) -> Vec<Point3<f64>> {
    input_indices(points, max_points, seed)
        .into_iter()
        .map(|i| points[i])
        .collect()
}
