//! Why an instruction's correct object has no box of its own (the grounding's ceiling):
//! `cargo run --release -p mmgrasp-semantic --example unreachable -- BENCH [SCENES] [LIMIT]`
//! (scenes `100-189` by default, the test scenes; colour split `0.2`, the shipped one; the table
//! plane fitted on the whole cloud, as the pipeline takes it, and the one refitted on the workspace
//! compared with the dataset's). Each
//! correct object of an unreachable instruction (Seen phrasing) is put in one class: not in view
//! (no workspace point shows it), low (its points lie at most `OBJECT_HEIGHT_M` above the table),
//! dropped (in no box: a cluster under `MIN_CLUSTER_POINTS` or past `MAX_BOXES`) or merged (most
//! of its points in a box another object has the most points of), with its points in view.

use std::collections::BTreeMap;

use mmgrasp_geometry::workspace::{fit_table_plane, OBJECT_HEIGHT_M};
use mmgrasp_geometry::Point3;
use mmgrasp_semantic::boxes::object_boxes_split;
use mmgrasp_semantic::samples::{label_object_at, majority};
use mmgrasp_synth::instructions::{instructions_for, Phrasing};

/// A fitted plane this far from the dataset's table, in angle (deg) or at the table's origin (m),
/// counts as wrong.
const WRONG_TABLE_DEG: f64 = 5.0;
const WRONG_TABLE_M: f64 = 0.01;

#[path = "common/bench_args.rs"]
mod bench_args;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let bench = bench_args::Bench::from_args(&args, "usage: unreachable BENCH", (100, 189))?;
    let (lo, hi) = bench.scenes;
    let limit: f64 = args.get(2).map_or(Ok(0.2), |s| s.parse())?;
    let (mut instructions, mut unreachable) = (0usize, 0usize);
    // Frames whose plane is off the dataset's table: refitted on the workspace, on the whole cloud.
    let mut wrong_tables = [0usize; 2];
    // Class -> (objects, their points in view), and merged objects by (own, host) category.
    let mut classes: BTreeMap<&str, (usize, usize)> = BTreeMap::new();
    let mut merged_with: BTreeMap<(String, String), usize> = BTreeMap::new();
    let mut low_by: BTreeMap<String, usize> = BTreeMap::new();
    for &(scene, frame) in &bench.jobs {
        // The boxes take the plane the workspace was cropped by, as the pipeline does; the
        // workspace's own plane is reported beside it.
        let f = bench.read(scene, frame)?;
        let (k, label, rgb) = (&f.files.k, &f.files.label, &f.files.rgb);
        let (seed, workspace, table, facts) = (f.seed, &f.workspace, f.table, &f.facts);
        let refitted = fit_table_plane(workspace, seed);
        // The fitted plane against the dataset's table (its z = 0, z up).
        let m = mmgrasp_semantic::grounding_set::table_from_camera_matrix(
            &bench.ds, bench.cam, scene, frame,
        )?;
        let true_normal = mmgrasp_geometry::Vector3::new(m[(2, 0)], m[(2, 1)], m[(2, 2)]);
        for (i, (t, name)) in [(&refitted, "workspace"), (&table, "full cloud")]
            .into_iter()
            .enumerate()
        {
            let Some(t) = t else { continue };
            let angle = t
                .normal
                .dot(&true_normal)
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees();
            let on_table = Point3::from(-true_normal * m[(2, 3)]);
            let off = t.height(&on_table).abs();
            if angle > WRONG_TABLE_DEG || off > WRONG_TABLE_M {
                wrong_tables[i] += 1;
                eprintln!("table ({name}): scene {scene} frame {frame} angle {angle:.1} deg, off {off:.3} m");
            }
        }
        let category = |id: u32| {
            facts
                .iter()
                .find(|f| f.id == id)
                .map_or("?".to_string(), |f| format!("{:?}", f.category))
        };
        let labels: Vec<Option<u32>> = workspace
            .iter()
            .map(|p| label_object_at(label, k, p))
            .collect();
        let boxes = object_boxes_split(workspace, table.as_ref(), k, Some(rgb), Some(limit));
        let mut box_of = vec![None; workspace.len()];
        for (b, x) in boxes.iter().enumerate() {
            for &i in &x.points {
                box_of[i] = Some(b);
            }
        }
        let shown: Vec<Option<u32>> = boxes
            .iter()
            .map(|b| majority(b.points.iter().map(|&i| labels[i])))
            .collect();
        for ins in instructions_for(facts, Phrasing::Seen, seed) {
            if ins.satisfied_by.is_empty() {
                continue;
            }
            instructions += 1;
            if shown
                .iter()
                .any(|s| s.is_some_and(|o| ins.satisfied_by.contains(&o)))
            {
                continue;
            }
            unreachable += 1;
            for &o in &ins.satisfied_by {
                let mine: Vec<usize> = (0..workspace.len())
                    .filter(|&i| labels[i] == Some(o))
                    .collect();
                let high = mine
                    .iter()
                    .filter(|&&i| {
                        table
                            .as_ref()
                            .is_none_or(|t| t.height(&workspace[i]) > OBJECT_HEIGHT_M)
                    })
                    .count();
                let mut in_box: BTreeMap<usize, usize> = BTreeMap::new();
                for &i in &mine {
                    if let Some(b) = box_of[i] {
                        *in_box.entry(b).or_default() += 1;
                    }
                }
                let boxed: usize = in_box.values().sum();
                let class = if mine.is_empty() {
                    "not in view"
                } else if high * 2 < mine.len() {
                    "low"
                } else if boxed * 2 < high {
                    "dropped"
                } else {
                    let host = in_box.iter().max_by_key(|e| e.1).map(|e| *e.0);
                    if let Some(h) = host.and_then(|b| shown[b]) {
                        *merged_with.entry((category(o), category(h))).or_default() += 1;
                    }
                    "merged"
                };
                if class == "low" {
                    *low_by.entry(category(o)).or_default() += 1;
                    if std::env::var("UNREACHABLE_DEBUG").is_ok() {
                        let h: Vec<f64> = mine
                            .iter()
                            .filter_map(|&i| table.as_ref().map(|t| t.height(&workspace[i])))
                            .collect();
                        let mx = h.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                        let mn = h.iter().copied().fold(f64::INFINITY, f64::min);
                        eprintln!("low: scene {scene} frame {frame} {} {:?} n {} height {mn:.3}..{mx:.3} table {:?}", category(o), ins.text, mine.len(), table);
                    }
                }
                let e = classes.entry(class).or_default();
                e.0 += 1;
                e.1 += mine.len();
            }
        }
    }
    println!(
        "{} frames of scenes {lo}-{hi}, colour split {limit}: {unreachable} of {instructions} instructions unreachable ({:.1} %)",
        bench.jobs.len(),
        100.0 * unreachable as f64 / instructions.max(1) as f64
    );
    println!(
        "frames whose fitted table is over {WRONG_TABLE_DEG} deg or {WRONG_TABLE_M} m off the dataset's: {} fitted on the workspace, {} on the whole cloud",
        wrong_tables[0], wrong_tables[1]
    );
    println!("low, by category: {low_by:?}");
    for (c, (n, pts)) in &classes {
        println!(
            "{c:<12} {n:>6} objects, {:>7.1} points in view each",
            *pts as f64 / (*n).max(1) as f64
        );
    }
    let mut pairs: Vec<_> = merged_with.into_iter().collect();
    pairs.sort_by_key(|p| std::cmp::Reverse(p.1));
    println!("merged (own category, the box's):");
    for ((a, b), n) in pairs.iter().take(15) {
        println!("  {a:<12} into {b:<12} {n}");
    }
    Ok(())
}
