//! Farthest point sampling.

use nalgebra::Point3;

/// Indices of up to `max` points chosen greedily farthest from those already chosen, starting with
/// point 0; stops early when the farthest remaining point is closer than `min_spacing` (m).
pub fn farthest_point_sampling(points: &[Point3<f64>], max: usize, min_spacing: f64) -> Vec<usize> {
    if points.is_empty() || max == 0 {
        return Vec::new();
    }
    let mut chosen = vec![0usize];
    let mut dist = vec![f64::INFINITY; points.len()];
    let mut q = points[0];
    while chosen.len() < max {
        // One pass: fold the last pick into the distances and find the farthest point (the first
        // of equals, as a separate scan would).
        let (mut i, mut d) = (0, f64::NEG_INFINITY);
        for (j, (dj, p)) in dist.iter_mut().zip(points).enumerate() {
            *dj = dj.min((p - q).norm_squared());
            if *dj > d {
                (i, d) = (j, *dj);
            }
        }
        if d.sqrt() < min_spacing {
            break;
        }
        chosen.push(i);
        q = points[i];
    }
    chosen
}

/// Utility-aware farthest point sampling (seed paper eq. 10): the next seed maximises
/// `η_wg(ς, Γ) = η(ς, Γ) · exp(σ_o + σ_g)`, the distance to the selected set weighted by the
/// exponentiated objectness and graspness logits. `utility[i] = σ_o + σ_g` of point i. Starts from the
/// point of highest utility; returns `m` indices (fewer if there are fewer points).
pub fn utility_farthest_point_sampling(
    points: &[Point3<f64>],
    utility: &[f64],
    m: usize,
) -> Vec<usize> {
    assert_eq!(points.len(), utility.len(), "one utility per point");
    if points.is_empty() || m == 0 {
        return Vec::new();
    }
    let weight: Vec<f64> = utility.iter().map(|u| u.exp()).collect();
    let first = (0..points.len()).fold(0, |b, i| if utility[i] > utility[b] { i } else { b });
    let mut chosen = vec![first];
    let mut dist = vec![f64::INFINITY; points.len()];
    let mut q = points[first];
    while chosen.len() < m.min(points.len()) {
        // One pass: fold the last pick into the distances and find the best weighted one.
        let mut next: Option<(usize, f64)> = None;
        for (i, ((dj, p), w)) in dist.iter_mut().zip(points).zip(&weight).enumerate() {
            *dj = dj.min((p - q).norm());
            let s = *dj * w;
            if *dj > 0.0 && next.is_none_or(|(_, bs)| s > bs) {
                next = Some((i, s));
            }
        }
        let Some((i, _)) = next else { break };
        chosen.push(i);
        q = points[i];
    }
    chosen
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utility_fps_prefers_useful_points_and_reduces_to_fps() {
        let pts: Vec<Point3<f64>> = (0..100)
            .map(|i| Point3::new(i as f64 * 0.001, 0.0, 0.0))
            .collect();
        // Flat utility: the same spread as plain FPS from the same start.
        let flat = utility_farthest_point_sampling(&pts, &vec![0.0; 100], 3);
        assert_eq!(flat, vec![0, 99, 49]);
        // High utility on the first half: seeds concentrate there.
        let u: Vec<f64> = (0..100).map(|i| if i < 50 { 3.0 } else { -3.0 }).collect();
        let seeds = utility_farthest_point_sampling(&pts, &u, 10);
        assert_eq!(seeds.len(), 10);
        assert!(seeds.iter().filter(|&&i| i < 50).count() >= 8, "{seeds:?}");
        // Never picks the same point twice.
        let all = utility_farthest_point_sampling(&pts, &u, 200);
        let mut s = all.clone();
        s.sort_unstable();
        s.dedup();
        assert_eq!(s.len(), all.len());
    }

    #[test]
    fn one_pass_sampling_picks_as_the_two_pass_definition() {
        // The plain definition: update every distance, then scan for the first farthest point.
        let reference = |pts: &[Point3<f64>], max: usize| {
            let mut chosen = vec![0usize];
            let mut dist: Vec<f64> = pts.iter().map(|p| (p - pts[0]).norm_squared()).collect();
            while chosen.len() < max {
                let (i, _) = dist
                    .iter()
                    .enumerate()
                    .fold(
                        (0, f64::NEG_INFINITY),
                        |b, (i, &d)| {
                            if d > b.1 {
                                (i, d)
                            } else {
                                b
                            }
                        },
                    );
                chosen.push(i);
                for (dj, p) in dist.iter_mut().zip(pts) {
                    *dj = dj.min((p - pts[i]).norm_squared());
                }
            }
            chosen
        };
        // A grid (many equal distances) and an irregular cloud.
        let grid: Vec<Point3<f64>> = (0..216)
            .map(|i| Point3::new((i % 6) as f64, ((i / 6) % 6) as f64, (i / 36) as f64))
            .collect();
        let irregular: Vec<Point3<f64>> = (0..500)
            .map(|i| {
                let t = i as f64 * 0.618;
                Point3::new((t * 1.3).sin(), (t * 0.7).cos(), (t * 2.1).sin() * 0.3)
            })
            .collect();
        // Utility-weighted: distances updated, then the best weighted among those not chosen.
        let utility_reference = |pts: &[Point3<f64>], u: &[f64], m: usize| {
            let w: Vec<f64> = u.iter().map(|u| u.exp()).collect();
            let first = (0..pts.len()).fold(0, |b, i| if u[i] > u[b] { i } else { b });
            let mut chosen = vec![first];
            let mut dist: Vec<f64> = pts.iter().map(|p| (p - pts[first]).norm()).collect();
            while chosen.len() < m {
                let next = (0..pts.len()).fold(None, |b: Option<(usize, f64)>, i| {
                    let s = dist[i] * w[i];
                    if dist[i] > 0.0 && b.is_none_or(|(_, bs)| s > bs) {
                        Some((i, s))
                    } else {
                        b
                    }
                });
                let Some((i, _)) = next else { break };
                chosen.push(i);
                for (dj, p) in dist.iter_mut().zip(pts) {
                    *dj = dj.min((p - pts[i]).norm());
                }
            }
            chosen
        };
        for pts in [grid, irregular] {
            assert_eq!(farthest_point_sampling(&pts, 60, 0.0), reference(&pts, 60));
            let u: Vec<f64> = (0..pts.len()).map(|i| ((i * 7) % 5) as f64 * 0.4).collect();
            assert_eq!(
                utility_farthest_point_sampling(&pts, &u, 60),
                utility_reference(&pts, &u, 60)
            );
        }
    }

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
