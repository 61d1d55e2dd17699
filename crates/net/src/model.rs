//! The geometric branch end to end (Stage 1): encoder (eq. 9) → scene-aware generation (eq. 10-13) →
//! cylinder groups and grasp heads (eq. 6) → ranked grasps.

use candle_core::{Device, Result, Tensor};
use candle_nn::VarBuilder;
use mmgrasp_geometry::group::{NMS_ROTATION_DEG, NMS_TRANSLATION_M};
use mmgrasp_geometry::views::{angle_of, approach_to_rotation, ViewGrid, DEPTHS_M, NUM_ANGLES};
use mmgrasp_geometry::{Grasp, GraspGroup, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::encoder::{EncoderConfig, PointTransformerUNet};
use crate::generation::{GenerationConfig, PointScores, SceneAwareGeneration, Seeds};
use crate::grasp_head::{
    argmax_last, CylinderGroups, GraspHeadConfig, GraspHeads, GraspPrediction,
};
use crate::hierarchy::Hierarchy;

/// Widest predicted opening, m.
pub const MAX_WIDTH_M: f64 = 0.1;

/// The geometric branch's configuration (serde, one per trained model).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct GeometricConfig {
    /// Encoder sizes.
    pub encoder: EncoderConfig,
    /// Generation sizes.
    pub generation: GenerationConfig,
    /// Head sizes.
    pub heads: GraspHeadConfig,
}

/// Chooses the approach of each seed (by its index in the cloud): teacher forcing during training.
pub type ApproachFn<'a> = &'a dyn Fn(&[usize]) -> Vec<Vector3<f64>>;

/// Everything one forward pass produces.
#[derive(Debug, Clone)]
pub struct Forward {
    /// Per-point objectness and graspness.
    pub points: PointScores,
    /// Seeds, their fused features and view logits.
    pub seeds: Seeds,
    /// The approach each seed was grouped along (unit, camera frame).
    pub approaches: Vec<Vector3<f64>>,
    /// Head outputs.
    pub grasps: GraspPrediction,
}

/// Encoder, generation and heads. Checkpoint prefixes: `encoder`, `generation`, `heads`.
#[derive(Debug, Clone)]
pub struct GeometricBranch {
    /// The configuration it was built from.
    pub cfg: GeometricConfig,
    encoder: PointTransformerUNet,
    generation: SceneAwareGeneration,
    heads: GraspHeads,
    grid: ViewGrid,
}

impl GeometricBranch {
    /// Creates (or loads, with a checkpoint-backed `vb`) the parameters.
    pub fn load(vb: VarBuilder, cfg: &GeometricConfig) -> Result<Self> {
        Ok(Self {
            cfg: cfg.clone(),
            encoder: PointTransformerUNet::load(vb.pp("encoder"), &cfg.encoder)?,
            generation: SceneAwareGeneration::load(vb.pp("generation"), &cfg.generation)?,
            heads: GraspHeads::load(vb.pp("heads"), &cfg.heads)?,
            grid: ViewGrid::default(),
        })
    }

    /// The heads (for the manifold loss).
    pub fn heads(&self) -> &GraspHeads {
        &self.heads
    }

    /// Runs the branch on a cloud (camera frame, m). `approaches` overrides the predicted approach of
    /// each seed (teacher forcing during training); `None` uses the view head's argmax.
    pub fn forward(
        &self,
        points: &[Point3<f64>],
        approaches: Option<ApproachFn<'_>>,
        device: &Device,
    ) -> Result<Forward> {
        let h = Hierarchy::build(
            points,
            &self.cfg.encoder.strides,
            self.cfg.encoder.k,
            device,
        )?;
        let centre =
            points.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / points.len().max(1) as f64;
        // Input features: coordinates relative to the cloud centre.
        let rel: Vec<f32> = points
            .iter()
            .flat_map(|p| {
                (p.coords - centre)
                    .iter()
                    .map(|v| *v as f32)
                    .collect::<Vec<_>>()
            })
            .collect();
        let feats = self
            .encoder
            .forward(&h, &Tensor::from_vec(rel, (points.len(), 3), device)?)?;
        let (scores, seeds) = self.generation.forward(points, &feats)?;
        let approaches = match approaches {
            Some(f) => f(&seeds.indices),
            None => argmax_last(&seeds.view_logits)?
                .iter()
                .map(|&v| -self.grid.views()[v as usize])
                .collect(),
        };
        let groups =
            CylinderGroups::build(points, &seeds.indices, &approaches, &self.cfg.heads, device)?;
        // The heads read the cloud's features with each seed's row replaced by its fused feature.
        let idx = Tensor::from_vec(
            seeds.indices.iter().map(|&i| i as u32).collect::<Vec<_>>(),
            seeds.indices.len(),
            device,
        )?;
        let feats = feats.index_add(&idx, &(&seeds.features - feats.index_select(&idx, 0)?)?, 0)?;
        let grasps = self.heads.forward(&feats, &groups)?;
        Ok(Forward {
            points: scores,
            seeds,
            approaches,
            grasps,
        })
    }

    /// Decodes a forward pass into grasps (camera frame): per seed the (rotation bin, depth) cell with
    /// the highest predicted score, weighted by the rotation head's probability of that bin (the
    /// rotation classifier alone is a hard target: a seed has ~4 valid bins of 12 in the labels), the
    /// predicted width; then NMS.
    pub fn decode(&self, points: &[Point3<f64>], fwd: &Forward) -> Result<GraspGroup> {
        let rot: Vec<Vec<f32>> = candle_nn::ops::softmax(&fwd.grasps.angle_logits, 1)?.to_vec2()?;
        let score: Vec<Vec<Vec<f32>>> = fwd.grasps.score.to_vec3()?;
        let width: Vec<Vec<Vec<f32>>> = fwd.grasps.width.to_vec3()?;
        let mut out = Vec::with_capacity(score.len());
        for (m, (&seed, a)) in fwd.seeds.indices.iter().zip(&fwd.approaches).enumerate() {
            let mut best = (0, 0, f32::NEG_INFINITY);
            for (k, row) in score[m].iter().enumerate().take(NUM_ANGLES) {
                for (d, &s) in row.iter().enumerate() {
                    let v = s * (0.5 + rot[m][k]);
                    if v > best.2 {
                        best = (k, d, v);
                    }
                }
            }
            let (k, d) = (best.0, best.1);
            let r = approach_to_rotation(a, angle_of(k));
            let w = f64::from(width[m][k][d]).clamp(0.0, MAX_WIDTH_M);
            out.push(
                Grasp::new(r, points[seed], w, DEPTHS_M[d]).with_score(f64::from(score[m][k][d])),
            );
        }
        Ok(GraspGroup::new(out).nms(NMS_TRANSLATION_M, NMS_ROTATION_DEG.to_radians()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::DType;
    use candle_nn::VarMap;

    pub fn tiny_config() -> GeometricConfig {
        GeometricConfig {
            encoder: EncoderConfig {
                in_channels: 3,
                channels: vec![8, 16],
                k: 6,
                strides: vec![4],
                shared_dim: 4,
            },
            generation: GenerationConfig {
                channels: 8,
                seeds: 16,
                primitive_radius: 0.01,
                scene_aware: true,
            },
            heads: GraspHeadConfig {
                channels: 8,
                group_channels: 8,
                radii: vec![0.01, 0.02],
                samples: 6,
                manifold_dim: 4,
                ..GraspHeadConfig::default()
            },
        }
    }

    #[test]
    fn untrained_branch_runs_end_to_end_to_grasps() {
        let dev = Device::Cpu;
        let map = VarMap::new();
        let net = GeometricBranch::load(
            VarBuilder::from_varmap(&map, DType::F32, &dev),
            &tiny_config(),
        )
        .unwrap();
        let pts: Vec<Point3<f64>> = (0..400)
            .map(|i| Point3::new((i % 20) as f64 * 0.003, (i / 20) as f64 * 0.003, 0.5))
            .collect();
        let fwd = net.forward(&pts, None, &dev).unwrap();
        assert_eq!(fwd.seeds.indices.len(), 16);
        let g = net.decode(&pts, &fwd).unwrap();
        assert!(!g.is_empty() && g.len() <= 16);
        assert!(g
            .grasps
            .iter()
            .all(|g| g.width >= 0.0 && g.width <= MAX_WIDTH_M && g.is_finite()));
    }
}
