//! Scene-aware grasp generation (Sec. III-C): objectness σ_o and graspness σ_g heads, utility-aware
//! seed sampling (eq. 10), explicit primitives of each seed's neighbourhood (eq. 11-13), their adaptive
//! fusion with the deep features, and approach-direction prediction over the 300 views.

use candle_core::{Device, Module, Result, Tensor, D};
use candle_nn::{linear, Linear, VarBuilder};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use mmgrasp_geometry::local_geometry::{primitives, PRIMITIVE_DIM};
use mmgrasp_geometry::sampling::utility_farthest_point_sampling;
use mmgrasp_geometry::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::view_head::ViewHead;

/// Sizes of the generation module.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GenerationConfig {
    /// Per-point feature channels from the encoder.
    pub channels: usize,
    /// Seeds M per scene.
    pub seeds: usize,
    /// Radius r of the primitives' neighbourhood, m.
    pub primitive_radius: f64,
    /// Use utility-aware sampling and explicit primitives (false: plain FPS and deep features only,
    /// the paper's Fig. 4 ablation).
    pub scene_aware: bool,
}

impl Default for GenerationConfig {
    fn default() -> Self {
        Self {
            channels: 32,
            seeds: 256,
            primitive_radius: 0.01,
            scene_aware: true,
        }
    }
}

/// Where eq. 13's normal sits in the primitive vector `[χ_p, χ_l, χ_s, n, κ, ζ, f_rel]`.
const NORMAL_OFFSET: usize = 3;

/// Objectness probability above which a point may become a seed.
pub const FOREGROUND_PROB: f32 = 0.5;

/// Eq. 10 restricted to the `candidate` points (all points if none is a candidate): indices into
/// `points` of at most `m` seeds.
pub fn utility_seeds(
    points: &[Point3<f64>],
    utility: &[f64],
    candidate: &[bool],
    m: usize,
) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..points.len()).filter(|&i| candidate[i]).collect();
    if idx.is_empty() {
        idx = (0..points.len()).collect();
    }
    let sub: Vec<Point3<f64>> = idx.iter().map(|&i| points[i]).collect();
    let u: Vec<f64> = idx.iter().map(|&i| utility[i]).collect();
    utility_farthest_point_sampling(&sub, &u, m)
        .into_iter()
        .map(|j| idx[j])
        .collect()
}

fn sigmoid(x: &Tensor) -> Result<Tensor> {
    // Composed so its gradient is candle's own (1 / (1 + e^-x)).
    (x.neg()?.exp()? + 1.0)?.recip()
}

/// Checkpoint names: `objectness`, `graspness`, `primitives.{0,2}`, `gate`, `view.{feature,geometry,out}`.
#[derive(Debug, Clone)]
pub struct SceneAwareGeneration {
    cfg: GenerationConfig,
    objectness: Linear,
    graspness: Linear,
    /// Primitive embedding (2 layers) and gate; absent in the ablation without explicit primitives.
    fusion: Option<(Linear, Linear, Linear)>,
    view: ViewHead,
}

/// Per-point outputs.
#[derive(Debug, Clone)]
pub struct PointScores {
    /// Objectness logits `[N, 2]` (background, object).
    pub objectness: Tensor,
    /// Graspness `[N]` (regressed, ≈ the fraction of good label grasps near the point).
    pub graspness: Tensor,
}

/// Seed outputs.
#[derive(Debug, Clone)]
pub struct Seeds {
    /// Indices of the seeds in the cloud.
    pub indices: Vec<usize>,
    /// Fused seed features `[M, C]`.
    pub features: Tensor,
    /// Approach-view scores `[M, 300]`: regressed quality of the best grasp along each view.
    pub view_scores: Tensor,
}

impl SceneAwareGeneration {
    /// Creates the parameters under `vb`.
    pub fn load(vb: VarBuilder, cfg: &GenerationConfig) -> Result<Self> {
        let c = cfg.channels;
        Ok(Self {
            cfg: cfg.clone(),
            objectness: linear(c, 2, vb.pp("objectness"))?,
            graspness: linear(c, 1, vb.pp("graspness"))?,
            fusion: if cfg.scene_aware {
                Some((
                    linear(PRIMITIVE_DIM, c, vb.pp("primitives.0"))?,
                    linear(c, c, vb.pp("primitives.2"))?,
                    linear(2 * c, c, vb.pp("gate"))?,
                ))
            } else {
                None
            },
            view: ViewHead::load(vb.pp("view"), c)?,
        })
    }

    /// σ_o and σ_g heads on per-point features `[N, C]`.
    pub fn point_scores(&self, feats: &Tensor) -> Result<PointScores> {
        Ok(PointScores {
            objectness: self.objectness.forward(feats)?,
            graspness: self.graspness.forward(feats)?.squeeze(D::Minus1)?,
        })
    }

    /// The same module choosing `seeds` seeds per scene (an inference setting: no parameter
    /// depends on M).
    pub fn with_seeds(&self, seeds: usize) -> Self {
        let mut g = self.clone();
        g.cfg.seeds = seeds;
        g
    }

    /// Chooses M seeds: eq. 10 with σ_o = P(object) and σ_g = graspness clamped to [0, 1], among the
    /// points the objectness head calls foreground (GSNet's masking; eq. 10's weight alone, at most
    /// e² ≈ 7.4, still lets far table points win); plain FPS over the cloud in the ablation.
    pub fn select_seeds(&self, points: &[Point3<f64>], scores: &PointScores) -> Result<Vec<usize>> {
        let m = self.cfg.seeds.min(points.len());
        if !self.cfg.scene_aware {
            return Ok(mmgrasp_geometry::sampling::farthest_point_sampling(
                points, m, 0.0,
            ));
        }
        let p_obj: Vec<f32> = candle_nn::ops::softmax(&scores.objectness, 1)?
            .narrow(1, 1, 1)?
            .squeeze(1)?
            .to_vec1()?;
        let g: Vec<f32> = scores.graspness.clamp(0f32, 1f32)?.to_vec1()?;
        let utility: Vec<f64> = p_obj
            .iter()
            .zip(&g)
            .map(|(o, g)| f64::from(*o + *g))
            .collect();
        let foreground: Vec<bool> = p_obj.iter().map(|&o| o > FOREGROUND_PROB).collect();
        Ok(utility_seeds(points, &utility, &foreground, m))
    }

    /// Explicit primitives of the seeds `[M, 11]` (zeros where a neighbourhood is too sparse).
    pub fn seed_primitives(
        &self,
        points: &[Point3<f64>],
        seeds: &[usize],
        device: &Device,
    ) -> Result<Tensor> {
        let coords: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let tree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(&coords);
        let r = self.cfg.primitive_radius;
        let camera = Point3::origin();
        let mut v = Vec::with_capacity(seeds.len() * PRIMITIVE_DIM);
        for &s in seeds {
            let p = points[s];
            let nbrs: Vec<Point3<f64>> = tree
                .within_unsorted::<SquaredEuclidean>(&coords[s], r * r)
                .iter()
                .map(|n| points[n.item as usize])
                .collect();
            let f = primitives(&p, &nbrs, r, &camera)
                .map(|x| x.to_vec())
                .unwrap_or([0.0; PRIMITIVE_DIM]);
            // Offsets in cm so they share the other entries' scale.
            v.extend(f.iter().enumerate().map(|(i, x)| {
                if i >= 8 {
                    (x * 100.0) as f32
                } else {
                    *x as f32
                }
            }));
        }
        Tensor::from_vec(v, (seeds.len(), PRIMITIVE_DIM), device)
    }

    /// Adaptive fusion: a learned gate g = σ(W [f_deep; e]) mixes the deep features with the embedded
    /// primitives e = MLP(f_exp), `g ⊙ e + (1 - g) ⊙ f_deep`. `seed_feats`: `[M, C]`,
    /// `prims`: `[M, 11]`; returns `[M, C]`.
    pub fn fuse(&self, seed_feats: &Tensor, prims: &Tensor) -> Result<Tensor> {
        let fused = match &self.fusion {
            Some((prim_a, prim_b, gate)) => {
                let e = prim_b.forward(&prim_a.forward(prims)?.relu()?)?;
                let g = sigmoid(&gate.forward(&Tensor::cat(&[seed_feats, &e], 1)?)?)?;
                ((&g * &e)? + (g.affine(-1.0, 1.0)? * seed_feats)?)?
            }
            None => seed_feats.clone(),
        };
        Ok(fused)
    }

    /// The whole module on a cloud: scores, seeds (`given`, during training, or chosen by eq. 10), fused
    /// features and view scores.
    pub fn forward(
        &self,
        points: &[Point3<f64>],
        feats: &Tensor,
        given: Option<&[usize]>,
    ) -> Result<(PointScores, Seeds)> {
        let scores = self.point_scores(feats)?;
        let indices = match given {
            Some(g) => g.to_vec(),
            None => self.select_seeds(points, &scores)?,
        };
        Ok((scores, self.seed_rows(points, feats, indices)?))
    }

    /// The seeds at `indices` (into `points`): their fused features (eq. 11-13) and view scores,
    /// from the encoder's per-point features `feats` `[N, C]`.
    pub fn seed_rows(
        &self,
        points: &[Point3<f64>],
        feats: &Tensor,
        indices: Vec<usize>,
    ) -> Result<Seeds> {
        let idx = Tensor::from_vec(
            indices.iter().map(|&i| i as u32).collect::<Vec<_>>(),
            indices.len(),
            feats.device(),
        )?;
        let seed_feats = feats.index_select(&idx, 0)?;
        let prims = self.seed_primitives(points, &indices, feats.device())?;
        let features = self.fuse(&seed_feats, &prims)?;
        // The view head sees eq. 13's normal only where the primitives are part of the model.
        let normals: Vec<Vector3<f64>> = if self.cfg.scene_aware {
            prims
                .narrow(1, NORMAL_OFFSET, 3)?
                .to_vec2::<f32>()?
                .iter()
                .map(|n| Vector3::new(f64::from(n[0]), f64::from(n[1]), f64::from(n[2])))
                .collect()
        } else {
            vec![Vector3::zeros(); indices.len()]
        };
        let seed_points: Vec<Point3<f64>> = indices.iter().map(|&i| points[i]).collect();
        let view_scores = self.view.forward(&features, &seed_points, &normals)?;
        Ok(Seeds {
            indices,
            features,
            view_scores,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Var};
    use candle_nn::VarMap;
    use mmgrasp_geometry::views::NUM_VIEWS;

    #[test]
    fn seeds_primitives_fusion_and_gradients() {
        let dev = Device::Cpu;
        let map = VarMap::new();
        let cfg = GenerationConfig {
            channels: 8,
            seeds: 12,
            primitive_radius: 0.02,
            scene_aware: true,
        };
        let gen = SceneAwareGeneration::load(
            VarBuilder::from_varmap(&map, DType::F32, &dev).pp("generation"),
            &cfg,
        )
        .unwrap();
        let pts: Vec<Point3<f64>> = (0..200)
            .map(|i| Point3::new((i % 20) as f64 * 0.004, (i / 20) as f64 * 0.004, 0.5))
            .collect();
        let feats = Var::randn(0f32, 1.0, (200, 8), &dev).unwrap();
        let (scores, seeds) = gen.forward(&pts, feats.as_tensor(), None).unwrap();
        assert_eq!(scores.objectness.dims(), &[200, 2]);
        assert_eq!(seeds.indices.len(), 12);
        assert_eq!(seeds.view_scores.dims(), &[12, NUM_VIEWS]);
        let prims: Vec<Vec<f32>> = gen
            .seed_primitives(&pts, &seeds.indices, &dev)
            .unwrap()
            .to_vec2()
            .unwrap();
        // A plane facing the camera: planarity ~0, normal ~ -z (towards the origin).
        assert!(
            prims.iter().all(|p| p[0].abs() < 1e-3 && p[5] < -0.99),
            "{:?}",
            prims[0]
        );
        let loss = (seeds.view_scores.sqr().unwrap().mean_all().unwrap()
            + scores.objectness.sqr().unwrap().mean_all().unwrap()
            + scores.graspness.sqr().unwrap().mean_all().unwrap())
        .unwrap();
        let grads = loss.backward().unwrap();
        crate::grad_check::assert_every_parameter_learns(&map, &grads, |_| false);
    }
}
