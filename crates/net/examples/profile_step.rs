//! Diagnostic: where one training step's time goes (default configuration, one frame).
//!
//! `cargo run --release -p mmgrasp-net --example profile_step -- DATA SCENE FRAME`

use std::time::Instant;

use anyhow::Context;
use candle_core::Device;
use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarMap};
use mmgrasp_data::Camera;
use mmgrasp_net::encoder::PointTransformerUNet;
use mmgrasp_net::grasp_head::CylinderGroups;
use mmgrasp_net::hierarchy::Hierarchy;
use mmgrasp_net::loss::{stage1_loss, LossWeights};
use mmgrasp_net::model::{GeometricBranch, GeometricConfig};
use mmgrasp_net::seeded::seeded_var_builder;
use mmgrasp_net::targets::SampleReader;
use mmgrasp_net::train::teacher;

/// Steps timed (after one warm-up).
const STEPS: usize = 3;

fn main() -> anyhow::Result<()> {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 4 {
        anyhow::bail!("usage: profile_step DATA SCENE FRAME");
    }
    let data = std::path::PathBuf::from(&a[1]);
    let scene: u32 = a[2].parse().context("SCENE")?;
    let frame: usize = a[3].parse().context("FRAME")?;
    let dev = Device::Cpu;
    let cfg = GeometricConfig::default();
    let reader = SampleReader::new(&data, Camera::Realsense);
    let t = Instant::now();
    let sample = reader.read(scene, frame, 4096, 0)?;
    println!(
        "read (labels cold)      {:7.1} ms",
        t.elapsed().as_secs_f64() * 1e3
    );
    let t = Instant::now();
    let sample2 = reader.read(scene, frame, 4096, 1)?;
    println!(
        "read (labels cached)    {:7.1} ms",
        t.elapsed().as_secs_f64() * 1e3
    );
    drop(sample2);
    let map = VarMap::new();
    let net = GeometricBranch::load(seeded_var_builder(&map, 0, &dev), &cfg)?;
    let enc_map = VarMap::new();
    let enc = PointTransformerUNet::load(seeded_var_builder(&enc_map, 0, &dev), &cfg.encoder)?;
    let mut opt = AdamW::new(map.all_vars(), ParamsAdamW::default())?;
    let w = LossWeights::default();
    let ms = |t: Instant| t.elapsed().as_secs_f64() * 1e3 / STEPS as f64;
    for warm in [true, false] {
        let n = if warm { 1 } else { STEPS };
        let mut times = [0f64; 8];
        for _ in 0..n {
            let t = Instant::now();
            let tf = teacher(
                &reader,
                &sample,
                cfg.generation.seeds,
                mmgrasp_net::loss::Supervision::Graspness,
                0,
            );
            times[0] += ms(t);
            let t = Instant::now();
            let h = Hierarchy::build(&sample.points, &cfg.encoder.strides, cfg.encoder.k, &dev)?;
            times[1] += ms(t);
            let t = Instant::now();
            let x = candle_core::Tensor::zeros(
                (sample.points.len(), 3),
                candle_core::DType::F32,
                &dev,
            )?;
            let f = enc.forward(&h, &x)?;
            times[2] += ms(t);
            let t = Instant::now();
            f.sqr()?.mean_all()?.backward()?;
            times[3] += ms(t);
            let t = Instant::now();
            CylinderGroups::build(&sample.points, &tf.seeds, &tf.approaches, &cfg.heads, &dev)?;
            times[4] += ms(t);
            let t = Instant::now();
            let fwd = net.forward(&sample.points, Some(&tf), &dev)?;
            let (loss, _) = stage1_loss(
                &net,
                &fwd,
                &sample,
                &reader,
                &w,
                mmgrasp_net::loss::Supervision::Graspness,
                &dev,
            )?;
            times[5] += ms(t);
            let t = Instant::now();
            let grads = loss.backward()?;
            times[6] += ms(t);
            let t = Instant::now();
            opt.step(&grads)?;
            times[7] += ms(t);
        }
        if !warm {
            for (name, v) in [
                "teacher seeds + approaches",
                "hierarchy (kNN, FPS)",
                "encoder forward",
                "encoder backward",
                "cylinder groups",
                "full forward + loss",
                "full backward",
                "AdamW step",
            ]
            .iter()
            .zip(times)
            {
                println!("{name:<24}{v:7.1} ms");
            }
        }
    }
    Ok(())
}
