//! Euclidean clustering: points closer than a radius (transitively) form one cluster. With the table
//! plane removed first ([`crate::workspace::fit_table_plane`]), the clusters of a tabletop cloud are
//! its object candidates (the semantic branch's boxes).

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Point3;

/// Neighbours closer than this join one cluster, m.
pub const CLUSTER_RADIUS_M: f64 = 0.008;
/// Clusters with fewer points are dropped as noise.
pub const MIN_CLUSTER_POINTS: usize = 30;

fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

/// Clusters of `points` (indices into it), largest first; ties by smallest index, so the result is
/// deterministic. Clusters under `min_points` are dropped.
pub fn euclidean_clusters(
    points: &[Point3<f64>],
    radius: f64,
    min_points: usize,
) -> Vec<Vec<usize>> {
    if points.is_empty() {
        return Vec::new();
    }
    let flat: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
    let tree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(&flat);
    let mut parent: Vec<usize> = (0..points.len()).collect();
    for (i, p) in flat.iter().enumerate() {
        for n in tree.within_unsorted::<SquaredEuclidean>(p, radius * radius) {
            let (a, b) = (find(&mut parent, i), find(&mut parent, n.item as usize));
            if a != b {
                parent[a.max(b)] = a.min(b);
            }
        }
    }
    let mut groups: std::collections::BTreeMap<usize, Vec<usize>> = Default::default();
    for i in 0..points.len() {
        let r = find(&mut parent, i);
        groups.entry(r).or_default().push(i);
    }
    let mut out: Vec<Vec<usize>> = groups
        .into_values()
        .filter(|g| g.len() >= min_points)
        .collect();
    out.sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].cmp(&b[0])));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blob(c: [f64; 3], n: usize) -> Vec<Point3<f64>> {
        (0..n)
            .map(|i| {
                let t = i as f64 * 0.61;
                Point3::new(
                    c[0] + 0.01 * t.sin(),
                    c[1] + 0.01 * t.cos(),
                    c[2] + 0.0002 * i as f64 % 0.01,
                )
            })
            .collect()
    }

    #[test]
    fn separate_blobs_are_separate_clusters_and_noise_is_dropped() {
        let mut pts = blob([0.0, 0.0, 0.5], 80);
        pts.extend(blob([0.1, 0.0, 0.5], 50));
        pts.push(Point3::new(0.3, 0.3, 0.5));
        let c = euclidean_clusters(&pts, CLUSTER_RADIUS_M, MIN_CLUSTER_POINTS);
        assert_eq!(c.len(), 2);
        assert_eq!((c[0].len(), c[1].len()), (80, 50));
        assert!(c[1].iter().all(|&i| (80..130).contains(&i)));
        assert!(euclidean_clusters(&[], 0.01, 1).is_empty());
    }
}
