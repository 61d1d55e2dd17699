//! Voxel downsampling with open3d's `voxel_down_sample` semantics (voxel centroids).

use std::collections::BTreeMap;

use nalgebra::{Point3, Vector3};

/// Voxel size the GraspNet evaluator samples object models at, m.
pub const EVAL_VOXEL_M: f64 = 0.008;

/// Replaces the points in each voxel by their mean. The grid origin is the points' minimum corner minus
/// half a voxel, and a point's voxel is `floor((p - origin) / voxel)` per axis, as in open3d. Output
/// order is by voxel index (x slowest), which is deterministic; open3d's order is a hash-map's.
pub fn voxel_downsample(points: &[Point3<f64>], voxel: f64) -> Vec<Point3<f64>> {
    if points.is_empty() {
        return Vec::new();
    }
    let mut min = points[0].coords;
    for p in points {
        min = min.inf(&p.coords);
    }
    let half = Vector3::repeat(voxel / 2.0);
    let origin = min - half;
    let mut cells: BTreeMap<[i64; 3], (Vector3<f64>, usize)> = BTreeMap::new();
    for p in points {
        let r = (p.coords - origin) / voxel;
        let key = [r.x.floor() as i64, r.y.floor() as i64, r.z.floor() as i64];
        let e = cells.entry(key).or_insert((Vector3::zeros(), 0));
        e.0 += p.coords;
        e.1 += 1;
    }
    cells
        .into_values()
        .map(|(sum, n)| Point3::from(sum / n as f64))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centroids_of_occupied_voxels() {
        let pts = vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.002, 0.0, 0.0),
            Point3::new(0.0035, 0.0, 0.0), // still in voxel 0: origin is -0.004
            Point3::new(0.0045, 0.0, 0.0), // voxel 1
        ];
        let out = voxel_downsample(&pts, 0.008);
        assert_eq!(out.len(), 2);
        assert!((out[0].x - 0.0055 / 3.0).abs() < 1e-15);
        assert_eq!(out[1].x, 0.0045);
        assert!(voxel_downsample(&[], 0.008).is_empty());
    }
}
