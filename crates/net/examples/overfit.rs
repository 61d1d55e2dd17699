//! Diagnostic: fits one frame again and again and reports whether the heads learn it: the loss terms
//! and how many seeds' best predicted (angle, depth) cell is a good label.
//!
//! `cargo run --release -p mmgrasp-net --example overfit -- DATA SCENE FRAME STEPS [LR]`
//! (`NO_MANIFOLD=1` sets λ_hyp = λ_sph = 0).

use anyhow::Context;
use candle_core::Device;
use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarMap};
use mmgrasp_data::Camera;
use mmgrasp_net::loss::{stage1_loss, LossWeights};
use mmgrasp_net::model::{Forward, GeometricBranch, GeometricConfig};
use mmgrasp_net::seeded::seeded_var_builder;
use mmgrasp_net::targets::{Sample, SampleReader};
use mmgrasp_net::train::teacher;

/// Points per frame, as in the default configuration.
const POINTS: usize = 4096;
/// Report every this many steps.
const REPORT_EVERY: usize = 10;

/// (labelled seeds, seeds with a good cell, seeds whose best predicted cell is good).
fn hits(
    reader: &SampleReader,
    sample: &Sample,
    fwd: &Forward,
) -> anyhow::Result<(usize, usize, usize)> {
    let score: Vec<Vec<Vec<f32>>> = fwd.grasps.score.to_vec3()?;
    let (mut n, mut any, mut hit) = (0, 0, 0);
    for (m, (&seed, a)) in fwd.seeds.indices.iter().zip(&fwd.approaches).enumerate() {
        let Some(t) = reader.seed_target(sample, seed, a, true) else {
            continue;
        };
        n += 1;
        any += usize::from(t.score.iter().any(|&x| x > 0.0));
        let flat: Vec<f32> = score[m].iter().flatten().copied().collect();
        let best = (0..flat.len())
            .max_by(|&i, &j| flat[i].total_cmp(&flat[j]))
            .unwrap_or(0);
        hit += usize::from(t.score[best] > 0.0);
    }
    Ok((n, any, hit))
}

fn main() -> anyhow::Result<()> {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 5 {
        anyhow::bail!("usage: overfit DATA SCENE FRAME STEPS [LR]");
    }
    let data = std::path::PathBuf::from(&a[1]);
    let scene: u32 = a[2].parse().context("SCENE")?;
    let frame: usize = a[3].parse().context("FRAME")?;
    let steps: usize = a[4].parse().context("STEPS")?;
    let lr: f64 = a.get(5).map_or(Ok(1e-3), |s| s.parse()).context("LR")?;
    let dev = Device::Cpu;
    let reader = SampleReader::new(&data, Camera::Realsense);
    let sample = reader.read(scene, frame, POINTS, 0)?;
    let on_objects = sample.owner.iter().filter(|o| o.is_some()).count();
    println!("{} points, {on_objects} on objects", sample.points.len());
    let map = VarMap::new();
    let cfg = GeometricConfig::default();
    let net = GeometricBranch::load(seeded_var_builder(&map, 0, &dev), &cfg)?;
    let mut opt = AdamW::new(
        map.all_vars(),
        ParamsAdamW {
            lr,
            weight_decay: 0.0,
            ..Default::default()
        },
    )?;
    let mut w = LossWeights::default();
    if std::env::var("NO_MANIFOLD").is_ok() {
        (w.hyperbolic, w.spherical) = (0.0, 0.0);
    }
    let t = teacher(
        &reader,
        &sample,
        cfg.generation.seeds,
        mmgrasp_net::loss::Supervision::Graspness,
        0,
    );
    for s in 0..steps {
        let fwd = net.forward(&sample.points, Some(&t), &dev)?;
        let (loss, terms) = stage1_loss(
            &net,
            &fwd,
            &sample,
            &reader,
            &w,
            mmgrasp_net::loss::Supervision::Graspness,
            &dev,
        )?;
        opt.backward_step(&loss)?;
        if s % REPORT_EVERY == 0 || s + 1 == steps {
            let (n, any, hit) = hits(&reader, &sample, &fwd)?;
            println!("step {s}: {terms:?}\n  {n} labelled seeds, {any} with a good cell, best cell good for {hit}");
        }
    }
    Ok(())
}
