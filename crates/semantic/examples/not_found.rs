//! The "not found" trade-off of a trained object reasoner: for thresholds on p(none), the share of
//! absent-object instructions refused and of answerable ones refused, on the validation and test
//! sets (seen and held-out phrasings); the threshold `choose_threshold` picks for several
//! validation budgets and what each gives on the test; where the refusals are by object split.
//!
//! `cargo run -p mmgrasp-semantic --example not_found -- RUN/grounding`

use std::path::PathBuf;

use candle_core::Device;
use mmgrasp_semantic::grounding::{
    choose_threshold, load_trained, on_scenes, score, summarise, TEST_SPLITS,
};
use mmgrasp_semantic::grounding_set::GroundingSet;
use mmgrasp_synth::instructions::Phrasing;

/// Shares of the reachable validation instructions that may be refused.
const BUDGETS: [f64; 6] = [0.0, 0.001, 0.002, 0.005, 0.01, 0.02];

/// The thresholds shown.
const THRESHOLDS: [f64; 8] = [0.5, 0.659, 0.8, 0.9, 0.95, 0.99, 0.999, 1.0];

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
    for (name, scored) in &sets[1..] {
        let s = summarise(scored, f64::INFINITY);
        let kinds: Vec<String> = s
            .by_kind
            .iter()
            .map(|(k, (_, g))| format!("{k} {:.1} %", 100.0 * g))
            .collect();
        println!(
            "\n{name}, ignoring none: {:.1} %; {}",
            100.0 * s.grounded_ignoring_none,
            kinds.join(", ")
        );
    }
    println!("\n| validation budget | threshold | test seen: absent / reachable refused | held out: absent / reachable refused |");
    println!("|---|---|---|---|");
    for b in BUDGETS {
        let t = choose_threshold(&sets[0].1, b);
        let (s, u) = (summarise(&sets[1].1, t), summarise(&sets[2].1, t));
        println!(
            "| {:.1} % | {t:.6} | {:.1} / {:.1} % | {:.1} / {:.1} % |",
            100.0 * b,
            100.0 * s.absent_refused,
            100.0 * s.reachable_refused,
            100.0 * u.absent_refused,
            100.0 * u.reachable_refused
        );
    }
    // Where the answerable refusals are: the test's object splits (seen / similar / novel objects)
    // at the run's own threshold.
    let info: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("reasoner.json"))?)?;
    let threshold = info["threshold"].as_f64().unwrap_or(1.0);
    println!("\nat the run's threshold {threshold:.4}, seen phrasings, by object split");
    println!("| split | absent refused | answerable refused | reachable refused | grounded ignoring none |");
    println!("|---|---|---|---|---|");
    for (name, scenes) in TEST_SPLITS {
        let s = summarise(
            &score(&net, &on_scenes(&test, &scenes), Phrasing::Seen)?,
            threshold,
        );
        println!(
            "| {name} | {:.1} % | {:.1} % | {:.1} % | {:.1} % |",
            100.0 * s.absent_refused,
            100.0 * s.answerable_refused,
            100.0 * s.reachable_refused,
            100.0 * s.grounded_ignoring_none
        );
    }
    Ok(())
}
