//! The text encoder against an independent float64 evaluation of all-MiniLM-L6-v2
//! (`scripts/reference/minilm_reference.py`). Needs the weights: `bash scripts/setup.sh` (the test
//! command runs it).

use candle_core::Device;
use mmgrasp_semantic::assets::ModelHome;
use mmgrasp_semantic::text::TextEncoder;
use mmgrasp_semantic::Error;

const SENTENCE: &str = "pick up the red mug on the left";
/// `python3 scripts/reference/minilm_reference.py MODEL_DIR`.
const REFERENCE_IDS: [u32; 10] = [101, 4060, 2039, 1996, 2417, 14757, 2006, 1996, 2187, 102];
const REFERENCE_EMBEDDING: [f32; 8] = [
    -0.0188375, 0.0802003, -0.0294919, 0.1096043, 0.0393154, 0.0353749, 0.1282502, -0.042745,
];

fn encoder() -> TextEncoder {
    TextEncoder::load(&ModelHome::from_env().text_model(), &Device::Cpu)
        .unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn embedding_matches_the_float64_reference() {
    let enc = encoder();
    assert_eq!(enc.token_ids(SENTENCE).unwrap(), REFERENCE_IDS);
    let f = enc.encode(&[SENTENCE, "get something to drink"]).unwrap();
    assert_eq!(
        f.tokens.dims(),
        &[2, 10, 384],
        "padded to the longest, not 128"
    );
    let e: Vec<Vec<f32>> = f.sentence.to_vec2().unwrap();
    let err = e[0][..8]
        .iter()
        .zip(REFERENCE_EMBEDDING)
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    assert!(err < 2e-6, "max error {err}: {:?}", &e[0][..8]);
    let norm: f32 = e[1].iter().map(|v| v * v).sum::<f32>().sqrt();
    assert!((norm - 1.0).abs() < 1e-5);
    // Padding does not change a sentence's embedding.
    let alone: Vec<Vec<f32>> = enc
        .encode(&["get something to drink"])
        .unwrap()
        .sentence
        .to_vec2()
        .unwrap();
    let pad_err = alone[0]
        .iter()
        .zip(&e[1])
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    assert!(pad_err < 1e-5, "padding changed the embedding by {pad_err}");
}

#[test]
fn similar_instructions_are_closer_than_unrelated_ones() {
    let f = encoder()
        .encode(&[
            "give me the banana",
            "hand me the banana",
            "I want a round object",
        ])
        .unwrap();
    let e: Vec<Vec<f32>> = f.sentence.to_vec2().unwrap();
    let dot = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f32>();
    assert!(dot(&e[0], &e[1]) > dot(&e[0], &e[2]) + 0.2);
}

#[test]
fn bad_instructions_and_missing_models_are_named() {
    let enc = encoder();
    let e = enc.encode(&["  "]).unwrap_err();
    assert!(matches!(e, Error::BadInstruction { .. }), "{e}");
    assert!(e.to_string().contains("empty"), "{e}");
    assert_eq!(
        enc.unknown_words("grasp the \u{1F9F8} now").unwrap(),
        vec!["\u{1F9F8}".to_string()]
    );
    assert!(enc.unknown_words("grasp the mug").unwrap().is_empty());
    let missing = TextEncoder::load(std::path::Path::new("/nonexistent/minilm"), &Device::Cpu)
        .err()
        .expect("no model there");
    let msg = missing.to_string();
    assert!(
        msg.contains("/nonexistent/minilm/config.json") && msg.contains("scripts/setup.sh"),
        "{msg}"
    );
}
