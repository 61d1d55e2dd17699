//! A trained object reasoner's grounding on the test scenes by split (Seen 100-129, Similar
//! 130-159, Novel 160-189), kind and phrasing: tells whether it fails on new phrasings or on new
//! objects.
//!
//! `cargo run --release -p mmgrasp-semantic --example grounding_splits -- RUN/grounding`

use std::path::PathBuf;

use candle_core::Device;
use mmgrasp_semantic::grounding::{score, summarise};
use mmgrasp_semantic::grounding_set::GroundingSet;
use mmgrasp_semantic::reasoner::{ObjectReasoner, ReasonerConfig};
use mmgrasp_synth::instructions::Phrasing;

/// The test splits and their scenes (GraspNet-1Billion's numbering).
const SPLITS: [(&str, std::ops::Range<u32>); 3] = [
    ("seen", 100..130),
    ("similar", 130..160),
    ("novel", 160..190),
];

fn main() -> anyhow::Result<()> {
    let dir = PathBuf::from(std::env::args().nth(1).expect("RUN/grounding"));
    let dev = Device::Cpu;
    let info: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("reasoner.json"))?)?;
    let cfg: ReasonerConfig = serde_json::from_value(info["model"].clone())?;
    // SAFETY of the memory map: the file is only read while loaded.
    let vb = unsafe {
        candle_nn::VarBuilder::from_mmaped_safetensors(
            &[dir.join("reasoner.safetensors")],
            candle_core::DType::F32,
            &dev,
        )?
    };
    let net = ObjectReasoner::load(vb, &cfg)?;
    let test = GroundingSet::load(&dir.join("test"), &dev)?;
    println!("| split | phrasing | answerable | reachable | ignoring none | by kind |");
    println!("|---|---|---|---|---|---|");
    for (name, scenes) in SPLITS {
        let subset = GroundingSet {
            frames: test.frames.clone(),
            samples: test
                .samples
                .iter()
                .filter(|s| scenes.contains(&test.frames[s.frame].scene))
                .cloned()
                .collect(),
            recipe: test.recipe.clone(),
        };
        for phrasing in [Phrasing::Seen, Phrasing::Unseen] {
            let s = summarise(&score(&net, &subset, phrasing)?, 1.0);
            let kinds: Vec<String> = s
                .by_kind
                .iter()
                .map(|(k, (n, r))| format!("{k} {:.0} % of {n}", 100.0 * r))
                .collect();
            println!(
                "| {name} | {phrasing:?} | {} | {:.1} % | {:.1} % | {} |",
                s.answerable,
                100.0 * s.reachable as f64 / s.answerable.max(1) as f64,
                100.0 * s.grounded_ignoring_none,
                kinds.join(", ")
            );
        }
    }
    Ok(())
}
