//! Network speed (performance anchors): one vector-attention layer on 2 clouds x 4096 points x 64
//! channels, k = 16, forward + backward + AdamW step (peer: candle composed ops 2.3 s, goal ≤ 0.3 s);
//! and inference on a 20 000-point tabletop scene to ranked grasps (goal ≤ 0.3 s on 2 cores): the
//! shipped path (workspace crop, the model's 4096-point budget) and the branch on all 20 000 points.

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

/// A tabletop seen from 0.6 m: 70 % of the points on a 60 x 60 cm table, the rest on five 3 cm balls
/// standing on it.
fn tabletop(n: usize) -> Vec<Point3<f64>> {
    let table = n * 7 / 10;
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            if i < table {
                let (u, v) = (
                    (i % 300) as f64 / 300.0,
                    (i / 300) as f64 / (table / 300) as f64,
                );
                Point3::new(0.6 * u - 0.3, 0.6 * v - 0.3, 0.6)
            } else {
                let j = i - table;
                let c = [
                    (-0.1, -0.1),
                    (0.1, -0.05),
                    (0.0, 0.1),
                    (-0.15, 0.12),
                    (0.15, 0.15),
                ][j % 5];
                let k = (j / 5) as f64;
                let z = 1.0 - 2.0 * (k + 0.5) / ((n - table) / 5) as f64;
                let r = (1.0 - z * z).sqrt();
                let (s, co) = (golden * k).sin_cos();
                // The half facing the camera.
                Point3::new(
                    c.0 + 0.03 * r * co,
                    c.1 + 0.03 * r * s,
                    0.57 - 0.03 * z.abs(),
                )
            }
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
            neighbours: 16,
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
                        .forward(x, pos, knn, Some(shared.as_tensor()))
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
    let scene = tabletop(20_000);
    let mut g = c.benchmark_group("inference");
    g.sample_size(10);
    g.bench_function("predict_20k_point_scene_workspace_4096", |b| {
        b.iter(|| {
            let pts = mmgrasp_net::input::input_cloud(&scene, 4096, 0);
            let fwd = net.forward(&pts, None, &dev).unwrap();
            net.decode(&pts, &fwd).unwrap()
        })
    });
    g.bench_function("geometric_branch_on_all_20k_points", |b| {
        b.iter(|| {
            let fwd = net.forward(&scene, None, &dev).unwrap();
            net.decode(&scene, &fwd).unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, attention_layer, inference);
criterion_main!(benches);
