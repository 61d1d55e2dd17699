//! Stage 2 end to end on a tiny generated benchmark: samples carry consistent experts, every
//! parameter learns, and training lowers eq. 8's loss on its own samples. Uses the shipped geometric
//! branch (models/default) and the real encoders (`scripts/setup.sh`).

use candle_core::Device;
use mmgrasp_data::Camera;
use mmgrasp_net::train::load_model;
use mmgrasp_semantic::assets::ModelHome;
use mmgrasp_semantic::cascade::MatcherConfig;
use mmgrasp_semantic::image_encoder::ImageEncoder;
use mmgrasp_semantic::samples::{build, Encoders, SampleSpec};
use mmgrasp_semantic::stage2::{
    evaluate, init, init_matcher, target_box, train, train_matcher, Chooser, Stage2Config,
};
use mmgrasp_semantic::text::TextEncoder;
use mmgrasp_synth::generate::{generate, GenerateConfig};
use mmgrasp_synth::instructions::Phrasing;

#[test]
fn stage2_learns_its_samples_and_grounding_is_measured() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("bench");
    generate(&GenerateConfig::tiny(data.clone(), vec![0], 2, 24, 3)).unwrap();
    let dev = Device::Cpu;
    let models = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/default");
    let cfg: mmgrasp_net::train::TrainConfig =
        serde_json::from_slice(&std::fs::read(models.join("config.json")).unwrap()).unwrap();
    let geometric = load_model(&models.join("model.safetensors"), &cfg.model, &dev).unwrap();
    let home = ModelHome::from_env();
    let text = TextEncoder::load(&home.text_model(), &dev).unwrap_or_else(|e| panic!("{e}"));
    let image = ImageEncoder::load(&home.image_model(), &dev).unwrap_or_else(|e| panic!("{e}"));
    let enc = Encoders {
        geometric: &geometric,
        text: &text,
        image: &image,
        device: &dev,
        models: Default::default(),
        eval: Default::default(),
    };
    let spec = SampleSpec {
        root: &data,
        camera: Camera::Realsense,
        scenes: &[0],
        frame_stride: 1,
        candidates: 15,
        points: 2048,
        phrasings: &[Phrasing::Seen, Phrasing::Unseen],
        seed: 0,
        colour_split: None,
        image_size: (384, 224),
        label_quality: true,
        cascade: true,
    };
    let mut calls = 0;
    let d = build(&spec, &enc, |_, _| calls += 1).unwrap();
    assert_eq!((d.frames.len(), calls), (2, 2));
    assert!(!d.samples.is_empty());
    for f in &d.frames {
        assert_eq!(f.candidate_quality.len(), f.candidate_objects.len());
        assert!(f.candidate_quality.iter().all(|q| *q == -1.0 || *q > 0.0));
    }
    for s in &d.samples {
        let f = &d.frames[s.frame];
        assert!(s.instruction.satisfied_by.contains(&s.instruction.target));
        if let Some(e) = s.expert {
            let o = f.candidate_objects[e].expect("the expert's candidate is on an object");
            assert!(s.instruction.satisfied_by.contains(&o));
            // The expert is the best-holding such candidate by the labels.
            assert_eq!(
                mmgrasp_semantic::samples::expert_choice(
                    &f.candidate_objects,
                    &f.candidate_quality,
                    &s.instruction.satisfied_by
                ),
                Some(e)
            );
        }
    }
    assert!(
        d.samples.iter().any(|s| s.expert.is_some()),
        "some instruction is reachable"
    );

    let mut cfg = Stage2Config::new(geometric.candidate_channels());
    cfg.epochs = 6;
    cfg.model.dim = 32;
    let (vars, net) = init(&cfg.model, 0, &dev).unwrap();
    let logs = train(&net, &vars, &d, &cfg, 0, |_, _| Ok(())).unwrap();
    assert_eq!(logs.len(), 6);
    assert!(
        logs[5].loss < 0.8 * logs[0].loss,
        "loss {:?}",
        logs.iter().map(|l| l.loss).collect::<Vec<_>>()
    );
    let g = evaluate(&Chooser::Policy(&net), &d, Phrasing::Seen).unwrap();
    assert!(g.samples > 0 && g.accuracy >= 0.0 && g.accuracy <= 1.0);
    assert!(g.reachable <= g.samples);
    let success = g.success.expect("qualities were computed");
    assert!(success <= g.accuracy, "{g:?}");

    // With the pretrained object reasoner as the grounding head, the policy learns around it: its
    // parameters stay exactly as loaded.
    let mut rc = cfg.clone();
    rc.model.reasoner = Some(mmgrasp_semantic::reasoner::ReasonerConfig {
        dim: 32,
        heads: 4,
        layers: 1,
        appearance: true,
        colour_split: None,
        relations: true,
        sentence: true,
    });
    let (vars, net) = init(&rc.model, 0, &dev).unwrap();
    let before = reasoner_parameters(&vars);
    assert!(!before.is_empty());
    let logs = train(&net, &vars, &d, &rc, 0, |_, _| Ok(())).unwrap();
    assert!(logs[5].loss < logs[0].loss, "{logs:?}");
    for (name, t) in before {
        let now = vars.data().lock().unwrap()[&name].as_tensor().clone();
        assert_eq!(
            mmgrasp_net::grad_check::max_abs_diff(&now, &t),
            0.0,
            "{name} moved"
        );
    }

    // The cascaded baseline: box targets exist, its matcher learns them, its choice is judged.
    for f in &d.frames {
        assert_eq!(f.box_grasps.len(), f.box_objects.len());
        assert_eq!(f.box_objects.len(), f.boxes.dim(0).unwrap());
    }
    assert!(d.samples.iter().any(|s| target_box(&d, s).is_some()));
    let (vars, m) = init_matcher(&MatcherConfig { dim: 32 }, 0, &dev).unwrap();
    let logs = train_matcher(&m, &vars, &d, &cfg, 0, |_, _| Ok(())).unwrap();
    assert!(
        logs[5].loss < 0.8 * logs[0].loss,
        "matcher loss {:?}",
        logs.iter().map(|l| l.loss).collect::<Vec<_>>()
    );
    let c = evaluate(&Chooser::Cascade(&m), &d, Phrasing::Seen).unwrap();
    assert!(c.success.expect("judged") <= c.accuracy, "{c:?}");
}

fn reasoner_parameters(map: &candle_nn::VarMap) -> Vec<(String, candle_core::Tensor)> {
    map.data()
        .lock()
        .unwrap()
        .iter()
        .filter(|(k, _)| k.starts_with(mmgrasp_semantic::branch::REASONER_PREFIX))
        .map(|(k, v)| (k.clone(), v.as_tensor().copy().unwrap()))
        .collect()
}
