//! Stage 1 on a tiny synthetic benchmark: every parameter gets a gradient under both supervisions,
//! the loss falls when fitting one frame, a run stopped mid-epoch resumes bit for bit, validation AP
//! is logged, and a trained model predicts grasps.

use candle_core::{DType, Device};
use candle_nn::{VarBuilder, VarMap};
use mmgrasp_data::Camera;
use mmgrasp_net::adam::Adam;
use mmgrasp_net::encoder::EncoderConfig;
use mmgrasp_net::generation::GenerationConfig;
use mmgrasp_net::grasp_head::GraspHeadConfig;
use mmgrasp_net::loss::{stage1_loss, LossWeights, Supervision};
use mmgrasp_net::model::{GeometricBranch, GeometricConfig};
use mmgrasp_net::targets::SampleReader;
use mmgrasp_net::train::{
    load_model, predict, read_step_log, read_validation_log, teacher, train, train_step, ExtraData,
    TrainConfig, TrainHooks,
};
use mmgrasp_net::validation::ValidationConfig;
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
    generate(&GenerateConfig::tiny(data.clone(), vec![0, 1], 2, 48, 3)).unwrap();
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
    for (scene_aware, shared, sup, width_head) in [
        (true, 4, Supervision::Graspness, false),
        (true, 4, Supervision::Quality, false),
        (false, 0, Supervision::Graspness, false),
        (true, 4, Supervision::Quality, true),
    ] {
        let map = VarMap::new();
        let mut model = tiny_model(scene_aware, shared);
        model.heads.width_head = width_head;
        let net =
            GeometricBranch::load(VarBuilder::from_varmap(&map, DType::F32, &dev), &model).unwrap();
        let t = teacher(&reader, &sample, net.cfg.generation.seeds, sup, 7);
        if sup == Supervision::Graspness {
            assert!(t.own_view.iter().any(|&o| o) && t.own_view.iter().any(|&o| !o));
        }
        let fwd = net.forward(&sample.points, Some(&t), &dev).unwrap();
        let (loss, terms) = stage1_loss(
            &net,
            &fwd,
            &sample,
            &reader,
            &LossWeights::default(),
            sup,
            &dev,
        )
        .unwrap();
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
    let mut opt = Adam::new(&map, 3e-3).unwrap();
    let mut step = || {
        train_step(
            &net,
            &mut opt,
            &sample,
            &reader,
            &LossWeights::default(),
            Supervision::Graspness,
            1,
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

    // The training loop: the seed fixes the run; stopped mid-epoch and resumed, it ends where a run
    // never stopped ends, bit for bit; validation AP is logged; a usable model.
    let cfg = TrainConfig {
        model: tiny_model(true, 4),
        loss: LossWeights::default(),
        data: data.clone(),
        scenes: vec![0],
        epochs: 2,
        lr: 1e-3,
        decay_every: 80,
        points: 1000,
        augment: true,
        seed: 0,
        supervision: Supervision::Graspness,
        validation: Some(ValidationConfig {
            scenes: vec![1],
            frame_stride: 1,
            every: 3,
        }),
        checkpoint_every: 1,
        average_decay: Some(0.5),
        extra_data: Vec::new(),
        init: None,
        trainable: Vec::new(),
    };
    let straight = tmp.path().join("straight");
    let report = train(&cfg, &straight, false, &TrainHooks::silent()).unwrap();
    assert!(report.finished && report.epochs.len() == 2);
    // 2 frames an epoch: validations at step 0, at every epoch's end, and every 3 optimiser steps.
    let vals = read_validation_log(&straight).unwrap();
    assert_eq!(vals.len(), 1 + 2 + 1, "{vals:?}");
    assert!(vals
        .iter()
        .all(|v| v.frames == 2 && v.scores.ap.ap.is_finite()));
    assert!(straight.join("best.safetensors").exists());
    let again = tmp.path().join("again");
    train(&cfg, &again, false, &TrainHooks::silent()).unwrap();
    let bytes = |d: &std::path::Path| std::fs::read(d.join("model.safetensors")).unwrap();
    assert!(bytes(&straight) == bytes(&again), "same seed, same model");

    // Stop after every single step, resume each time.
    let stopped = tmp.path().join("stopped");
    let stop = || true;
    let hooks = TrainHooks {
        on_step: &|_| {},
        should_stop: &stop,
    };
    let mut calls = 0;
    loop {
        let r = train(&cfg, &stopped, calls > 0, &hooks).unwrap();
        calls += 1;
        if r.finished {
            break;
        }
        assert!(calls < 10, "never finished");
    }
    assert!(calls >= 4, "{calls} calls");
    assert!(
        bytes(&straight) == bytes(&stopped),
        "resumed = never stopped"
    );
    let losses = |d: &std::path::Path| -> Vec<(usize, usize, f32)> {
        read_step_log(d)
            .unwrap()
            .iter()
            .map(|s| (s.epoch, s.step, s.loss.total))
            .collect()
    };
    assert_eq!(
        losses(&straight),
        losses(&stopped),
        "every step once, same losses"
    );
    let val_ap = |d: &std::path::Path| -> Vec<f64> {
        read_validation_log(d)
            .unwrap()
            .iter()
            .map(|v| v.scores.ap.ap)
            .collect()
    };
    assert_eq!(val_ap(&straight), val_ap(&stopped));
    // The validated parameter average resumes bit for bit too.
    assert!(read_validation_log(&stopped)
        .unwrap()
        .iter()
        .all(|v| v.averaged));
    let best = |d: &std::path::Path| std::fs::read(d.join("best.safetensors")).unwrap();
    assert!(
        best(&straight) == best(&stopped),
        "resumed average = never stopped"
    );
    // Resuming with another configuration is refused.
    let mut other = cfg.clone();
    other.lr = 5e-4;
    let err = train(&other, &stopped, true, &TrainHooks::silent()).unwrap_err();
    assert!(err.to_string().contains("another configuration"), "{err}");

    // A fresh run from a trained model's parameters starts from exactly them; another root's
    // scenes join every epoch's frames (here the same files under a second path).
    let init = TrainConfig {
        init: Some(straight.join("model.safetensors")),
        epochs: 0,
        ..cfg.clone()
    };
    let from_init = tmp.path().join("from_init");
    train(&init, &from_init, false, &TrainHooks::silent()).unwrap();
    assert!(bytes(&from_init) == bytes(&straight), "starts from init");
    // A width head added to those parameters, trained alone: it starts from the widths they
    // gave, moves, and every other parameter stays as it was.
    let mut widened = tiny_model(true, 4);
    widened.heads.width_head = true;
    let head_only = TrainConfig {
        model: widened,
        trainable: vec!["heads.width".into()],
        epochs: 1,
        validation: None,
        ..init.clone()
    };
    let params = |d: &std::path::Path| {
        candle_core::safetensors::load(d.join("model.safetensors"), &dev).unwrap()
    };
    let (untrained, trained) = (tmp.path().join("head0"), tmp.path().join("head1"));
    let at_start = TrainConfig {
        epochs: 0,
        ..head_only.clone()
    };
    train(&at_start, &untrained, false, &TrainHooks::silent()).unwrap();
    train(&head_only, &trained, false, &TrainHooks::silent()).unwrap();
    let (base, start, end) = (params(&straight), params(&untrained), params(&trained));
    let same = |a: &candle_core::Tensor, b: &candle_core::Tensor| {
        let d: f32 = (a - b)
            .unwrap()
            .abs()
            .unwrap()
            .max_all()
            .unwrap()
            .to_scalar()
            .unwrap();
        d == 0.0
    };
    // The new head starts as the operation head's hidden layer and width outputs.
    assert!(same(
        &start["heads.width.0.weight"],
        &base["heads.operation.0.weight"]
    ));
    let d = mmgrasp_geometry::views::DEPTHS_M.len();
    let op_widths = base["heads.operation.2.bias"].narrow(0, 1 + d, d).unwrap();
    assert!(same(&start["heads.width.2.bias"], &op_widths));
    let mut heads = 0;
    for (name, t) in &end {
        match base.get(name) {
            Some(b) => assert!(same(t, b), "{name} changed"),
            None => {
                assert!(name.starts_with("heads.width."), "{name}");
                assert!(!same(t, &start[name]), "{name} did not train");
                heads += 1;
            }
        }
    }
    assert_eq!(heads, 4, "two layers, weight and bias");
    // A file that lacks anything else is the wrong file.
    let partial = tmp.path().join("partial.safetensors");
    let one: std::collections::HashMap<String, candle_core::Tensor> = base
        .iter()
        .filter(|(n, _)| n.starts_with("heads.operation."))
        .map(|(n, t)| (n.clone(), t.clone()))
        .collect();
    candle_core::safetensors::save(&one, &partial).unwrap();
    let wrong = TrainConfig {
        init: Some(partial),
        ..at_start.clone()
    };
    // The error of a run that must fail, in its own folder.
    let failure = |c: &TrainConfig, dir: &str| {
        train(c, &tmp.path().join(dir), false, &TrainHooks::silent())
            .unwrap_err()
            .to_string()
    };
    let err = failure(&wrong, "wrong");
    assert!(err.contains("lacks"), "{err}");
    let other_root = tmp.path().join("other_root");
    std::os::unix::fs::symlink(&data, &other_root).unwrap();
    let more = TrainConfig {
        extra_data: vec![ExtraData {
            root: other_root,
            scenes: vec![0],
        }],
        epochs: 1,
        validation: None,
        ..init
    };
    let with_more = tmp.path().join("with_more");
    train(&more, &with_more, false, &TrainHooks::silent()).unwrap();
    assert_eq!(read_step_log(&with_more).unwrap().len(), 2 + 2);
    let mut missing = more.clone();
    missing.extra_data[0].scenes = vec![7];
    let err = failure(&missing, "missing");
    assert!(err.contains("other_root"), "{err}");

    let net = load_model(&straight.join("model.safetensors"), &cfg.model, &dev).unwrap();
    let g = predict(&net, &sample.points, &dev).unwrap();
    assert!(!g.is_empty());
}
