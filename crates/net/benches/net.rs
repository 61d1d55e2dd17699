//! Network speed (performance anchors): one vector-attention layer on 2 clouds x 4096 points x 64
//! channels, k = 16, forward + backward + AdamW step (peer: candle composed ops 2.3 s, goal ≤ 0.3 s);
//! and inference of the default geometric branch on a 20 000-point scene (goal ≤ 0.3 s on 2 cores).

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarBuilder, VarMap};
use criterion::{criterion_group, criterion_main, Criterion};
use mmgrasp_geometry::Point3;
use mmgrasp_net::attention::{knn_indices, AttentionConfig, SharedVectorAttention};
use mmgrasp_net::model::{GeometricBranch, GeometricConfig};

fn cloud(n: usize, seed: f64) -> Vec<Point3<f64>> {
    (0..n)
        .map(|i| {
            let t = i as f64 * 0.618 + seed;
            Point3::new(
                (t * 1.3).sin() * 0.2,
                (t * 0.7).cos() * 0.2,
                0.5 + (t * 2.1).sin() * 0.05,
            )
        })
        .collect()
}

fn attention_layer(c: &mut Criterion) {
    let dev = Device::Cpu;
    let map = VarMap::new();
    let layer = SharedVectorAttention::load(
        VarBuilder::from_varmap(&map, DType::F32, &dev),
        &AttentionConfig {
            channels: 64,
            shared_dim: 16,
        },
    )
    .unwrap();
    let shared = Var::randn(0f32, 1.0, 16, &dev).unwrap();
    let mut vars = map.all_vars();
    vars.push(shared.clone());
    let mut opt = AdamW::new(vars, ParamsAdamW::default()).unwrap();
    let clouds: Vec<(Tensor, Tensor, Tensor)> = (0..2)
        .map(|s| {
            let pts: Vec<[f32; 3]> = cloud(4096, s as f64)
                .iter()
                .map(|p| [p.x as f32, p.y as f32, p.z as f32])
                .collect();
            let knn = knn_indices(&pts, 16, &dev).unwrap();
            let pos = Tensor::from_vec(
                pts.iter().flatten().copied().collect::<Vec<_>>(),
                (4096, 3),
                &dev,
            )
            .unwrap();
            (
                Tensor::randn(0f32, 1.0, (4096, 64), &dev).unwrap(),
                pos,
                knn,
            )
        })
        .collect();
    let mut g = c.benchmark_group("attention");
    g.sample_size(10);
    g.bench_function("vector_attention_2x4096x64_k16_fwd_bwd_adamw", |b| {
        b.iter(|| {
            let mut loss = Tensor::zeros((), DType::F32, &dev).unwrap();
            for (x, pos, knn) in &clouds {
                loss = (loss
                    + layer
                        .forward(x, pos, knn, shared.as_tensor())
                        .unwrap()
                        .sqr()
                        .unwrap()
                        .mean_all()
                        .unwrap())
                .unwrap();
            }
            opt.backward_step(&loss).unwrap();
        })
    });
    g.finish();
}

fn inference(c: &mut Criterion) {
    let dev = Device::Cpu;
    let map = VarMap::new();
    let net = GeometricBranch::load(
        VarBuilder::from_varmap(&map, DType::F32, &dev),
        &GeometricConfig::default(),
    )
    .unwrap();
    let pts = cloud(20_000, 0.0);
    let mut g = c.benchmark_group("inference");
    g.sample_size(10);
    g.bench_function("geometric_branch_20k_points_to_grasps", |b| {
        b.iter(|| {
            let fwd = net.forward(&pts, None, &dev).unwrap();
            net.decode(&pts, &fwd).unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, attention_layer, inference);
criterion_main!(benches);
