//! How many instructions have a box showing a correct object (the grounding's ceiling), with the
//! boxes of distance alone and with touching objects split by colour:
//! `cargo run --release -p mmgrasp-semantic --example box_ceiling -- BENCH [SCENES] [LIMITS]`
//! (scenes `95-99` by default, the validation scenes; colour limits in RGB [0, 1], `0.15,0.25,0.35`).
//! Per limit: reachable instructions, boxes per frame, and objects visible per frame.

use mmgrasp_semantic::boxes::object_boxes_split;
use mmgrasp_semantic::samples::{label_object_at, majority};
use mmgrasp_synth::instructions::{instructions_for, Phrasing};

#[path = "common/bench_args.rs"]
mod bench_args;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let bench = bench_args::Bench::from_args(&args, "usage: box_ceiling BENCH", (95, 99))?;
    let (lo, hi) = bench.scenes;
    let limits: Vec<Option<f64>> = std::iter::once(None)
        .chain(
            args.get(2)
                .map_or("0.15,0.25,0.35", String::as_str)
                .split(',')
                .map(|x| x.parse().ok()),
        )
        .collect();
    // Per limit: (reachable, instructions, boxes, visible objects).
    let mut tally = vec![(0usize, 0usize, 0usize, 0usize); limits.len()];
    for &(scene, frame) in &bench.jobs {
        // The plane the workspace was cropped by, as the pipeline takes it.
        let f = bench.read(scene, frame)?;
        let (k, label, rgb) = (&f.files.k, &f.files.label, &f.files.rgb);
        let (seed, workspace, table, facts) = (f.seed, &f.workspace, f.table, &f.facts);
        let instructions = instructions_for(facts, Phrasing::Seen, seed);
        let visible: std::collections::BTreeSet<u32> = workspace
            .iter()
            .filter_map(|p| label_object_at(label, k, p))
            .collect();
        for (t, &limit) in tally.iter_mut().zip(&limits) {
            let boxes = object_boxes_split(workspace, table.as_ref(), k, Some(rgb), limit);
            let shown: Vec<Option<u32>> = boxes
                .iter()
                .map(|b| {
                    majority(
                        b.points
                            .iter()
                            .map(|&i| label_object_at(label, k, &workspace[i])),
                    )
                })
                .collect();
            t.0 += instructions
                .iter()
                .filter(|i| {
                    shown
                        .iter()
                        .any(|s| s.is_some_and(|o| i.satisfied_by.contains(&o)))
                })
                .count();
            t.1 += instructions.len();
            t.2 += boxes.len();
            t.3 += visible.len();
        }
    }
    println!("{} frames of scenes {lo}-{hi}", bench.jobs.len());
    println!("colour split    reachable             boxes/frame  objects/frame");
    for (&limit, &(r, n, b, v)) in limits.iter().zip(&tally) {
        let name = limit.map_or("none (distance)".to_string(), |l| format!("{l:.2}"));
        println!(
            "{name:<15} {r:>5} / {n:<5} {:>5.1} %  {:>10.2}  {:>12.2}",
            100.0 * r as f64 / n.max(1) as f64,
            b as f64 / bench.jobs.len().max(1) as f64,
            v as f64 / bench.jobs.len().max(1) as f64
        );
    }
    Ok(())
}
