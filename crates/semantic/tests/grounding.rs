//! The object reasoner end to end on a tiny generated benchmark: the grounding set's targets are
//! consistent with the labels, it survives a save and load, training lowers the reasoner's loss,
//! and inside the semantic branch the pretrained reasoner gives the same answer (that it stays
//! frozen in Stage 2 is checked in `stage2.rs`). Uses the real encoders (`scripts/setup.sh`).

use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use mmgrasp_data::Camera;
use mmgrasp_semantic::assets::ModelHome;
use mmgrasp_semantic::branch::{SemanticConfig, SemanticInput, REASONER_PREFIX};
use mmgrasp_semantic::grounding::{logits, score, summarise, train};
use mmgrasp_semantic::grounding_set::{build, GroundingSet, GroundingSpec};
use mmgrasp_semantic::image_encoder::ImageEncoder;
use mmgrasp_semantic::objects::OBJECT_FEATURES;
use mmgrasp_semantic::reasoner::{reasoner_loss, ObjectReasoner, ReasonerConfig};
use mmgrasp_semantic::stage2::{init, load_prefixed, Schedule};
use mmgrasp_semantic::text::TextEncoder;
use mmgrasp_synth::generate::{generate, GenerateConfig};
use mmgrasp_synth::instructions::Phrasing;
use mmgrasp_synth::objects::category::Category;

fn max_diff(a: &Tensor, b: &Tensor) -> f32 {
    mmgrasp_net::grad_check::max_abs_diff(a, b)
}

#[test]
fn the_reasoner_learns_its_set_and_answers_alike_inside_the_branch() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("bench");
    generate(&GenerateConfig::tiny(data.clone(), vec![0], 2, 24, 3)).unwrap();
    let dev = Device::Cpu;
    let home = ModelHome::from_env();
    let text = TextEncoder::load(&home.text_model(), &dev).unwrap_or_else(|e| panic!("{e}"));
    let image = ImageEncoder::load(&home.image_model(), &dev).unwrap_or_else(|e| panic!("{e}"));
    let spec = GroundingSpec {
        root: &data,
        camera: Camera::Realsense,
        scenes: &[0],
        frame_stride: 1,
        phrasings: &[Phrasing::Seen],
        absent_per_kind: 1,
        seed: 0,
        colour_split: None,
        absent_vocabulary: &Category::TRAINING,
    };
    let set = build(&spec, &text, &image, &dev, |_, _| {}).unwrap();
    assert_eq!(set.frames.len(), 2);
    for f in &set.frames {
        let n = f.box_objects.len();
        assert!(n > 0, "boxes found");
        assert_eq!(f.descriptors.dims(), &[n, OBJECT_FEATURES]);
        assert_eq!(f.appearance.dims(), &[n, 1280]);
    }
    assert!(
        set.samples.iter().any(|s| s.absent()),
        "absent instructions"
    );
    for s in &set.samples {
        let rows = set.correct_rows(s);
        if s.absent() {
            assert_eq!(rows, vec![0]);
        }
        for &r in rows.iter().filter(|&&r| r > 0) {
            let o = set.frames[s.frame].box_objects[r - 1].unwrap();
            assert!(s.instruction.satisfied_by.contains(&o), "{s:?}");
        }
    }
    // Save and load keep every tensor and target.
    let stem = tmp.path().join("set");
    set.save(&stem).unwrap();
    let back = GroundingSet::load(&stem, &dev).unwrap();
    assert_eq!(back.recipe, Some(spec.recipe()), "the recipe is kept");
    assert_eq!(back.samples.len(), set.samples.len());
    for (a, b) in set.samples.iter().zip(&back.samples) {
        assert_eq!(a.instruction, b.instruction);
        assert_eq!(max_diff(&a.text, &b.text), 0.0);
    }
    for (a, b) in set.frames.iter().zip(&back.frames) {
        assert_eq!(a.box_objects, b.box_objects);
        assert_eq!(max_diff(&a.descriptors, &b.descriptors), 0.0);
        assert_eq!(max_diff(&a.appearance, &b.appearance), 0.0);
    }

    // Joining sets (another root's training scenes) keeps every sample on its own frame, and
    // sets built another way are refused.
    let mut joined = set.clone();
    joined.extend(back.clone()).unwrap();
    assert_eq!(joined.frames.len(), 2 * set.frames.len());
    assert_eq!(joined.samples.len(), 2 * set.samples.len());
    let n = set.samples.len();
    for (i, s) in set.samples.iter().enumerate() {
        let t = &joined.samples[n + i];
        assert_eq!(t.frame, s.frame + set.frames.len());
        assert_eq!(t.instruction, s.instruction);
        assert_eq!(joined.correct_rows(t), set.correct_rows(s));
    }
    let mut other = back.clone();
    other.recipe.as_mut().unwrap().colour_split = Some(0.2);
    let err = joined.extend(other).unwrap_err().to_string();
    assert!(err.contains("built different ways"), "{err}");

    // Training lowers the loss on its own samples.
    let cfg = ReasonerConfig {
        dim: 32,
        heads: 4,
        layers: 2,
        appearance: true,
        colour_split: None,
        relations: true,
        sentence: true,
    };
    let map = VarMap::new();
    let net =
        ObjectReasoner::load(mmgrasp_net::seeded::seeded_var_builder(&map, 0, &dev), &cfg).unwrap();
    let schedule = Schedule {
        epochs: 10,
        lr: 3e-3,
        decay_every: 10,
        batch: 4,
        seed: 0,
    };
    // The loss over the whole set, before and after (an epoch's running loss over shuffled
    // batches of 4 is too noisy to compare: the last epoch's can jump by a third). Ten epochs
    // take it from 1.69 to 1.17 (2026-12-21); a fifth off is a clear fall.
    let set_loss = || {
        let losses: Vec<f64> = set
            .samples
            .iter()
            .filter_map(|s| {
                let rows = set.correct_rows(s);
                (!rows.is_empty()).then(|| {
                    reasoner_loss(&logits(&net, &set, s).unwrap(), &rows)
                        .unwrap()
                        .to_scalar::<f32>()
                        .unwrap() as f64
                })
            })
            .collect();
        losses.iter().sum::<f64>() / losses.len() as f64
    };
    let before = set_loss();
    let logs = train(&net, &map, &set, (schedule, 0), 0.0, |_, _| Ok(())).unwrap();
    let after = set_loss();
    assert!(
        after < 0.8 * before,
        "set loss {before} -> {after}; epochs {:?}",
        logs.iter().map(|l| l.loss).collect::<Vec<_>>()
    );
    let s = summarise(&score(&net, &set, Phrasing::Seen).unwrap(), 0.5);
    assert!(s.answerable > 0 && s.absent > 0, "{s:?}");

    // Inside the semantic branch: the same logits once loaded under the prefix, and unchanged by
    // Stage 2's policy training.
    let weights = tmp.path().join("reasoner.safetensors");
    map.save(&weights).unwrap();
    let mut sc = SemanticConfig::new(8);
    sc.reasoner = Some(cfg);
    let (bmap, branch) = init(&sc, 1, &dev).unwrap();
    load_prefixed(&bmap, &weights, REASONER_PREFIX).unwrap();
    let sample = set.samples.iter().find(|s| !s.absent()).unwrap();
    let f = &set.frames[sample.frame];
    let n = f.box_objects.len();
    let r = |s: (usize, usize)| Tensor::randn(0f32, 1.0, s, &dev).unwrap();
    let input = SemanticInput {
        text: sample.text.clone(),
        image: r((12, 1280)),
        grid: (3, 4),
        boxes: Tensor::zeros(
            (n, mmgrasp_semantic::boxes::BOX_FEATURES),
            candle_core::DType::F32,
            &dev,
        )
        .unwrap(),
        objects: f.descriptors.clone(),
        appearance: f.appearance.clone(),
        candidates: r((4, 8)),
        geometry: Tensor::zeros(
            (4, mmgrasp_semantic::branch::CANDIDATE_GEOMETRY),
            candle_core::DType::F32,
            &dev,
        )
        .unwrap(),
        candidate_boxes: vec![Some(0), None, Some(n - 1), Some(0)],
    };
    let out = branch.forward_all(&input).unwrap();
    let alone = logits(&net, &set, sample).unwrap();
    assert!(max_diff(out.boxes.as_ref().unwrap(), &alone) < 1e-5);
}
