//! The network's input cloud: the workspace of the frame (the objects and the table around them,
//! found without labels), then a seeded random subset of at most `max_points` points.

use mmgrasp_geometry::workspace::{workspace_and_table, workspace_indices, Plane};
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

/// One frame's cloud as the network takes it.
#[derive(Debug, Clone)]
pub struct FrameInput {
    /// The workspace crop (same frame as the cloud).
    pub workspace: Vec<Point3<f64>>,
    /// The network's input drawn from it (as [`input_indices`]).
    pub input: Vec<Point3<f64>>,
    /// The table plane the crop was made by (`None`: none found, the workspace is the whole cloud).
    pub table: Option<Plane>,
}

/// The workspace points, the network's input drawn from them (as [`input_indices`]) and the table.
pub fn workspace_and_input(points: &[Point3<f64>], max_points: usize, seed: u64) -> FrameInput {
    let (ws, table) = workspace_and_table(points, seed);
    let workspace = ws.iter().map(|&i| points[i]).collect();
    let input = split_input(ws, max_points, seed)
        .into_iter()
        .map(|i| points[i])
        .collect();
    FrameInput {
        workspace,
        input,
        table,
    }
}

/// The input points themselves.
pub fn input_cloud(points: &[Point3<f64>], max_points: usize, seed: u64) -> Vec<Point3<f64>> {
    input_indices(points, max_points, seed)
        .into_iter()
        .map(|i| points[i])
        .collect()
}
