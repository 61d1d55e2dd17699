//! Stage 1 on a tiny synthetic benchmark: every parameter gets a gradient, the loss falls when fitting
//! one frame, checkpoints are written and resumed, and a trained model predicts grasps.

use candle_core::{DType, Device};
use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarBuilder, VarMap};
use mmgrasp_data::Camera;
use mmgrasp_net::encoder::EncoderConfig;
use mmgrasp_net::generation::GenerationConfig;
use mmgrasp_net::grasp_head::GraspHeadConfig;
use mmgrasp_net::loss::{stage1_loss, LossWeights};
use mmgrasp_net::model::{GeometricBranch, GeometricConfig};
use mmgrasp_net::targets::SampleReader;
use mmgrasp_net::train::{load_model, predict, teacher, train, train_step, TrainConfig};
use mmgrasp_synth::generate::{generate, GenerateConfig};

fn tiny_model(scene_aware: bool, shared_dim: usize) -> GeometricConfig {
    GeometricConfig {
        encoder: EncoderConfig {
            in_channels: 3,
            channels: vec![16, 32],
            k: 8,
            strides: vec![4],
            shared_dim,
        },
        generation: GenerationConfig {
            channels: 16,
            seeds: 64,
            primitive_radius: 0.01,
            scene_aware,
        },
        heads: GraspHeadConfig {
            channels: 16,
            group_channels: 16,
            radii: vec![0.01, 0.02, 0.03],
            samples: 8,
            manifold_dim: 8,
            ..GraspHeadConfig::default()
        },
        ..GeometricConfig::default()
    }
}

#[test]
fn stage1_trains_on_a_tiny_benchmark() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("bench");
    generate(&GenerateConfig::tiny(data.clone(), vec![0], 2, 48, 3)).unwrap();
    let dev = Device::Cpu;
    let reader = SampleReader::new(&data, Camera::Realsense);
    let sample = reader.read(0, 0, 1500, 1).unwrap();
    assert!(
        sample.owner.iter().any(|o| o.is_some()),
        "objects are in view"
    );
    assert!(
        sample.graspness.iter().any(|&g| g > 0.0),
        "graspness targets exist"
    );

    // Every trainable parameter of every configuration gets a finite, non-zero gradient.
    for (scene_aware, shared) in [(true, 4), (false, 0)] {
        let map = VarMap::new();
        let net = GeometricBranch::load(
            VarBuilder::from_varmap(&map, DType::F32, &dev),
            &tiny_model(scene_aware, shared),
        )
        .unwrap();
        let t = teacher(&reader, &sample, net.cfg.generation.seeds);
        let fwd = net.forward(&sample.points, Some(&t), &dev).unwrap();
        let (loss, terms) =
            stage1_loss(&net, &fwd, &sample, &reader, &LossWeights::default(), &dev).unwrap();
        assert!(
            terms.total.is_finite() && terms.rotation > 0.0 && terms.manifold > 0.0,
            "{terms:?}"
        );
        let grads = loss.backward().unwrap();
        mmgrasp_net::grad_check::assert_every_parameter_learns(&map, &grads, |name| {
            shared == 0 && name.ends_with("phi.weight")
        });
    }

    // Fitting one frame lowers the loss.
    let map = VarMap::new();
    let net = GeometricBranch::load(
        VarBuilder::from_varmap(&map, DType::F32, &dev),
        &tiny_model(true, 4),
    )
    .unwrap();
    let mut opt = AdamW::new(
        map.all_vars(),
        ParamsAdamW {
            lr: 3e-3,
            weight_decay: 0.0,
            ..Default::default()
        },
    )
    .unwrap();
    let mut step = || {
        train_step(
            &net,
            &mut opt,
            &sample,
            &reader,
            &LossWeights::default(),
            &dev,
        )
        .unwrap()
        .total
    };
    let first = step();
    let mut last = first;
    for _ in 0..25 {
        last = step();
    }
    assert!(last < 0.7 * first, "loss {first} -> {last}");

    // The training loop: checkpoints every epoch, resume, a usable model.
    let out = tmp.path().join("run");
    let mut cfg = TrainConfig {
        model: tiny_model(true, 4),
        loss: LossWeights::default(),
        data: data.clone(),
        scenes: vec![0],
        epochs: 1,
        lr: 1e-3,
        decay_every: 80,
        points: 1000,
        augment: true,
        seed: 0,
    };
    let logs = train(&cfg, &out, false, &|_, _, _| {}).unwrap();
    assert_eq!(logs.len(), 1);
    // The seed fixes the run: initial parameters, frame order, point draws, augmentation.
    let again = tmp.path().join("run-again");
    train(&cfg, &again, false, &|_, _, _| {}).unwrap();
    assert!(
        std::fs::read(out.join("epoch_000.safetensors")).unwrap()
            == std::fs::read(again.join("epoch_000.safetensors")).unwrap(),
        "same seed, same checkpoint"
    );
    assert!(out.join("epoch_000.safetensors").exists() && out.join("metrics.jsonl").exists());
    cfg.epochs = 2;
    let logs = train(&cfg, &out, true, &|_, _, _| {}).unwrap();
    assert_eq!(
        logs.iter().map(|l| l.epoch).collect::<Vec<_>>(),
        vec![1],
        "resumed after epoch 0"
    );
    let net = load_model(&out.join("model.safetensors"), &cfg.model, &dev).unwrap();
    let g = predict(&net, &sample.points, &dev).unwrap();
    assert!(!g.is_empty());
}
