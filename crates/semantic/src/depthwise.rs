//! Depthwise convolution with TF "SAME" padding for the frozen image encoder, on the CPU.
//!
//! candle's `conv2d` with `groups = C` splits the input into C single-channel convolutions and
//! concatenates them: for EfficientNet-Lite0's 16 depthwise layers (96-1152 channels) most of the
//! image encoder's time. Each output channel here is one pass over its input plane, the zero
//! padding implied by skipping what lies outside (no padded copy), the folded batch norm's bias
//! and the optional ReLU6 applied on the way. Other devices, dtypes, and anything that needs a
//! gradient take candle's path, which is also the reference of the test.

use candle_core::{CpuStorage, CustomOp1, Layout, Result, Shape};
use mmgrasp_net::fused::contiguous_f32;
use rayon::prelude::*;

/// A depthwise layer's parameters: `weight` `[C, 1, k, k]`, `bias` `[C]`.
pub(crate) struct Depthwise {
    pub weight: Vec<f32>,
    pub bias: Vec<f32>,
    pub k: usize,
    pub stride: usize,
    /// Padding before the first row and column (TF "SAME": the rest goes after).
    pub pad: (usize, usize),
    pub out_hw: (usize, usize),
    pub relu6: bool,
}

/// Output positions `o` whose input `o·s + kk − pad` lies in `0..size`.
fn valid(out: usize, size: usize, kk: usize, pad: usize, s: usize) -> std::ops::Range<usize> {
    // o·s ≥ pad − kk and o·s ≤ size − 1 + pad − kk.
    let lo = pad.saturating_sub(kk).div_ceil(s);
    let hi = if size + pad > kk {
        ((size - 1 + pad - kk) / s + 1).min(out)
    } else {
        0
    };
    lo.min(hi)..hi
}

impl Depthwise {
    fn plane(&self, c: usize, x: &[f32], (h, w): (usize, usize), out: &mut [f32]) {
        let (k, s) = (self.k, self.stride);
        let (oh, ow) = self.out_hw;
        out.fill(self.bias[c]);
        let wc = &self.weight[c * k * k..(c + 1) * k * k];
        for ky in 0..k {
            let rows = valid(oh, h, ky, self.pad.0, s);
            for kx in 0..k {
                let cols = valid(ow, w, kx, self.pad.1, s);
                let wv = wc[ky * k + kx];
                for oy in rows.clone() {
                    let iy = oy * s + ky - self.pad.0;
                    let src = &x[iy * w..(iy + 1) * w];
                    let dst = &mut out[oy * ow..(oy + 1) * ow];
                    let first = cols.start * s + kx - self.pad.1;
                    if s == 1 {
                        let n = cols.len();
                        for (d, v) in dst[cols.clone()].iter_mut().zip(&src[first..first + n]) {
                            *d += wv * v;
                        }
                    } else {
                        for (d, v) in dst[cols.clone()]
                            .iter_mut()
                            .zip(src[first..].iter().step_by(s))
                        {
                            *d += wv * v;
                        }
                    }
                }
            }
        }
        if self.relu6 {
            out.iter_mut().for_each(|v| *v = v.clamp(0.0, 6.0));
        }
    }
}

impl CustomOp1 for Depthwise {
    fn name(&self) -> &'static str {
        "depthwise-conv-same"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = contiguous_f32(storage, layout, self.name())?;
        let (batch, c, h, w) = layout.shape().dims4()?;
        if c != self.bias.len() {
            candle_core::bail!(
                "depthwise convolution: {c} channels, the layer has {}",
                self.bias.len()
            );
        }
        let (oh, ow) = self.out_hw;
        let mut out = vec![0f32; batch * c * oh * ow];
        out.par_chunks_mut(oh * ow)
            .zip(x.par_chunks(h * w))
            .enumerate()
            .for_each(|(plane, (o, xin))| self.plane(plane % c, xin, (h, w), o));
        Ok((CpuStorage::F32(out), Shape::from((batch, c, oh, ow))))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn valid_ranges_keep_inputs_inside_the_plane() {
        for (out, size, kk, pad, s) in [
            (7, 7, 0, 1, 1),
            (7, 7, 2, 1, 1),
            (4, 7, 0, 1, 2),
            (4, 8, 4, 1, 2),
        ] {
            let r = valid(out, size, kk, pad, s);
            for o in 0..out {
                let i = (o * s + kk) as isize - pad as isize;
                assert_eq!(
                    r.contains(&o),
                    (0..size as isize).contains(&i),
                    "{out} {size} {kk} {pad} {s} o={o}"
                );
            }
        }
    }
}
