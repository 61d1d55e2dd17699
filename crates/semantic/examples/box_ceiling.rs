//! How many instructions have a box showing a correct object (the grounding's ceiling), with the
//! boxes of distance alone and with touching objects split by colour:
//! `cargo run --release -p mmgrasp-semantic --example box_ceiling -- BENCH [SCENES] [LIMITS]`
//! (scenes `95-99` by default, the validation scenes; colour limits in RGB [0, 1], `0.15,0.25,0.35`).
//! Per limit: reachable instructions, boxes per frame, and objects visible per frame.

use mmgrasp_data::{Camera, GraspNetRoot};
use mmgrasp_geometry::workspace::workspace_and_table;
use mmgrasp_geometry::Point3;
use mmgrasp_semantic::boxes::object_boxes_split;
use mmgrasp_semantic::samples::{
    frame_facts, frame_jobs, label_object_at, majority, read_frame, read_library, FrameFiles,
};
use mmgrasp_synth::instructions::{instructions_for, Phrasing};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let root = std::path::PathBuf::from(args.first().ok_or("usage: box_ceiling BENCH")?);
    let (lo, hi) = args
        .get(1)
        .and_then(|r| r.split_once('-'))
        .map(|(a, b)| (a.parse::<u32>(), b.parse::<u32>()))
        .map_or(Ok((95, 99)), |(a, b)| a.and_then(|a| b.map(|b| (a, b))))?;
    let limits: Vec<Option<f64>> = std::iter::once(None)
        .chain(
            args.get(2)
                .map_or("0.15,0.25,0.35", String::as_str)
                .split(',')
                .map(|x| x.parse().ok()),
        )
        .collect();
    let scenes: Vec<u32> = (lo..=hi).collect();
    let ds = GraspNetRoot::new(&root);
    let library = read_library(&root)?;
    let cam = Camera::Realsense;
    let jobs = frame_jobs(&ds, cam, &scenes, 1)?;
    // Per limit: (reachable, instructions, boxes, visible objects).
    let mut tally = vec![(0usize, 0usize, 0usize, 0usize); limits.len()];
    for &(scene, frame) in &jobs {
        let FrameFiles {
            k,
            label,
            rgb,
            cloud,
        } = read_frame(&ds, cam, scene, frame)?;
        let seed = (u64::from(scene) << 16) ^ frame as u64;
        // The plane the workspace was cropped by, as the pipeline takes it.
        let (indices, table) = workspace_and_table(&cloud, seed);
        let workspace: Vec<Point3<f64>> = indices.into_iter().map(|i| cloud[i]).collect();
        let facts = frame_facts(&ds, &library, cam, scene, frame)?;
        let instructions = instructions_for(&facts, Phrasing::Seen, seed);
        let visible: std::collections::BTreeSet<u32> = workspace
            .iter()
            .filter_map(|p| label_object_at(&label, &k, p))
            .collect();
        for (t, &limit) in tally.iter_mut().zip(&limits) {
            let boxes = object_boxes_split(&workspace, table.as_ref(), &k, Some(&rgb), limit);
            let shown: Vec<Option<u32>> = boxes
                .iter()
                .map(|b| {
                    majority(
                        b.points
                            .iter()
                            .map(|&i| label_object_at(&label, &k, &workspace[i])),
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
    println!("{} frames of scenes {lo}-{hi}", jobs.len());
    println!("colour split    reachable             boxes/frame  objects/frame");
    for (&limit, &(r, n, b, v)) in limits.iter().zip(&tally) {
        let name = limit.map_or("none (distance)".to_string(), |l| format!("{l:.2}"));
        println!(
            "{name:<15} {r:>5} / {n:<5} {:>5.1} %  {:>10.2}  {:>12.2}",
            100.0 * r as f64 / n.max(1) as f64,
            b as f64 / jobs.len().max(1) as f64,
            v as f64 / jobs.len().max(1) as f64
        );
    }
    Ok(())
}
