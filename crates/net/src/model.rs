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
use crate::hierarchy::{Hierarchy, NET_UNITS_PER_M};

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

/// Ground truth that replaces the branch's own choices during training (teacher forcing).
#[derive(Debug, Clone)]
pub struct Teacher {
    /// Seed indices into the cloud.
    pub seeds: Vec<usize>,
    /// The approach of each seed (unit, camera frame).
    pub approaches: Vec<Vector3<f64>>,
}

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

    /// Runs the branch on a cloud (camera frame, m). `teacher` overrides the seeds and their approaches
    /// (training); `None` uses eq. 10 and the view head's best view.
    pub fn forward(
        &self,
        points: &[Point3<f64>],
        teacher: Option<&Teacher>,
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
        // Input features: coordinates relative to the cloud centre, cm.
        let rel: Vec<f32> = points
            .iter()
            .flat_map(|p| {
                (p.coords - centre)
                    .iter()
                    .map(|v| (v * NET_UNITS_PER_M) as f32)
                    .collect::<Vec<_>>()
            })
            .collect();
        let feats = self
            .encoder
            .forward(&h, &Tensor::from_vec(rel, (points.len(), 3), device)?)?;
        let (scores, seeds) =
            self.generation
                .forward(points, &feats, teacher.map(|t| t.seeds.as_slice()))?;
        let approaches = match teacher {
            Some(t) => t.approaches.clone(),
            None => argmax_last(&seeds.view_scores)?
                .iter()
                .map(|&v| -self.grid.views()[v as usize])
                .collect(),
        };
        let groups =
            CylinderGroups::build(points, &seeds.indices, &approaches, &self.cfg.heads, device)?;
        let grasps = self.heads.forward(&seeds.features, &groups)?;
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
            crate::seeded::seeded_var_builder(&map, 0, &dev),
            &tiny_config(),
        )
        .unwrap();
        let pts: Vec<Point3<f64>> = (0..400)
            .map(|i| Point3::new((i % 20) as f64 * 0.003, (i / 20) as f64 * 0.003, 0.5))
            .collect();
        let fwd = net.forward(&pts, None, &dev).unwrap();
        // At most M seeds, all among the points the objectness head calls foreground (if any is).
        let m = fwd.seeds.indices.len();
        assert!((1..=16).contains(&m), "{m} seeds");
        let p_obj: Vec<f32> = candle_nn::ops::softmax(&fwd.points.objectness, 1)
            .unwrap()
            .narrow(1, 1, 1)
            .unwrap()
            .squeeze(1)
            .unwrap()
            .to_vec1()
            .unwrap();
        if p_obj
            .iter()
            .any(|&p| p > crate::generation::FOREGROUND_PROB)
        {
            assert!(fwd
                .seeds
                .indices
                .iter()
                .all(|&i| p_obj[i] > crate::generation::FOREGROUND_PROB));
        }
        let g = net.decode(&pts, &fwd).unwrap();
        assert!(!g.is_empty() && g.len() <= 16);
        assert!(g
            .grasps
            .iter()
            .all(|g| g.width >= 0.0 && g.width <= MAX_WIDTH_M && g.is_finite()));
    }
}
