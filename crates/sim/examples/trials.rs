//! Seeded oracle trials with a summary: `cargo run --release -p mmgrasp-sim --example trials -- N`
//! (the oracle's success rate is the simulator's own ceiling).

use std::collections::BTreeMap;

use mmgrasp_sim::episode::{run_trial, Outcome};
use mmgrasp_sim::execute::Attempt;
use mmgrasp_sim::policy::Oracle;
use mmgrasp_synth::objects::{LibraryConfig, ObjectLibrary};

fn main() {
    let n: u64 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(10);
    let lib = ObjectLibrary::generate(&LibraryConfig::default(), 0);
    let mut outcomes: BTreeMap<String, usize> = BTreeMap::new();
    let mut attempts: BTreeMap<String, usize> = BTreeMap::new();
    let (mut actions, mut wall, mut sim) = (0usize, 0.0, 0.0);
    let mut oracle = Oracle::new(0);
    let start: u64 = std::env::var("START")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    for seed in start..start + n {
        let r = run_trial(&lib, &mut oracle, seed).expect("trial");
        *outcomes.entry(format!("{:?}", r.outcome)).or_default() += 1;
        for a in &r.actions {
            let k = match &a.attempt {
                Attempt::Lifted { held, .. } => format!("lifted (held {held})"),
                Attempt::Aborted { .. } => a.attempt.kind().to_string(),
                other => format!("{other:?}"),
            };
            *attempts.entry(k).or_default() += 1;
        }
        actions += r.actions.len();
        wall += r.wall_s;
        sim += r.sim_s;
        println!(
            "trial {seed}: {:?} in {} actions, {:?}, disturbance {:?} m",
            r.outcome,
            r.actions.len(),
            r.instruction,
            r.actions
                .iter()
                .map(|a| (a.disturbance_m * 1000.0).round() / 1000.0)
                .collect::<Vec<_>>()
        );
    }
    let ok = outcomes
        .get(&format!("{:?}", Outcome::Success))
        .copied()
        .unwrap_or(0);
    println!(
        "oracle: {ok}/{n} successes, {:.2} actions per trial, {:.1} s wall per trial, real-time factor {:.1}",
        actions as f64 / n as f64,
        wall / n as f64,
        sim / wall
    );
    println!("outcomes {outcomes:?}");
    println!("attempts {attempts:?}");
}
