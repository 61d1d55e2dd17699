//! Diagnostic: where does a trained branch lose grasps? Per seed, on labelled frames:
//! - is the seed on a labelled object point;
//! - does its predicted approach view have any good label (view head);
//! - is the decoded (angle, depth) cell a good label along the predicted approach (heads), and along
//!   the ground-truth best view (heads without the view head's errors).
//!
//! Also writes graspnetAPI dumps of three decodings for `mmgrasp eval --scenes`:
//! `OUT/pred` (inference), `OUT/gt_view` (predicted seeds, ground-truth approach),
//! `OUT/teacher` (ground-truth seeds and approaches).
//!
//! `cargo run --release -p mmgrasp-net --example diagnose -- DATA MODEL_DIR OUT SCENE_FIRST SCENE_LAST [FRAMES]`
//! (`VIEWS_PER_SEED=N` overrides the model's views per seed).

use anyhow::Context;
use candle_core::Device;
use mmgrasp_data::layout::dump_path;
use mmgrasp_data::Camera;
use mmgrasp_geometry::views::DEPTHS_M;
use mmgrasp_net::collision::collision_filter;
use mmgrasp_net::model::{DecodedCells, Forward, GeometricBranch, Teacher};
use mmgrasp_net::targets::{Sample, SampleReader};
use mmgrasp_net::train::{load_model, teacher, TrainConfig};

#[derive(Default, Debug)]
struct Counts {
    seeds: usize,
    labelled: usize,
    view_good: usize,
    cell_good_pred_view: usize,
    any_good_pred_view: usize,
    cell_good_gt_view: usize,
    any_good_gt_view: usize,
    view_good_ray: usize,
    view_good_normal: usize,
    view_good_top5: usize,
    view_good_front: usize,
    depth_hist: [usize; 4],
    best_depth_hist: [usize; 4],
}

fn write(
    net: &GeometricBranch,
    sample: &Sample,
    fwd: &Forward,
    out: &std::path::Path,
) -> anyhow::Result<()> {
    let g = net.decode(&sample.points, fwd)?;
    let mut g = collision_filter(&g, &sample.points);
    g.sort_by_score();
    std::fs::create_dir_all(out.parent().context("dump parent")?)?;
    g.write_npy(out)?;
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 6 {
        anyhow::bail!("usage: diagnose DATA MODEL_DIR OUT SCENE_FIRST SCENE_LAST [FRAMES]");
    }
    let data = std::path::PathBuf::from(&a[1]);
    let model = std::path::PathBuf::from(&a[2]);
    let out = std::path::PathBuf::from(&a[3]);
    let (first, last): (u32, u32) = (a[4].parse()?, a[5].parse()?);
    let frames: usize = a.get(6).map_or(Ok(8), |s| s.parse())?;
    let dev = Device::Cpu;
    let mut cfg: TrainConfig = serde_json::from_slice(&std::fs::read(model.join("config.json"))?)?;
    if let Ok(v) = std::env::var("VIEWS_PER_SEED") {
        cfg.model.views_per_seed = v.parse().context("VIEWS_PER_SEED")?;
    }
    let net = load_model(&model.join("model.safetensors"), &cfg.model, &dev)?;
    let reader = SampleReader::new(&data, Camera::Realsense);
    let radius = cfg.model.generation.primitive_radius;
    let mut c = Counts::default();
    for s in first..=last {
        for f in 0..frames {
            let sample = reader.read(s, f, cfg.points, u64::from(s) << 16 ^ f as u64)?;
            let fwd = net.forward(&sample.points, None, &dev)?;
            // Ground-truth approaches for the predicted seeds.
            let gt_approaches: Vec<_> = fwd
                .seeds
                .indices
                .iter()
                .zip(&fwd.approaches)
                .map(|(&i, a)| {
                    match reader.best_view(&sample, i, cfg.supervision.views_by_fraction()) {
                        Some(v) => -reader.grid().views()[v],
                        None => *a,
                    }
                })
                .collect();
            let gt = Teacher {
                seeds: fwd.seeds.indices.clone(),
                approaches: gt_approaches,
                own_view: Vec::new(),
            };
            let fwd_gt = net.forward(&sample.points, Some(&gt), &dev)?;
            let t = teacher(
                &reader,
                &sample,
                cfg.model.generation.seeds,
                cfg.supervision,
                0,
            );
            let fwd_t = net.forward(&sample.points, Some(&t), &dev)?;
            for (mode, fw) in [("pred", &fwd), ("gt_view", &fwd_gt), ("teacher", &fwd_t)] {
                let path = dump_path(&out.join(mode), s, Camera::Realsense, f);
                write(&net, &sample, fw, &path)?;
            }
            let maps = reader.view_maps(&sample);
            let (cells, cells_gt) = (DecodedCells::new(&fwd)?, DecodedCells::new(&fwd_gt)?);
            for (m, &seed) in fwd.seeds.indices.iter().enumerate() {
                c.seeds += 1;
                let Some(vt) =
                    reader.view_target(&sample, &maps, seed, cfg.supervision.views_by_fraction())
                else {
                    continue;
                };
                c.labelled += 1;
                let pv = reader
                    .grid()
                    .nearest_view(&nalgebra::Unit::new_normalize(fwd.approaches[m]));
                c.view_good += usize::from(vt[pv] > 0.0);
                let p = sample.points[seed];
                let ray = p.coords.normalize();
                let grid = reader.grid();
                c.view_good_ray +=
                    usize::from(vt[grid.nearest_view(&nalgebra::Unit::new_normalize(ray))] > 0.0);
                let nbrs: Vec<_> = sample
                    .points
                    .iter()
                    .filter(|q| (*q - p).norm() < radius)
                    .copied()
                    .collect();
                if let Some(pr) = mmgrasp_geometry::local_geometry::primitives(
                    &p,
                    &nbrs,
                    radius,
                    &mmgrasp_geometry::Point3::origin(),
                ) {
                    c.view_good_normal += usize::from(
                        vt[grid.nearest_view(&nalgebra::Unit::new_normalize(-pr.normal))] > 0.0,
                    );
                }
                let vs: Vec<f32> = fwd.seeds.view_scores.get(m)?.to_vec1()?;
                let mut order: Vec<usize> = (0..vs.len()).collect();
                order.sort_by(|&i, &j| vs[j].total_cmp(&vs[i]));
                c.view_good_top5 += usize::from(order[..5].iter().any(|&v| vt[v] > 0.0));
                let front = order
                    .iter()
                    .copied()
                    .find(|&v| (-grid.views()[v]).dot(&ray) > 0.5)
                    .unwrap_or(order[0]);
                c.view_good_front += usize::from(vt[front] > 0.0);
                for (fw, cl, good, any) in [
                    (
                        &fwd,
                        &cells,
                        &mut c.cell_good_pred_view,
                        &mut c.any_good_pred_view,
                    ),
                    (
                        &fwd_gt,
                        &cells_gt,
                        &mut c.cell_good_gt_view,
                        &mut c.any_good_gt_view,
                    ),
                ] {
                    let Some(tg) = reader.seed_target(
                        &sample,
                        seed,
                        &fw.approaches[m],
                        cfg.supervision.log_scores(),
                    ) else {
                        continue;
                    };
                    let (k, d) = cl.cell(m);
                    *good += usize::from(tg.score[k * DEPTHS_M.len() + d] > 0.0);
                    *any += usize::from(tg.score.iter().any(|&x| x > 0.0));
                    if std::ptr::eq(fw, &fwd_gt) {
                        c.depth_hist[d] += 1;
                        let best = (0..tg.score.len())
                            .max_by(|&i, &j| tg.score[i].total_cmp(&tg.score[j]))
                            .unwrap_or(0);
                        if tg.score[best] > 0.0 {
                            c.best_depth_hist[best % DEPTHS_M.len()] += 1;
                        }
                    }
                }
            }
        }
        eprintln!("scene {s}: {c:?}");
    }
    println!("{c:#?}");
    Ok(())
}
