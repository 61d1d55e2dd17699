//! The "not found" trade-off of a trained object reasoner: for thresholds on p(none), the share of
//! absent-object instructions refused and of answerable ones refused, on the validation and test
//! sets (seen and held-out phrasings).
//!
//! `cargo run -p mmgrasp-semantic --example not_found -- RUN/grounding`

use std::path::PathBuf;

use candle_core::Device;
use mmgrasp_semantic::grounding::{load_trained, score, summarise};
use mmgrasp_semantic::grounding_set::GroundingSet;
use mmgrasp_synth::instructions::Phrasing;

/// The thresholds shown.
const THRESHOLDS: [f64; 8] = [0.5, 0.9, 0.99, 0.999, 0.9999, 0.99999, 0.999999, 1.0];

fn main() -> anyhow::Result<()> {
    let dir = PathBuf::from(std::env::args().nth(1).expect("RUN/grounding"));
    let dev = Device::Cpu;
    let (net, _) = load_trained(&dir, &dev)?;
    let validation = GroundingSet::load(&dir.join("validation"), &dev)?;
    let test = GroundingSet::load(&dir.join("test"), &dev)?;
    let sets = [
        ("validation", score(&net, &validation, Phrasing::Seen)?),
        ("test, seen", score(&net, &test, Phrasing::Seen)?),
        ("test, held out", score(&net, &test, Phrasing::Unseen)?),
    ];
    println!(
        "| threshold | set | absent refused | answerable refused | reachable refused | grounded |"
    );
    println!("|---|---|---|---|---|---|");
    for t in THRESHOLDS {
        for (name, scored) in &sets {
            let s = summarise(scored, t);
            println!(
                "| {t} | {name} | {:.1} % | {:.1} % | {:.1} % | {:.1} % |",
                100.0 * s.absent_refused,
                100.0 * s.answerable_refused,
                100.0 * s.reachable_refused,
                100.0 * s.grounded
            );
        }
    }
    Ok(())
}
