//! The shared-attention point-transformer U-Net (Sec. III-B): per level an attention block (eq. 9),
//! transition down (linear + max over the pooling neighbourhood) and up (3-NN interpolation + skip).
//! Every skip-connected encoder / decoder pair owns one learnable φ_share that both of its attention
//! layers turn into their softmax bias.

use candle_core::{Module, Result, Tensor};
use candle_nn::{linear, Linear, VarBuilder};
use serde::{Deserialize, Serialize};

use crate::attention::{AttentionConfig, SharedVectorAttention};
use crate::hierarchy::Hierarchy;
use crate::norm::LayerNorm;

/// Encoder sizes.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct EncoderConfig {
    /// Input feature channels per point (e.g. 3 for xyz only).
    pub in_channels: usize,
    /// Channels per level, finest first.
    pub channels: Vec<usize>,
    /// Neighbours per attention / pooling neighbourhood.
    pub k: usize,
    /// Sampling stride between levels (`channels.len() - 1` of them).
    pub strides: Vec<usize>,
    /// Length of each φ_share; 0 disables shared attention (the ablation).
    pub shared_dim: usize,
}

impl Default for EncoderConfig {
    fn default() -> Self {
        Self {
            in_channels: 3,
            channels: vec![32, 64, 128],
            k: 16,
            strides: vec![4, 4],
            shared_dim: 16,
        }
    }
}

/// Attention + residual + layer norm.
#[derive(Debug, Clone)]
struct Block {
    attn: SharedVectorAttention,
    norm: LayerNorm,
}

impl Block {
    fn load(vb: VarBuilder, c: usize, cfg: &EncoderConfig) -> Result<Self> {
        let cfg = AttentionConfig {
            channels: c,
            neighbours: cfg.k,
            shared_dim: cfg.shared_dim,
        };
        Ok(Self {
            attn: SharedVectorAttention::load(vb.pp("attn"), &cfg)?,
            norm: LayerNorm::load(vb.pp("norm"), c)?,
        })
    }

    fn forward(
        &self,
        x: &Tensor,
        pos: &Tensor,
        knn: &Tensor,
        shared: Option<&Tensor>,
    ) -> Result<Tensor> {
        self.norm
            .forward(&(x + self.attn.forward(x, pos, knn, shared)?)?)?
            .relu()
    }
}

/// The encoder. Checkpoint names: `stem`, `enc{l}`, `down{l}`, `up{l}`, `dec{l}`, `share{l}`.
#[derive(Debug, Clone)]
pub struct PointTransformerUNet {
    stem: Linear,
    enc: Vec<Block>,
    down: Vec<Linear>,
    up: Vec<Linear>,
    dec: Vec<Block>,
    /// φ_share per level (empty in the "no shared attention" ablation).
    share: Vec<Tensor>,
}

impl PointTransformerUNet {
    /// Creates the parameters under `vb`.
    pub fn load(vb: VarBuilder, cfg: &EncoderConfig) -> Result<Self> {
        let n = cfg.channels.len();
        if cfg.strides.len() + 1 != n || n == 0 {
            candle_core::bail!(
                "{} levels need {} strides, found {}",
                n,
                n.saturating_sub(1),
                cfg.strides.len()
            );
        }
        let c = &cfg.channels;
        let stem = linear(cfg.in_channels, c[0], vb.pp("stem"))?;
        let enc = (0..n)
            .map(|l| Block::load(vb.pp(format!("enc{l}")), c[l], cfg))
            .collect::<Result<_>>()?;
        let down = (1..n)
            .map(|l| linear(c[l - 1], c[l], vb.pp(format!("down{l}"))))
            .collect::<Result<_>>()?;
        let up = (0..n - 1)
            .map(|l| linear(c[l + 1], c[l], vb.pp(format!("up{l}"))))
            .collect::<Result<_>>()?;
        let dec = (0..n - 1)
            .map(|l| Block::load(vb.pp(format!("dec{l}")), c[l], cfg))
            .collect::<Result<_>>()?;
        let share = if cfg.shared_dim > 0 {
            (0..n)
                .map(|l| {
                    vb.get_with_hints(
                        cfg.shared_dim,
                        &format!("share{l}"),
                        candle_nn::Init::Randn {
                            mean: 0.0,
                            stdev: 0.1,
                        },
                    )
                })
                .collect::<Result<_>>()?
        } else {
            Vec::new()
        };
        Ok(Self {
            stem,
            enc,
            down,
            up,
            dec,
            share,
        })
    }

    /// Whether the φ_share biases are learned (false for the "no shared attention" ablation).
    pub fn shared_attention(&self) -> bool {
        !self.share.is_empty()
    }

    /// `feats`: `[N_0, in_channels]` for the hierarchy's finest level. Returns the per-level features of
    /// the decoder, finest first (`[N_l, channels[l]]`; the last is the bottleneck), the multi-scale
    /// features the manifold branch uses.
    pub fn forward_levels(&self, h: &Hierarchy, feats: &Tensor) -> Result<Vec<Tensor>> {
        let n = self.enc.len();
        let mut skips = Vec::with_capacity(n);
        let mut x = self.stem.forward(feats)?;
        for l in 0..n {
            let lv = &h.levels[l];
            if l > 0 {
                let pool = lv
                    .pool
                    .as_ref()
                    .expect("coarse levels have pooling neighbourhoods");
                let (m, k) = pool.dims2()?;
                let y = self.down[l - 1].forward(&x)?;
                x = y
                    .index_select(&pool.flatten_all()?, 0)?
                    .reshape((m, k, y.dim(1)?))?
                    .max(1)?;
            }
            x = self.enc[l].forward(&x, &lv.pos, &lv.knn, self.share.get(l))?;
            skips.push(x.clone());
        }
        let mut out = vec![x.clone(); n];
        for l in (0..n - 1).rev() {
            let lv = &h.levels[l];
            let (idx, w) = lv
                .up
                .as_ref()
                .expect("fine levels have interpolation weights");
            let (m, k) = idx.dims2()?;
            let y = self.up[l].forward(&x)?;
            let interp = y
                .index_select(&idx.flatten_all()?, 0)?
                .reshape((m, k, y.dim(1)?))?
                .broadcast_mul(w)?
                .sum(1)?;
            x = self.dec[l].forward(&(interp + &skips[l])?, &lv.pos, &lv.knn, self.share.get(l))?;
            out[l] = x.clone();
        }
        Ok(out)
    }

    /// Per-point features of the finest level `[N_0, channels[0]]`.
    pub fn forward(&self, h: &Hierarchy, feats: &Tensor) -> Result<Tensor> {
        Ok(self.forward_levels(h, feats)?.swap_remove(0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};
    use candle_nn::VarMap;
    use mmgrasp_geometry::Point3;

    fn cloud(n: usize) -> Vec<Point3<f64>> {
        (0..n)
            .map(|i| {
                let t = i as f64 * 0.618;
                Point3::new(
                    (t * 1.3).sin() * 0.1,
                    (t * 0.7).cos() * 0.1,
                    (t * 2.1).sin() * 0.05,
                )
            })
            .collect()
    }

    #[test]
    fn unet_shapes_and_every_parameter_gets_a_gradient() {
        let dev = Device::Cpu;
        let cfg = EncoderConfig {
            in_channels: 3,
            channels: vec![8, 16, 24],
            k: 6,
            strides: vec![4, 4],
            shared_dim: 4,
        };
        let map = VarMap::new();
        let net = PointTransformerUNet::load(
            VarBuilder::from_varmap(&map, DType::F32, &dev).pp("encoder"),
            &cfg,
        )
        .unwrap();
        let pts = cloud(160);
        let h = Hierarchy::build(&pts, &cfg.strides, cfg.k, &dev).unwrap();
        assert_eq!(
            h.levels
                .iter()
                .map(|l| l.pos.dim(0).unwrap())
                .collect::<Vec<_>>(),
            vec![160, 40, 10]
        );
        let feats = h.levels[0].pos.clone();
        let levels = net.forward_levels(&h, &feats).unwrap();
        assert_eq!(levels[0].dims(), &[160, 8]);
        assert_eq!(levels[2].dims(), &[10, 24]);
        let loss = levels
            .iter()
            .map(|t| t.sqr().unwrap().mean_all().unwrap())
            .reduce(|a, b| (a + b).unwrap())
            .unwrap();
        let grads = loss.backward().unwrap();
        assert!(
            map.data()
                .lock()
                .unwrap()
                .keys()
                .any(|k| k == "encoder.share1"),
            "φ_share is a checkpoint entry"
        );
        crate::grad_check::assert_every_parameter_learns(&map, &grads, |_| false);
    }

    #[test]
    fn ablation_without_shared_attention_has_no_share_parameters() {
        let dev = Device::Cpu;
        let cfg = EncoderConfig {
            shared_dim: 0,
            channels: vec![8, 16],
            strides: vec![4],
            k: 4,
            in_channels: 3,
        };
        let map = VarMap::new();
        let net = PointTransformerUNet::load(VarBuilder::from_varmap(&map, DType::F32, &dev), &cfg)
            .unwrap();
        assert!(!net.shared_attention());
        assert!(!map
            .data()
            .lock()
            .unwrap()
            .keys()
            .any(|k| k.starts_with("share")));
        let h = Hierarchy::build(&cloud(40), &cfg.strides, cfg.k, &dev).unwrap();
        assert_eq!(net.forward(&h, &h.levels[0].pos).unwrap().dims(), &[40, 8]);
    }
}
