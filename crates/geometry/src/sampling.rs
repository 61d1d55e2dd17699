//! Farthest point sampling.

use nalgebra::Point3;

/// Indices of up to `max` points chosen greedily farthest from those already chosen, starting with
/// point 0; stops early when the farthest remaining point is closer than `min_spacing` (m).
pub fn farthest_point_sampling(points: &[Point3<f64>], max: usize, min_spacing: f64) -> Vec<usize> {
    if points.is_empty() || max == 0 {
        return Vec::new();
    }
    let mut chosen = vec![0usize];
    let mut dist: Vec<f64> = points
        .iter()
        .map(|p| (p - points[0]).norm_squared())
        .collect();
    while chosen.len() < max {
        let (i, d) =
            dist.iter().enumerate().fold(
                (0, f64::NEG_INFINITY),
                |b, (i, &d)| if d > b.1 { (i, d) } else { b },
            );
        if d.sqrt() < min_spacing {
            break;
        }
        chosen.push(i);
        let q = points[i];
        for (dj, p) in dist.iter_mut().zip(points) {
            *dj = dj.min((p - q).norm_squared());
        }
    }
    chosen
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spreads_points_and_respects_spacing() {
        let pts: Vec<Point3<f64>> = (0..100)
            .map(|i| Point3::new(i as f64 * 0.001, 0.0, 0.0))
            .collect();
        let idx = farthest_point_sampling(&pts, 3, 0.0);
        assert_eq!(idx, vec![0, 99, 49]);
        let spaced = farthest_point_sampling(&pts, 1000, 0.01);
        assert!(spaced.len() >= 8 && spaced.len() <= 13, "{}", spaced.len());
        assert!(farthest_point_sampling(&[], 5, 0.0).is_empty());
    }
}
