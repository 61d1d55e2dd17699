//! An antipodal grasp sampler on the observed cloud: pick seed points off the table plane, look along
//! the inward normal for a point whose normal faces back within the friction cone, and try approach
//! directions around that closing axis, keeping the grasps that the evaluator's own gripper model
//! finds free of collision with the cloud and not empty.

use mmgrasp_geometry::gripper::GripperModel;
use mmgrasp_geometry::views::approach_to_rotation;
use mmgrasp_geometry::{Grasp, GraspGroup, Matrix3, Point3, Vector3};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rayon::prelude::*;

use crate::cloud::Cloud;

/// Sampler settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AntipodalConfig {
    /// Seed points tried.
    pub seeds: usize,
    /// Friction coefficient of the antipodal test.
    pub friction: f64,
    /// Widest opening, m.
    pub max_width: f64,
    /// Approach directions tried around each closing axis.
    pub approaches: usize,
    /// Finger insertion depths tried, deepest first, m.
    pub depths: [f64; 3],
    /// Seed of the sampling.
    pub seed: u64,
}

impl Default for AntipodalConfig {
    fn default() -> Self {
        Self {
            seeds: 400,
            friction: 0.4,
            max_width: 0.1,
            approaches: 8,
            depths: [0.03, 0.02, 0.01],
            seed: 0,
        }
    }
}

/// Distance from the closing line within which a point counts as on it, m.
const LINE_RADIUS_M: f64 = 0.003;
/// Margin added to the contact distance, m.
const WIDTH_MARGIN_M: f64 = 0.01;
/// Antipodal pairs (both contacts observed) rank above one-sided grasps.
const PAIR_BONUS: f64 = 2.0;
/// Scene points considered around a grasp, m.
const REACH_M: f64 = 0.13;

/// A grasp closing on `s` and an observed antipodal partner (both sides of the object seen).
fn antipodal_pair_grasp(
    cloud: &Cloud,
    s: usize,
    cone: f64,
    gripper: &GripperModel,
    config: &AntipodalConfig,
) -> Option<Grasp> {
    let p = cloud.points[s];
    let y = -cloud.normals[s];
    // The partner: on the line p + t y, its normal within the cone around +y.
    let near = cloud.within(
        &(p + y * (config.max_width / 2.0)),
        config.max_width / 2.0 + LINE_RADIUS_M,
    );
    let (q, t) = near
        .iter()
        .filter_map(|&q| {
            let d = cloud.points[q] - p;
            let t = d.dot(&y);
            let off = (d - t * y).norm();
            (t > 0.005
                && t < config.max_width - WIDTH_MARGIN_M
                && off < LINE_RADIUS_M
                && cloud.normals[q].dot(&y) > cone)
                .then_some((q, t))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    let center = p + y * (t / 2.0);
    let width = (t + WIDTH_MARGIN_M).min(config.max_width);
    let quality = cloud.normals[q].dot(&y);
    let local: Vec<Point3<f64>> = cloud
        .within(&center, REACH_M)
        .into_iter()
        .map(|i| cloud.points[i])
        .collect();
    // Approaches perpendicular to the closing axis, preferring the viewing direction.
    let view = center.coords.normalize();
    let base = (view - y * view.dot(&y))
        .try_normalize(1e-9)
        .unwrap_or_else(|| y.cross(&Vector3::x()).normalize());
    let mut best: Option<Grasp> = None;
    for k in 0..config.approaches {
        let ang = std::f64::consts::TAU * k as f64 / config.approaches as f64;
        let approach =
            nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(y), ang) * base;
        let facing = approach.dot(&view);
        if facing < 0.0 {
            continue;
        }
        let r = Matrix3::from_columns(&[approach, y, approach.cross(&y)]);
        for &depth in &config.depths {
            let g = Grasp::new(r, center - approach * depth, width, depth);
            if !gripper.check(&g, &local).failed() {
                let score = PAIR_BONUS * quality * (0.5 + 0.5 * facing);
                if best.as_ref().is_none_or(|b| score > b.score) {
                    best = Some(g.with_score(score));
                }
                break;
            }
        }
    }
    best
}

/// A grasp approaching `s` along its inward normal, with the jaws spanning the observed points
/// between them (for surfaces whose far side is not seen), tried at several closing angles.
fn normal_grasp(
    cloud: &Cloud,
    s: usize,
    gripper: &GripperModel,
    config: &AntipodalConfig,
) -> Option<Grasp> {
    let p = cloud.points[s];
    let approach = -cloud.normals[s];
    let local: Vec<Point3<f64>> = cloud
        .within(&p, REACH_M)
        .into_iter()
        .map(|i| cloud.points[i])
        .collect();
    let view = p.coords.normalize();
    let mut best: Option<Grasp> = None;
    for k in 0..config.approaches {
        let r = approach_to_rotation(
            &approach,
            std::f64::consts::PI * k as f64 / config.approaches as f64,
        );
        for &depth in &config.depths {
            // Extent along the closing axis of the points the fingers would enclose.
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for q in &local {
                let d = r.transpose() * (q - p);
                if d.z.abs() < gripper.height / 2.0
                    && d.x > -gripper.depth_base
                    && d.x < depth
                    && d.y.abs() < config.max_width / 2.0
                {
                    lo = lo.min(d.y);
                    hi = hi.max(d.y);
                }
            }
            if hi <= lo || hi - lo + WIDTH_MARGIN_M > config.max_width {
                continue;
            }
            let t = p + r.column(1) * ((lo + hi) / 2.0);
            let g = Grasp::new(r, t, hi - lo + WIDTH_MARGIN_M, depth);
            if !gripper.check(&g, &local).failed() {
                let facing = approach.dot(&view).max(0.0);
                let score = (1.0 - (hi - lo) / config.max_width) * (0.5 + 0.5 * facing);
                if best.as_ref().is_none_or(|b| score > b.score) {
                    best = Some(g.with_score(score));
                }
                break;
            }
        }
    }
    best
}

/// Runs the sampler on a cloud (camera frame, camera at the origin).
pub fn antipodal_grasps(cloud: &Cloud, config: &AntipodalConfig) -> GraspGroup {
    let gripper = GripperModel::default();
    let mut seeds: Vec<usize> = (0..cloud.points.len())
        .filter(|&i| !cloud.on_plane[i])
        .collect();
    seeds.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(config.seed));
    seeds.truncate(config.seeds);
    let cone = config.friction.atan().cos();
    let grasps: Vec<Grasp> = seeds
        .par_iter()
        .filter_map(|&s| {
            antipodal_pair_grasp(cloud, s, cone, &gripper, config)
                .or_else(|| normal_grasp(cloud, s, &gripper, config))
        })
        .collect();
    let mut group = GraspGroup::new(grasps);
    group.sort_by_score();
    group
}

#[cfg(test)]
mod tests {
    use super::*;
    use mmgrasp_data::TriMesh;

    #[test]
    fn grasps_a_box_on_a_table_and_not_the_table() {
        // A 4 x 4 x 8 cm box standing on a plane, seen from 0.5 m above.
        let mut pts = Vec::new();
        for i in -40..=40 {
            for j in -40..=40 {
                pts.push(Point3::new(i as f64 * 0.005, j as f64 * 0.005, 0.5));
            }
        }
        // Only the faces a camera at the origin sees (the box stands at x = 0.15).
        let b = TriMesh::cuboid(Vector3::new(0.02, 0.02, 0.04));
        let centre = Vector3::new(0.15, 0.0, 0.46);
        for p in b.sample_surface(6000, 1) {
            let q = p.coords.abs() - Vector3::new(0.02, 0.02, 0.04);
            let a = q.imax();
            let mut n = Vector3::zeros();
            n[a] = p.coords[a].signum();
            let world = Point3::from(p.coords + centre);
            if n.dot(&world.coords) < 0.0 {
                pts.push(world);
            }
        }
        pts.retain(|p| !(p.z > 0.499 && (p.x - 0.15).abs() < 0.02 && p.y.abs() < 0.02));
        let cloud = Cloud::from_points(mmgrasp_geometry::voxel::voxel_downsample(&pts, 0.004), 1);
        let g = antipodal_grasps(&cloud, &AntipodalConfig::default());
        assert!(g.len() > 5, "{} grasps", g.len());
        for grasp in &g.grasps {
            let c = grasp.jaw_center();
            assert!(
                (c.x - 0.15).abs() < 0.03 && c.y.abs() < 0.03 && c.z < 0.5,
                "grasp centre {c} off the box"
            );
            assert!(grasp.width <= 0.1);
        }
    }
}
