//! Approach-direction prediction over the 300 views (Sec. III-C, the last step of scene-aware
//! generation): a score per (seed, view), the regressed quality of the best grasp along that view.
//!
//! A linear layer from the seed feature to 300 outputs must learn every view's direction on its own,
//! and measured on the default benchmark its best view had a good label for only 16 % of the seeds
//! (against 62 % for the ground-truth view, and AP 15.7 vs 45.2 on scenes 100-104 with everything
//! else equal). Here each view is scored from the seed's feature *and* that view's geometry relative
//! to the seed: its approach direction, and its cosine with the seed's surface normal (eq. 13's n) and
//! with the camera ray, so "approach against the surface, from the visible side" is one weight away
//! and the feature refines it per shape.

use candle_core::{Module, Result, Tensor, D};
use candle_nn::{linear, linear_no_bias, Linear, VarBuilder};
use mmgrasp_geometry::views::{ViewGrid, NUM_VIEWS};
use mmgrasp_geometry::{Point3, Vector3};

/// Per-view geometric inputs: approach (3), cos(approach, normal), cos(approach, camera ray).
pub const VIEW_GEOMETRY_DIM: usize = 5;

/// Checkpoint names: `feature`, `geometry`, `out`.
#[derive(Debug, Clone)]
pub struct ViewHead {
    feature: Linear,
    geometry: Linear,
    out: Linear,
    /// Approach directions of the views `[300, 3]` (camera frame: approach = -view).
    approaches: Vec<Vector3<f64>>,
}

impl ViewHead {
    /// `channels`: seed feature width C; the hidden width is the same.
    pub fn load(vb: VarBuilder, channels: usize) -> Result<Self> {
        Ok(Self {
            feature: linear(channels, channels, vb.pp("feature"))?,
            geometry: linear_no_bias(VIEW_GEOMETRY_DIM, channels, vb.pp("geometry"))?,
            out: linear(channels, 1, vb.pp("out"))?,
            approaches: ViewGrid::default().views().iter().map(|v| -v).collect(),
        })
    }

    /// The geometric inputs `[M, 300, 5]` of seeds at `points` with unit `normals` (zero where
    /// unknown, e.g. in the ablation without primitives).
    fn geometry_inputs(
        &self,
        points: &[Point3<f64>],
        normals: &[Vector3<f64>],
        device: &candle_core::Device,
    ) -> Result<Tensor> {
        let mut g = Vec::with_capacity(points.len() * NUM_VIEWS * VIEW_GEOMETRY_DIM);
        for (p, n) in points.iter().zip(normals) {
            let ray = p.coords.try_normalize(1e-12).unwrap_or_else(Vector3::z);
            for a in &self.approaches {
                g.extend([a.x, a.y, a.z, a.dot(n), a.dot(&ray)].map(|x| x as f32));
            }
        }
        Tensor::from_vec(g, (points.len(), NUM_VIEWS, VIEW_GEOMETRY_DIM), device)
    }

    /// View scores `[M, 300]` of seeds with fused features `[M, C]` at `points` (camera frame, m) with
    /// `normals`.
    pub fn forward(
        &self,
        features: &Tensor,
        points: &[Point3<f64>],
        normals: &[Vector3<f64>],
    ) -> Result<Tensor> {
        let g =
            self.geometry
                .forward(&self.geometry_inputs(points, normals, features.device())?)?;
        let f = self.feature.forward(features)?.unsqueeze(1)?;
        let h = g.broadcast_add(&f)?.relu()?;
        self.out.forward(&h)?.squeeze(D::Minus1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;
    use candle_nn::{Optimizer, VarMap};

    #[test]
    fn shapes_gradients_and_it_can_learn_approach_against_the_normal() {
        let dev = Device::Cpu;
        let map = VarMap::new();
        let head = ViewHead::load(
            crate::seeded::seeded_var_builder(&map, 0, &dev).pp("view"),
            8,
        )
        .unwrap();
        // Seeds on surfaces with random normals; the best view approaches against the normal.
        let m = 16;
        let normals: Vec<Vector3<f64>> = (0..m)
            .map(|i| {
                let t = i as f64 * 0.7;
                Vector3::new(t.cos(), t.sin(), -1.0).normalize()
            })
            .collect();
        let points: Vec<Point3<f64>> = (0..m)
            .map(|i| Point3::new(0.01 * i as f64, 0.0, 0.5))
            .collect();
        let target: Vec<f32> = normals
            .iter()
            .flat_map(|n| {
                head.approaches
                    .iter()
                    .map(|a| (-a.dot(n)).max(0.0) as f32)
                    .collect::<Vec<_>>()
            })
            .collect();
        let target = Tensor::from_vec(target, (m, NUM_VIEWS), &dev).unwrap();
        // Features carry no information about the normal: the geometry inputs must do the work.
        let feats = Tensor::from_vec(
            (0..m * 8)
                .map(|i| ((i * 37 % 11) as f32 - 5.0) * 0.1)
                .collect::<Vec<_>>(),
            (m, 8),
            &dev,
        )
        .unwrap();
        let mut opt = candle_nn::AdamW::new_lr(map.all_vars(), 1e-2).unwrap();
        let loss_of = |opt: &mut candle_nn::AdamW, step: bool| {
            let s = head.forward(&feats, &points, &normals).unwrap();
            assert_eq!(s.dims(), &[m, NUM_VIEWS]);
            let l = (s - &target).unwrap().sqr().unwrap().mean_all().unwrap();
            if step {
                opt.backward_step(&l).unwrap();
            }
            l.to_scalar::<f32>().unwrap()
        };
        let s = head.forward(&feats, &points, &normals).unwrap();
        let grads = s.sqr().unwrap().mean_all().unwrap().backward().unwrap();
        crate::grad_check::assert_every_parameter_learns(&map, &grads, |_| false);
        let before = loss_of(&mut opt, false);
        for _ in 0..400 {
            loss_of(&mut opt, true);
        }
        let after = loss_of(&mut opt, false);
        assert!(after < 0.2 * before, "{before} -> {after}");
        // The learnt best view of every seed is within ~25° of the anti-normal.
        let best =
            crate::grasp_head::argmax_last(&head.forward(&feats, &points, &normals).unwrap())
                .unwrap();
        for (b, n) in best.iter().zip(&normals) {
            assert!(
                head.approaches[*b as usize].dot(n) < -0.9,
                "view {b}: cos {}",
                head.approaches[*b as usize].dot(n)
            );
        }
    }
}
