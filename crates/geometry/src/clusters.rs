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
    clusters_joined_by(points, radius, min_points, |_, _| true)
}

/// [`euclidean_clusters`] where neighbours join only when `joins(i, j)` (e.g. of similar colour:
/// two touching objects of different colours stay apart). Fragments the condition leaves under
/// `min_points` (a printed label, a highlight) then join the first cluster of at least
/// `min_points` they touch, whatever `joins` says, so texture does not shatter an object; those
/// that touch none are dropped as noise. Largest first, ties by smallest index.
pub fn clusters_joined_by(
    points: &[Point3<f64>],
    radius: f64,
    min_points: usize,
    joins: impl Fn(usize, usize) -> bool,
) -> Vec<Vec<usize>> {
    if points.is_empty() {
        return Vec::new();
    }
    let flat: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
    let tree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(&flat);
    let neighbours = |i: usize| {
        tree.within_unsorted::<SquaredEuclidean>(&flat[i], radius * radius)
            .into_iter()
            .map(|n| n.item as usize)
    };
    let mut parent: Vec<usize> = (0..points.len()).collect();
    let union = |parent: &mut [usize], a: usize, b: usize| {
        let (a, b) = (find(parent, a), find(parent, b));
        if a != b {
            parent[a.max(b)] = a.min(b);
        }
    };
    for i in 0..points.len() {
        for n in neighbours(i) {
            if joins(i, n) {
                union(&mut parent, i, n);
            }
        }
    }
    let mut size = vec![0usize; points.len()];
    for i in 0..points.len() {
        size[find(&mut parent, i)] += 1;
    }
    // Each fragment joins one cluster (the first it touches), so that a fragment between two
    // clusters does not merge them.
    let mut home: std::collections::BTreeMap<usize, usize> = Default::default();
    for i in 0..points.len() {
        let r = find(&mut parent, i);
        if size[r] >= min_points || home.contains_key(&r) {
            continue;
        }
        if let Some(big) = neighbours(i)
            .map(|n| find(&mut parent, n))
            .filter(|&b| size[b] >= min_points)
            .min()
        {
            home.insert(r, big);
        }
    }
    for (small, big) in home {
        union(&mut parent, small, big);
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
    fn touching_blobs_of_two_colours_split_and_a_speck_joins_its_neighbour() {
        // Two blobs 1 cm apart (closer than the radius: one cluster by distance alone).
        let mut pts = blob([0.0, 0.0, 0.5], 80);
        pts.extend(blob([0.006, 0.0, 0.5], 60));
        let colour = |i: usize| usize::from(i >= 80);
        assert_eq!(
            euclidean_clusters(&pts, CLUSTER_RADIUS_M, MIN_CLUSTER_POINTS).len(),
            1
        );
        let split = clusters_joined_by(&pts, CLUSTER_RADIUS_M, MIN_CLUSTER_POINTS, |a, b| {
            colour(a) == colour(b)
        });
        assert_eq!((split.len(), split[0].len(), split[1].len()), (2, 80, 60));
        // Five points of a third colour inside the first blob (a printed label) stay with it.
        let speck = |i: usize| if (10..15).contains(&i) { 2 } else { colour(i) };
        let kept = clusters_joined_by(&pts, CLUSTER_RADIUS_M, MIN_CLUSTER_POINTS, |a, b| {
            speck(a) == speck(b)
        });
        assert_eq!((kept.len(), kept[0].len(), kept[1].len()), (2, 80, 60));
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
