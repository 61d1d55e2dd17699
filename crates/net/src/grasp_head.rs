//! Grasp heads (Sec. III-A): cylindrical grouping of the cloud along each seed's approach at several
//! perception radii, the operation head (in-plane rotation over 12 bins, approach distance over 4
//! depths, width, score) and the tolerance head T (eq. 6), plus the per-radius features that the
//! multi-manifold regulariser (eq. 14-17) ties together.

use candle_core::{Device, Module, Result, Tensor, D};
use candle_nn::{linear, Linear, VarBuilder};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use mmgrasp_geometry::views::{angle_of, approach_to_rotation, DEPTHS_M, NUM_ANGLES};
use mmgrasp_geometry::{Point3, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::cylinder_pointnet::cylinder_pointnet_max;
use crate::manifold::{multi_manifold_regulariser, poincare_exp0, sphere_exp_north};

/// Sizes of the heads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspHeadConfig {
    /// Seed / point feature channels.
    pub channels: usize,
    /// Channels of each cylinder group's feature.
    pub group_channels: usize,
    /// Cylinder radii (the N perception radii of eq. 17), m.
    pub radii: Vec<f64>,
    /// Cylinder extent along the approach, from behind the seed to in front of it, m.
    pub height: (f64, f64),
    /// Points per cylinder.
    pub samples: usize,
    /// Dimension of the manifold embeddings.
    pub manifold_dim: usize,
    /// Curvature c of the ball and the sphere.
    pub curvature: f64,
    /// Jaw width from its own two-layer head (`width.{0,2}`) on the same per-angle features, not
    /// from the operation head, whose width outputs are then unused (kept so that a checkpoint
    /// without this head initialises one with it). Sharing the operation head's hidden layer,
    /// the widths followed the score (correlation 0.999 on the validation's matched grasps).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub width_head: bool,
}

impl Default for GraspHeadConfig {
    fn default() -> Self {
        Self {
            channels: 32,
            group_channels: 32,
            radii: vec![0.01, 0.02, 0.03, 0.04],
            height: (-0.02, 0.04),
            samples: 16,
            manifold_dim: 16,
            curvature: 1.0,
            width_head: false,
        }
    }
}

/// Cloud points of each seed's cylinders, computed on the CPU for given approach directions.
#[derive(Debug, Clone)]
pub struct CylinderGroups {
    /// Per radius: point indices `[M, S]` (u32).
    pub indices: Vec<Tensor>,
    /// Per radius: coordinates in the gripper frame of each in-plane angle bin divided by the radius
    /// `[M, A, S, 3]` (A = 12; the frame of bin a is `approach_to_rotation(approach, angle_of(a))`).
    pub local: Vec<Tensor>,
}

impl CylinderGroups {
    /// Groups `points` around `seeds` along `approaches` (unit vectors, one per seed). A cylinder with
    /// more than `samples` points is subsampled evenly by distance from the seed, one with fewer repeats them; an empty one uses the seed itself.
    pub fn build(
        points: &[Point3<f64>],
        seeds: &[usize],
        approaches: &[Vector3<f64>],
        cfg: &GraspHeadConfig,
        device: &Device,
    ) -> Result<Self> {
        let s = cfg.samples;
        let spins: Vec<(f64, f64)> = (0..NUM_ANGLES).map(|a| angle_of(a).sin_cos()).collect();
        // Every cylinder lies inside the sphere about its seed through the widest one's farthest rim
        // point: a k-d tree query finds the candidates, the cylinder test decides as before (a margin
        // keeps the sphere a strict superset).
        let r_max = cfg.radii.iter().copied().fold(0.0, f64::max);
        let h = cfg.height.0.abs().max(cfg.height.1.abs());
        let reach = (r_max * r_max + h * h).sqrt() * (1.0 + 1e-6) + 1e-9;
        let coords: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let tree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(&coords);
        // Per seed, per radius: the `s` chosen points (index, gripper-frame coordinates).
        let chosen: Vec<Vec<Chosen>> = seeds
            .par_iter()
            .zip(approaches)
            .map(|(&seed, a)| {
                let rot_t = approach_to_rotation(a, 0.0).transpose();
                let c = points[seed];
                let mut near: Vec<usize> = tree
                    .within_unsorted::<SquaredEuclidean>(&coords[seed], reach * reach)
                    .iter()
                    .map(|n| n.item as usize)
                    .collect();
                // Index order, then a stable sort by distance: the order of a scan of all points.
                near.sort_unstable();
                let mut inside: Vec<(f64, usize, Vector3<f64>, f64)> =
                    near.into_iter()
                        .filter_map(|i| {
                            let p = points[i];
                            let q = rot_t * (p - c);
                            let radial = (q.y * q.y + q.z * q.z).sqrt();
                            (q.x > cfg.height.0 && q.x < cfg.height.1 && radial < r_max)
                                .then_some(((p - c).norm(), i, q, radial))
                        })
                        .collect();
                inside.sort_by(|a, b| a.0.total_cmp(&b.0));
                cfg.radii
                    .iter()
                    .map(|&r| {
                        let mut within: Vec<(usize, Vector3<f64>)> = inside
                            .iter()
                            .filter(|e| e.3 < r)
                            .map(|e| (e.1, e.2))
                            .collect();
                        if within.is_empty() {
                            within.push((seed, Vector3::zeros()));
                        }
                        (0..s)
                            .map(|k| within[sample_slot(within.len(), k, s)])
                            .collect()
                    })
                    .collect()
            })
            .collect();
        let (mut indices, mut local) = (Vec::new(), Vec::new());
        for (ri, &r) in cfg.radii.iter().enumerate() {
            let (mut idx, mut loc) = (
                Vec::with_capacity(seeds.len() * s),
                Vec::with_capacity(seeds.len() * NUM_ANGLES * s * 3),
            );
            for per_radius in &chosen {
                let chosen = &per_radius[ri];
                idx.extend(chosen.iter().map(|(i, _)| *i as u32));
                for (sin, cos) in &spins {
                    for (_, q) in chosen {
                        // Coordinates in the frame spun by the bin's angle about the approach (x).
                        loc.extend([
                            (q.x / r) as f32,
                            ((cos * q.y + sin * q.z) / r) as f32,
                            ((cos * q.z - sin * q.y) / r) as f32,
                        ]);
                    }
                }
            }
            indices.push(Tensor::from_vec(idx, (seeds.len(), s), device)?);
            local.push(Tensor::from_vec(
                loc,
                (seeds.len(), NUM_ANGLES, s, 3),
                device,
            )?);
        }
        Ok(Self { indices, local })
    }
}

/// The points chosen for one cylinder: (index into the cloud, gripper-frame coordinates).
type Chosen = Vec<(usize, Vector3<f64>)>;

/// Which of `n` distance-sorted cylinder points fills sample slot `k` of `s`: spread evenly over the
/// whole cylinder (the nearest few alone span ~1.5 cm at 4096 points and hide the object's extent),
/// repeating when there are fewer than `s`.
fn sample_slot(n: usize, k: usize, s: usize) -> usize {
    if n >= s {
        k * n / s
    } else {
        k % n
    }
}

/// Head outputs per seed (eq. 6: G = {θ, d, w, s, T}).
#[derive(Debug, Clone)]
pub struct GraspPrediction {
    /// In-plane rotation logits `[M, 12]`.
    pub angle_logits: Tensor,
    /// Grasp score per (angle, depth) `[M, 12, 4]`.
    pub score: Tensor,
    /// Jaw width per (angle, depth), m `[M, 12, 4]`.
    pub width: Tensor,
    /// Tolerance T per (angle, depth), rad `[M, 12, 4]`.
    pub tolerance: Tensor,
    /// Per-radius group features `[M, G]`, for the manifold regulariser.
    pub scale_features: Vec<Tensor>,
}

/// Checkpoint names: `group{k}.{0,2}`, `operation.{0,2}`, `tolerance.{0,2}`, `hyperbolic`, `spherical`.
#[derive(Debug, Clone)]
pub struct GraspHeads {
    cfg: GraspHeadConfig,
    groups: Vec<(Linear, Linear)>,
    op_a: Linear,
    op_b: Linear,
    tol_a: Linear,
    tol_b: Linear,
    hyperbolic: Linear,
    spherical: Linear,
    width: Option<(Linear, Linear)>,
}

/// Operation-head outputs per angle bin: the rotation logit, then score and width per depth.
const OP_OUTPUTS: usize = 1 + 2 * DEPTHS_M.len();

impl GraspHeads {
    /// Creates the parameters under `vb`.
    pub fn load(vb: VarBuilder, cfg: &GraspHeadConfig) -> Result<Self> {
        let (c, g, k) = (cfg.channels, cfg.group_channels, cfg.radii.len());
        let groups = (0..k)
            .map(|i| {
                Ok((
                    linear(3, g, vb.pp(format!("group{i}.0")))?,
                    linear(g, g, vb.pp(format!("group{i}.2")))?,
                ))
            })
            .collect::<Result<_>>()?;
        Ok(Self {
            cfg: cfg.clone(),
            groups,
            op_a: linear(g * k + c, g, vb.pp("operation.0"))?,
            op_b: linear(g, OP_OUTPUTS, vb.pp("operation.2"))?,
            tol_a: linear(g * k + c, g, vb.pp("tolerance.0"))?,
            tol_b: linear(g, DEPTHS_M.len(), vb.pp("tolerance.2"))?,
            hyperbolic: linear(g, cfg.manifold_dim, vb.pp("hyperbolic"))?,
            spherical: linear(g, cfg.manifold_dim, vb.pp("spherical"))?,
            width: cfg
                .width_head
                .then(|| {
                    Ok::<_, candle_core::Error>((
                        linear(g * k + c, g, vb.pp("width.0"))?,
                        linear(g, DEPTHS_M.len(), vb.pp("width.2"))?,
                    ))
                })
                .transpose()?,
        })
    }

    /// `seed_feats`: the seeds' fused features `[M, C]`. Returns the predictions for the grouped seeds.
    ///
    /// Every angle bin is scored by the same networks on the cylinder seen in that bin's gripper frame:
    /// the head is equivariant to the in-plane rotation by construction, so each frame teaches all
    /// 12 bins at once (a head reading one pooled feature has to learn each bin's frame separately
    /// and, on this budget, does not: its rotation loss stays at ln 12). The cylinders are encoded
    /// from their geometry alone, a PointNet per radius on the local coordinates, and meet the seed's
    /// deep feature after pooling: with the deep features of every cylinder point at its input, the
    /// 3 coordinate channels drowned among C feature channels, the heads learnt no angle, and their
    /// gradient through those features kept the encoder from learning even objectness.
    pub fn forward(&self, seed_feats: &Tensor, groups: &CylinderGroups) -> Result<GraspPrediction> {
        let mut per_radius = Vec::with_capacity(self.groups.len());
        for ((a, b), loc) in self.groups.iter().zip(&groups.local) {
            per_radius.push(cylinder_pointnet_max(loc, a, b)?); // [M, A, G]
        }
        let (m, c) = seed_feats.dims2()?;
        per_radius.push(
            seed_feats
                .reshape((m, 1, c))?
                .broadcast_as((m, NUM_ANGLES, c))?
                .contiguous()?,
        );
        let all = Tensor::cat(&per_radius, 2)?; // [M, A, G·K + C]
        per_radius.pop();
        let d = DEPTHS_M.len();
        let ops = self.op_b.forward(&self.op_a.forward(&all)?.relu()?)?; // [M, A, 1 + 2D]
        let angle_logits = ops.narrow(2, 0, 1)?.squeeze(2)?.contiguous()?;
        let score = ops.narrow(2, 1, d)?.contiguous()?;
        let width = match &self.width {
            Some((a, b)) => b.forward(&a.forward(&all)?.relu()?)?,
            None => ops.narrow(2, 1 + d, d)?.contiguous()?,
        };
        let tolerance = self
            .tol_b
            .forward(&self.tol_a.forward(&all)?.relu()?)?
            .reshape((m, NUM_ANGLES, d))?;
        // Eq. 17 ties the scales together through their angle-pooled features.
        let scale_features = per_radius
            .iter()
            .map(|f| f.mean(1))
            .collect::<Result<_>>()?;
        Ok(GraspPrediction {
            angle_logits,
            score,
            width,
            tolerance,
            scale_features,
        })
    }

    /// Eq. 17 over the per-radius features: each mapped to the Poincaré ball (eq. 14) and the sphere
    /// (eq. 15) through its own linear layer, pairwise geodesic distances (eq. 18-19) averaged.
    pub fn manifold_loss(
        &self,
        pred: &GraspPrediction,
        lambda_hyp: f64,
        lambda_sph: f64,
    ) -> Result<Tensor> {
        let c = self.cfg.curvature;
        let p: Vec<Tensor> = pred
            .scale_features
            .iter()
            .map(|f| poincare_exp0(&self.hyperbolic.forward(f)?, c))
            .collect::<Result<_>>()?;
        let u: Vec<Tensor> = pred
            .scale_features
            .iter()
            .map(|f| sphere_exp_north(&self.spherical.forward(f)?, c))
            .collect::<Result<_>>()?;
        multi_manifold_regulariser(&p, &u, c, lambda_hyp, lambda_sph)
    }
}

/// Index of the largest entry along the last axis.
pub fn argmax_last(x: &Tensor) -> Result<Vec<u32>> {
    x.argmax(D::Minus1)?.flatten_all()?.to_vec1()
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Var};
    use candle_nn::VarMap;

    #[test]
    fn heads_shapes_manifold_loss_and_gradients() {
        let dev = Device::Cpu;
        let cfg = GraspHeadConfig {
            channels: 6,
            group_channels: 8,
            radii: vec![0.01, 0.03],
            samples: 5,
            manifold_dim: 4,
            ..GraspHeadConfig::default()
        };
        let map = VarMap::new();
        let heads = GraspHeads::load(
            VarBuilder::from_varmap(&map, DType::F32, &dev).pp("heads"),
            &cfg,
        )
        .unwrap();
        let pts: Vec<Point3<f64>> = (0..300)
            .map(|i| {
                Point3::new(
                    (i % 20) as f64 * 0.003,
                    (i / 20) as f64 * 0.003,
                    0.5 + (i % 7) as f64 * 0.001,
                )
            })
            .collect();
        let seeds = vec![10, 100, 250];
        let approaches = vec![Vector3::z(); 3];
        let groups = CylinderGroups::build(&pts, &seeds, &approaches, &cfg, &dev).unwrap();
        assert_eq!(groups.local[0].dims(), &[3, NUM_ANGLES, 5, 3]);
        let feats = Var::randn(0f32, 1.0, (3, 6), &dev).unwrap();
        let pred = heads.forward(feats.as_tensor(), &groups).unwrap();
        assert_eq!(pred.score.dims(), &[3, 12, 4]);
        assert_eq!(pred.angle_logits.dims(), &[3, 12]);
        let reg = heads.manifold_loss(&pred, 0.05, 0.05).unwrap();
        assert!(reg.to_scalar::<f32>().unwrap() > 0.0);
        let loss = (pred.score.sqr().unwrap().mean_all().unwrap()
            + pred.width.mean_all().unwrap()
            + pred.angle_logits.sqr().unwrap().mean_all().unwrap()
            + pred.tolerance.sqr().unwrap().mean_all().unwrap()
            + reg)
            .unwrap();
        let grads = loss.backward().unwrap();
        crate::grad_check::assert_every_parameter_learns(&map, &grads, |_| false);
    }

    #[test]
    fn cylinders_follow_the_approach() {
        let dev = Device::Cpu;
        let cfg = GraspHeadConfig {
            radii: vec![0.005],
            samples: 4,
            ..GraspHeadConfig::default()
        };
        // A column of points along z and one off to the side.
        let mut pts: Vec<Point3<f64>> = (0..10)
            .map(|i| Point3::new(0.0, 0.0, 0.5 + i as f64 * 0.003))
            .collect();
        pts.push(Point3::new(0.02, 0.0, 0.5));
        let g = CylinderGroups::build(&pts, &[0], &[Vector3::z()], &cfg, &dev).unwrap();
        let idx: Vec<Vec<u32>> = g.indices[0].to_vec2().unwrap();
        assert!(idx[0].iter().all(|&i| i < 10), "{idx:?}");
    }

    /// The grouping as first written (every point tested against every seed's cylinder of every
    /// radius): the k-d tree version must give the same tensors, bit for bit.
    fn build_by_scanning(
        points: &[Point3<f64>],
        seeds: &[usize],
        approaches: &[Vector3<f64>],
        cfg: &GraspHeadConfig,
    ) -> (Vec<Vec<u32>>, Vec<Vec<f32>>) {
        let s = cfg.samples;
        let spins: Vec<(f64, f64)> = (0..NUM_ANGLES).map(|a| angle_of(a).sin_cos()).collect();
        let (mut indices, mut local) = (Vec::new(), Vec::new());
        for &r in &cfg.radii {
            let (mut idx, mut loc) = (Vec::new(), Vec::new());
            for (&seed, a) in seeds.iter().zip(approaches) {
                let rot = approach_to_rotation(a, 0.0);
                let c = points[seed];
                let mut inside: Vec<(f64, usize, Vector3<f64>)> = points
                    .iter()
                    .enumerate()
                    .filter_map(|(i, p)| {
                        let q = rot.transpose() * (p - c);
                        let radial = (q.y * q.y + q.z * q.z).sqrt();
                        (q.x > cfg.height.0 && q.x < cfg.height.1 && radial < r).then_some((
                            (p - c).norm(),
                            i,
                            q,
                        ))
                    })
                    .collect();
                inside.sort_by(|a, b| a.0.total_cmp(&b.0));
                if inside.is_empty() {
                    inside.push((0.0, seed, Vector3::zeros()));
                }
                let chosen: Vec<(usize, Vector3<f64>)> = (0..s)
                    .map(|k| {
                        let (_, i, q) = inside[sample_slot(inside.len(), k, s)];
                        (i, q)
                    })
                    .collect();
                idx.extend(chosen.iter().map(|(i, _)| *i as u32));
                for (sin, cos) in &spins {
                    for (_, q) in &chosen {
                        loc.extend([
                            (q.x / r) as f32,
                            ((cos * q.y + sin * q.z) / r) as f32,
                            ((cos * q.z - sin * q.y) / r) as f32,
                        ]);
                    }
                }
            }
            indices.push(idx);
            local.push(loc);
        }
        (indices, local)
    }

    #[test]
    fn the_tree_query_groups_exactly_as_a_scan_of_every_point() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        // A table with objects: dense, with exact duplicates and points on cylinder boundaries.
        let mut pts: Vec<Point3<f64>> = (0..3000)
            .map(|_| {
                Point3::new(
                    rng.random_range(-0.15..0.15),
                    rng.random_range(-0.15..0.15),
                    0.6 - rng.random_range(0.0..0.06) * f64::from(rng.random_bool(0.4) as u8),
                )
            })
            .collect();
        pts.extend_from_within(..50);
        pts.push(pts[3] + Vector3::new(0.0, 0.0, -0.04));
        let seeds: Vec<usize> = (0..120).map(|i| i * 25).collect();
        let approaches: Vec<Vector3<f64>> = seeds
            .iter()
            .map(|_| {
                Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    1.0,
                )
                .normalize()
            })
            .collect();
        let cfg = GraspHeadConfig::default();
        let g = CylinderGroups::build(&pts, &seeds, &approaches, &cfg, &Device::Cpu).unwrap();
        let (idx, loc) = build_by_scanning(&pts, &seeds, &approaches, &cfg);
        for r in 0..cfg.radii.len() {
            let got: Vec<u32> = g.indices[r].flatten_all().unwrap().to_vec1().unwrap();
            assert_eq!(got, idx[r], "radius {r}");
            let got: Vec<f32> = g.local[r].flatten_all().unwrap().to_vec1().unwrap();
            assert!(
                got.iter()
                    .zip(&loc[r])
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "radius {r}"
            );
        }
    }
}
