//! Diagnostic: where one vector-attention layer's time goes (the bench's setting: 4096 points, 64
//! channels, k = 16), forward and forward + backward of cumulative prefixes of eq. 9 in candle's
//! composed ops, and of the layer with the fused kernels.
//!
//! `cargo run --release -p mmgrasp-net --example profile_attention [fused]`

use std::time::Instant;

use candle_core::{Device, Module, Tensor, Var};
use candle_nn::{linear, VarBuilder, VarMap};
use mmgrasp_net::attention::{knn_indices, AttentionConfig, SharedVectorAttention};
use mmgrasp_net::fused::softmax_weighted_sum_composed;

const N: usize = 4096;
const C: usize = 64;
const K: usize = 16;
const REPEATS: usize = 5;

fn time(label: &str, f: impl Fn() -> candle_core::Result<Tensor>) -> candle_core::Result<()> {
    f()?;
    let t = Instant::now();
    for _ in 0..REPEATS {
        f()?;
    }
    let fwd = t.elapsed().as_secs_f64() / REPEATS as f64;
    let t = Instant::now();
    for _ in 0..REPEATS {
        f()?.sqr()?.mean_all()?.backward()?;
    }
    let both = t.elapsed().as_secs_f64() / REPEATS as f64;
    println!(
        "{label:<40} fwd {:>7.1} ms   fwd+bwd {:>7.1} ms",
        fwd * 1e3,
        both * 1e3
    );
    Ok(())
}

fn main() -> candle_core::Result<()> {
    let dev = Device::Cpu;
    let map = VarMap::new();
    let vb = VarBuilder::from_varmap(&map, candle_core::DType::F32, &dev);
    let pts: Vec<[f32; 3]> = (0..N)
        .map(|i| {
            let t = i as f32 * 0.618;
            [
                (t * 1.3).sin() * 20.0,
                (t * 0.7).cos() * 20.0,
                (t * 2.1).sin() * 5.0,
            ]
        })
        .collect();
    let knn = knn_indices(&pts, K, &dev)?;
    let flat = knn.flatten_all()?;
    let pos = Tensor::from_vec(pts.iter().flatten().copied().collect(), (N, 3), &dev)?;
    let x = Var::randn(0f32, 1.0, (N, C), &dev)?;
    let (d0, d1) = (linear(3, C, vb.pp("d0"))?, linear(C, C, vb.pp("d1"))?);
    let (p0, p1) = (linear(C, C, vb.pp("p0"))?, linear(C, C, vb.pp("p1"))?);
    let (q, k, v) = (
        linear(C, C, vb.pp("q"))?,
        linear(C, C, vb.pp("k"))?,
        linear(C, C, vb.pp("v"))?,
    );
    let gather = |t: &Tensor| -> candle_core::Result<Tensor> {
        let w = t.dim(1)?;
        t.index_select(&flat, 0)?.reshape((N, K, w))
    };
    let delta = || -> candle_core::Result<Tensor> {
        let rel = pos.unsqueeze(1)?.broadcast_sub(&gather(&pos)?)?;
        d1.forward(&d0.forward(&rel)?.relu()?)
    };
    // `profile_attention fused`: the fused layer only (for a profiler).
    if std::env::args().nth(1).as_deref() != Some("fused") {
        let big = Var::randn(0f32, 1.0, (N * K, C), &dev)?;
        time("identity (the loss's own cost)", || {
            Ok(big.as_tensor().clone())
        })?;
        time("linear on [N*K, C]", || p0.forward(big.as_tensor()))?;
        time("relu on [N*K, C]", || big.as_tensor().relu())?;
        time("linear + relu + linear on [N*K, C]", || {
            p1.forward(&p0.forward(big.as_tensor())?.relu()?)
        })?;
        time("gather psi2(x)", || gather(&k.forward(&x)?))?;
        time("delta = theta(p_i - p_j)", delta)?;
        time("q - k + delta", || {
            q.forward(&x)?
                .unsqueeze(1)?
                .broadcast_sub(&gather(&k.forward(&x)?)?)?
                + delta()?
        })?;
        time("psi4(q - k + delta)", || {
            let a = (q
                .forward(&x)?
                .unsqueeze(1)?
                .broadcast_sub(&gather(&k.forward(&x)?)?)?
                + delta()?)?;
            p1.forward(&p0.forward(&a)?.relu()?)
        })?;
        time("whole layer, composed", || {
            let d = delta()?;
            let a = (q
                .forward(&x)?
                .unsqueeze(1)?
                .broadcast_sub(&gather(&k.forward(&x)?)?)?
                + &d)?;
            let logits = p1.forward(&p0.forward(&a)?.relu()?)?;
            let bias = Tensor::zeros((K, C), candle_core::DType::F32, &dev)?;
            softmax_weighted_sum_composed(
                &logits.reshape((N * K, C))?,
                &(gather(&v.forward(&x)?)? + d)?.reshape((N * K, C))?,
                &bias,
            )
        })?;
    }
    let layer = SharedVectorAttention::load(
        vb.pp("layer"),
        &AttentionConfig {
            channels: C,
            neighbours: K,
            shared_dim: 16,
        },
    )?;
    let shared = Var::randn(0f32, 1.0, 16, &dev)?;
    time("whole layer, fused kernels", || {
        layer.forward(x.as_tensor(), &pos, &knn, Some(shared.as_tensor()))
    })?;
    Ok(())
}
