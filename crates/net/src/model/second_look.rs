//! A second look at the objects the first pass left without a candidate.
//!
//! Eq. 10 spends its seeds where objectness and graspness are high, and every candidate must
//! then clear the collision, table and caller's checks: a flat plate or an object the arm reaches
//! badly can end with none, and then no policy can choose it (in the simulation the grounded
//! object had no candidate in 23 of 100 first decisions, and 14 of those grasped another object).
//! The second look seeds the heads on that object's own points, spread by farthest-point
//! sampling, each along more of its best views, and applies the same checks; each row takes its
//! best (angle, depth) cell that passes both the table and the collision check (the first pass
//! drops a row whose cell collides). The encoder is not run again.

use candle_core::{Result, Tensor};
use mmgrasp_geometry::sampling::farthest_point_sampling;
use mmgrasp_geometry::{Grasp, GraspGroup, Point3};

use super::{CandidateChecks, Candidates, CellChoice, Forward, GeometricBranch};

/// Seeds a second look takes on one object.
pub const SECOND_LOOK_SEEDS: usize = 32;
/// Views each of those seeds is grouped along (the first pass: `views_per_seed`). The arm's
/// planner rejects most approaches to an object it reaches badly (the elbow cannot reach, a link
/// touches a neighbour), so the second look tries many: on 12 simulated decisions whose target
/// had none, 12 views left 7 without a candidate where 4 left 10 (docs/simulation.md).
pub const SECOND_LOOK_VIEWS: usize = 12;

impl GeometricBranch {
    /// The heads on chosen `seeds` (indices into `points`), each along its `views` best views,
    /// reusing `fwd`'s encoder features: rows as [`GeometricBranch::forward`] makes them.
    pub fn reseeded(
        &self,
        points: &[Point3<f64>],
        fwd: &Forward,
        seeds: &[usize],
        views: usize,
    ) -> Result<Forward> {
        // The per-point scores do not depend on the seeds: the first pass's are kept.
        let chosen = self
            .generation
            .seed_rows(points, &fwd.point_features, seeds.to_vec())?;
        let (seeds, approaches) = self.along_best_views(chosen, views)?;
        self.heads_on(
            points,
            fwd.points.clone(),
            fwd.point_features.clone(),
            seeds,
            approaches,
        )
    }

    /// [`GeometricBranch::candidates_per_group`], then for every group of `groups` left without a
    /// candidate, a second look: up to [`SECOND_LOOK_SEEDS`] of its points (`members_of(group)`,
    /// indices into `points`; spread by farthest-point sampling) along [`SECOND_LOOK_VIEWS`] views
    /// each, checked alike, and the best `per_group` that `group_of` puts in that group appended
    /// after the first pass's. At most `k` + `per_group` per group in all.
    #[allow(clippy::too_many_arguments)]
    pub fn candidates_on_every_group(
        &self,
        points: &[Point3<f64>],
        fwd: &Forward,
        k: usize,
        per_group: usize,
        group_of: impl Fn(&Grasp) -> Option<usize>,
        groups: &[usize],
        members_of: impl Fn(usize) -> Vec<usize>,
        checks: &CandidateChecks,
    ) -> Result<Candidates> {
        let first = self.candidates_per_group(points, fwd, k, per_group, &group_of, checks)?;
        let has: Vec<Option<usize>> = first.grasps.grasps.iter().map(&group_of).collect();
        let missing: Vec<(usize, Vec<usize>)> = groups
            .iter()
            .filter(|g| !has.contains(&Some(**g)))
            .map(|&g| (g, members_of(g)))
            .filter(|(_, m)| !m.is_empty())
            .collect();
        if missing.is_empty() {
            return Ok(first);
        }
        // Spread over the whole object: eq. 10's utility among its points clustered the seeds
        // and left more objects without a candidate (measured, docs/simulation.md).
        let seeds: Vec<usize> = missing
            .iter()
            .flat_map(|(_, m)| {
                let own: Vec<Point3<f64>> = m.iter().map(|&i| points[i]).collect();
                farthest_point_sampling(&own, SECOND_LOOK_SEEDS.min(own.len()), 0.0)
                    .into_iter()
                    .map(|j| m[j])
                    .collect::<Vec<_>>()
            })
            .collect();
        let again = self.reseeded(points, fwd, &seeds, SECOND_LOOK_VIEWS)?;
        let (rows, pool) = self.candidate_pool(points, &again, checks, CellChoice::BestPassing)?;
        let mut taken = vec![0usize; missing.len()];
        let kept: Vec<usize> = pool
            .into_iter()
            .filter(|&i| {
                let g = group_of(&rows.grasps[i]);
                match missing.iter().position(|(m, _)| Some(*m) == g) {
                    Some(j) if taken[j] < per_group => {
                        taken[j] += 1;
                        true
                    }
                    _ => false,
                }
            })
            .collect();
        if kept.is_empty() {
            return Ok(first);
        }
        let second = self.candidate_rows(&again, &rows, &kept)?;
        Ok(Candidates {
            grasps: GraspGroup::new(
                first
                    .grasps
                    .grasps
                    .into_iter()
                    .chain(second.grasps.grasps)
                    .collect(),
            ),
            features: Tensor::cat(&[first.features, second.features], 0)?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;
    use candle_nn::VarMap;

    #[test]
    fn a_group_the_first_pass_missed_gets_candidates_from_its_own_points() {
        let dev = Device::Cpu;
        let map = VarMap::new();
        let net = GeometricBranch::load(
            crate::seeded::seeded_var_builder(&map, 0, &dev),
            &super::super::tests::tiny_config(),
        )
        .unwrap();
        let pts: Vec<Point3<f64>> = (0..400)
            .map(|i| Point3::new((i % 20) as f64 * 0.003, (i / 20) as f64 * 0.003, 0.5))
            .collect();
        let fwd = net.forward(&pts, None, &dev).unwrap();
        // Group 1 is one point that no first-pass seed sits on, so the first pass cannot reach it.
        let lone = (0..pts.len())
            .find(|i| !fwd.seeds.indices.contains(i))
            .unwrap();
        let group_of = |g: &Grasp| Some(usize::from(g.translation == pts[lone]));
        let checks = CandidateChecks::default();

        let again = net
            .reseeded(&pts, &fwd, &[lone], SECOND_LOOK_VIEWS)
            .unwrap();
        assert_eq!(again.seeds.indices, vec![lone; SECOND_LOOK_VIEWS]);
        assert_eq!(again.approaches.len(), SECOND_LOOK_VIEWS);

        let first = net
            .candidates_per_group(&pts, &fwd, 5, 2, group_of, &checks)
            .unwrap();
        assert!(first.grasps.grasps.iter().all(|g| group_of(g) == Some(0)));
        let c = net
            .candidates_on_every_group(&pts, &fwd, 5, 2, group_of, &[0, 1], |_| vec![lone], &checks)
            .unwrap();
        let n = first.grasps.len();
        assert_eq!(c.grasps.grasps[..n], first.grasps.grasps[..]);
        let extra = &c.grasps.grasps[n..];
        assert!((1..=2).contains(&extra.len()), "{} extra", extra.len());
        assert!(extra.iter().all(|g| group_of(g) == Some(1)));
        assert_eq!(
            c.features.dims(),
            &[c.grasps.len(), net.candidate_channels()]
        );

        // A group with candidates, or without points, changes nothing.
        let same = net
            .candidates_on_every_group(&pts, &fwd, 5, 2, group_of, &[0, 1], |_| Vec::new(), &checks)
            .unwrap();
        assert_eq!(same.grasps.grasps, first.grasps.grasps);
    }
}
