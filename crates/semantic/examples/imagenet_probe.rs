//! Does the image encoder's own ImageNet classifier know the objects? For each box of a grounding
//! set that shows an object, the classifier's probabilities over the 1000 ImageNet classes (from
//! the crop appearance the set keeps), their text embedding Σ_c p_c · MiniLM(name_c), and how
//! often that embedding is nearest to the MiniLM embedding of the object's own category name among
//! the categories of its split (zero-shot: no training on our data).
//!
//! `cargo run --release -p mmgrasp-semantic --example imagenet_probe -- SETS BENCH CLASSES`
//! (SETS: a run's `grounding/` folder; CLASSES: the 1000 ImageNet class names, one per line)

use std::collections::BTreeMap;
use std::path::PathBuf;

use candle_core::{Device, Tensor, D};
use mmgrasp_semantic::assets::ModelHome;
use mmgrasp_semantic::grounding_set::GroundingSet;
use mmgrasp_semantic::image_encoder::ImageEncoder;
use mmgrasp_semantic::samples::read_library;
use mmgrasp_semantic::text::TextEncoder;
use mmgrasp_synth::objects::category::Category;

/// Classes kept of each box's distribution (the rest is noise).
const TOP: usize = 5;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let sets = PathBuf::from(args.next().expect("SETS"));
    let bench = PathBuf::from(args.next().expect("BENCH"));
    let classes_file = PathBuf::from(args.next().expect("CLASSES"));
    let dev = Device::Cpu;
    let home = ModelHome::from_env();
    let image = ImageEncoder::load(&home.image_model(), &dev)?;
    let text = TextEncoder::load(&home.text_model(), &dev)?;
    let names: Vec<String> = std::fs::read_to_string(&classes_file)?
        .lines()
        .map(str::to_owned)
        .collect();
    anyhow::ensure!(names.len() == 1000, "{} class names", names.len());
    let refs: Vec<&str> = names.iter().map(String::as_str).collect();
    let class_emb = refs
        .chunks(100)
        .map(|c| Ok(text.encode(c)?.sentence))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let class_emb = Tensor::cat(&class_emb, 0)?; // [1000, 384]
    let cats: Vec<Category> = Category::ALL_NAMED.to_vec();
    let cat_text: Vec<String> = cats.iter().map(|c| c.label().to_owned()).collect();
    let cat_refs: Vec<&str> = cat_text.iter().map(String::as_str).collect();
    let cat_emb = text.encode(&cat_refs)?.sentence; // [17, 384]
    let lib = read_library(&bench)?;
    for split in ["validation", "test"] {
        let set = GroundingSet::load(&sets.join(split), &dev)?;
        // category -> (boxes, zero-shot right among all 17, right among its split, top classes)
        let mut by_cat: BTreeMap<String, (usize, usize, usize, BTreeMap<String, f32>)> =
            BTreeMap::new();
        for f in &set.frames {
            if f.box_objects.is_empty() {
                continue;
            }
            let p = candle_nn::ops::softmax(&image.classify_pooled(&f.appearance)?, D::Minus1)?;
            let pv: Vec<Vec<f32>> = p.to_vec2()?;
            // Keep the top classes only, renormalised.
            let mut sparse = vec![vec![0f32; 1000]; pv.len()];
            for (row, out) in pv.iter().zip(sparse.iter_mut()) {
                let mut idx: Vec<usize> = (0..1000).collect();
                idx.sort_by(|&a, &b| row[b].total_cmp(&row[a]));
                let z: f32 = idx[..TOP].iter().map(|&i| row[i]).sum();
                idx[..TOP].iter().for_each(|&i| out[i] = row[i] / z);
            }
            let flat: Vec<f32> = sparse.iter().flatten().copied().collect();
            let sp = Tensor::from_vec(flat, (pv.len(), 1000), &dev)?;
            let emb = sp.matmul(&class_emb)?; // [N_b, 384]
            let norm = emb.sqr()?.sum_keepdim(D::Minus1)?.sqrt()?;
            let emb = emb.broadcast_div(&(norm + 1e-9)?)?;
            let sim: Vec<Vec<f32>> = emb.matmul(&cat_emb.t()?)?.to_vec2()?; // [N_b, 17]
            for (b, o) in f.box_objects.iter().enumerate() {
                let Some(o) = o else { continue };
                let info = &lib.objects[*o as usize];
                let Some(ci) = cats.iter().position(|c| *c == info.category) else {
                    continue;
                };
                let in_split = |j: usize| {
                    Category::UNKNOWN.contains(&cats[j]) == Category::UNKNOWN.contains(&cats[ci])
                };
                let argmax = |keep: &dyn Fn(usize) -> bool| {
                    (0..cats.len())
                        .filter(|&j| keep(j))
                        .max_by(|&x, &y| sim[b][x].total_cmp(&sim[b][y]))
                };
                let e = by_cat.entry(cat_text[ci].clone()).or_default();
                e.0 += 1;
                e.1 += usize::from(argmax(&|_| true) == Some(ci));
                e.2 += usize::from(argmax(&in_split) == Some(ci));
                for (c, v) in sparse[b].iter().enumerate() {
                    if *v > 0.0 {
                        *e.3.entry(names[c].clone()).or_default() += v;
                    }
                }
            }
        }
        println!("## {split}");
        println!("| category | boxes | nearest name of 17 | of its split | top ImageNet classes (mean p) |");
        println!("|---|---|---|---|---|");
        for (cat, (n, all, split_right, tops)) in &by_cat {
            let mut t: Vec<(&String, &f32)> = tops.iter().collect();
            t.sort_by(|a, b| b.1.total_cmp(a.1));
            let t: Vec<String> = t
                .iter()
                .take(4)
                .map(|(c, v)| format!("{c} {:.2}", *v / *n as f32))
                .collect();
            println!(
                "| {cat} | {n} | {:.0} % | {:.0} % | {} |",
                100.0 * *all as f64 / *n as f64,
                100.0 * *split_right as f64 / *n as f64,
                t.join(", ")
            );
        }
    }
    Ok(())
}
