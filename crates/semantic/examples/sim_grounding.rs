//! How a trained object reasoner grounds the simulator's instructions on its own camera: the
//! decision frames of `mmgrasp sim --policy oracle --demonstrations DIR`, scored as the
//! benchmark's test is (the most probable box, ignoring "none"): each decision, then by kind.
//!
//! `cargo run --release -p mmgrasp-semantic --example sim_grounding -- RUN/grounding DIR...`

use std::path::Path;

use candle_core::Device;
use mmgrasp_semantic::grounding::{load_trained, score, summarise};
use mmgrasp_semantic::grounding_set::GroundingSet;
use mmgrasp_semantic::samples::Stage2Data;
use mmgrasp_synth::instructions::Phrasing;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (run, dirs) = args.split_first().expect("RUN/grounding DIR...");
    let dev = Device::Cpu;
    let (net, _) = load_trained(Path::new(run), &dev)?;
    let mut data = Stage2Data::default();
    for dir in dirs {
        data.append(mmgrasp_semantic::demonstrations::read(
            Path::new(dir),
            &dev,
        )?);
    }
    let set = GroundingSet::from_stage2(&data);
    let scored = score(&net, &set, Phrasing::Seen)?;
    for (s, scored) in set.samples.iter().zip(&scored) {
        let f = &set.frames[s.frame];
        println!(
            "trial {} action {}: {:?} -> {} (p none {:.2}); boxes show {:?}, correct {:?}",
            f.scene,
            f.frame,
            s.instruction.text,
            if scored.hit { "right box" } else { "wrong box" },
            scored.none,
            f.box_objects,
            s.instruction.satisfied_by
        );
    }
    let s = summarise(&scored, 1.0);
    println!(
        "{} decisions: reachable {:.1} %, grounded (ignoring none) {:.1} %",
        s.answerable,
        100.0 * s.reachable as f64 / s.answerable.max(1) as f64,
        100.0 * s.grounded_ignoring_none
    );
    for (kind, (n, rate)) in &s.by_kind {
        println!("  {kind:<11} {n:>4}  {:.1} %", 100.0 * rate);
    }
    Ok(())
}
