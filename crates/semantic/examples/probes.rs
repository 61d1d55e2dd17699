//! Linear probes: can an object's category and colour word be read off what the semantic branch
//! gets of its box? Softmax regression on standardised features of every box that shows an object
//! (fit on the reasoner's training frames, scored on its validation frames).
//!
//! `cargo run -p mmgrasp-semantic --example probes -- RUN/grounding BENCH`
//!
//! Feature sets: the box features of eq. 1 (image box, camera-frame centroid and extent, mean RGB:
//! what the first design's boxes carried), the object descriptor (those plus the colour histogram,
//! principal spreads and table-frame place), the crop appearance (EfficientNet-Lite0, 1280), and
//! descriptor + appearance.

use std::path::PathBuf;

use candle_core::{DType, Device, Tensor, D};
use candle_nn::{linear, Module, Optimizer, VarBuilder, VarMap};
use mmgrasp_semantic::boxes::BOX_FEATURES;
use mmgrasp_semantic::grounding_set::GroundingSet;
use mmgrasp_semantic::samples::read_library;

/// Full-batch optimiser steps of each probe.
const STEPS: usize = 400;
/// Its learning rate.
const LR: f64 = 0.05;

/// Picks a box's features from its descriptor and appearance rows.
type Features = dyn Fn(&[f32], &[f32]) -> Vec<f32>;

struct Rows {
    x: Vec<Vec<f32>>,
    category: Vec<u32>,
    colour: Vec<u32>,
}

fn rows(
    set: &GroundingSet,
    lib: &mmgrasp_synth::objects::ObjectLibrary,
    pick: &Features,
    names: &mut (Vec<String>, Vec<String>),
) -> anyhow::Result<Rows> {
    let mut out = Rows {
        x: Vec::new(),
        category: Vec::new(),
        colour: Vec::new(),
    };
    let index = |list: &mut Vec<String>, v: String| -> u32 {
        match list.iter().position(|n| *n == v) {
            Some(i) => i as u32,
            None => {
                list.push(v);
                list.len() as u32 - 1
            }
        }
    };
    for f in &set.frames {
        let d: Vec<Vec<f32>> = f.descriptors.to_vec2()?;
        let a: Vec<Vec<f32>> = f.appearance.to_vec2()?;
        for (b, o) in f.box_objects.iter().enumerate() {
            let Some(o) = o else { continue };
            let info = &lib.objects[*o as usize];
            out.x.push(pick(&d[b], &a[b]));
            out.category
                .push(index(&mut names.0, serde_json::to_string(&info.category)?));
            out.colour.push(index(&mut names.1, info.colour.clone()));
        }
    }
    Ok(out)
}

/// Test accuracy of a softmax regression from `train` to `test` (features standardised by the
/// training set's mean and deviation).
fn probe(
    train: &[Vec<f32>],
    ty: &[u32],
    test: &[Vec<f32>],
    sy: &[u32],
    classes: usize,
) -> anyhow::Result<f64> {
    let dev = Device::Cpu;
    let dims = train[0].len();
    let n = train.len() as f32;
    let mut mean = vec![0f32; dims];
    let mut sd = vec![0f32; dims];
    for r in train {
        r.iter().enumerate().for_each(|(j, v)| mean[j] += v / n);
    }
    for r in train {
        r.iter()
            .enumerate()
            .for_each(|(j, v)| sd[j] += (v - mean[j]).powi(2) / n);
    }
    let sd: Vec<f32> = sd.iter().map(|v| v.sqrt().max(1e-6)).collect();
    let tensor = |rows: &[Vec<f32>]| -> anyhow::Result<Tensor> {
        let flat: Vec<f32> = rows
            .iter()
            .flat_map(|r| r.iter().enumerate().map(|(j, v)| (v - mean[j]) / sd[j]))
            .collect();
        Ok(Tensor::from_vec(flat, (rows.len(), dims), &dev)?)
    };
    let (x, xt) = (tensor(train)?, tensor(test)?);
    let y = Tensor::from_vec(ty.to_vec(), ty.len(), &dev)?;
    let map = VarMap::new();
    let layer = linear(
        dims,
        classes,
        VarBuilder::from_varmap(&map, DType::F32, &dev),
    )?;
    let mut opt = candle_nn::AdamW::new(
        map.all_vars(),
        candle_nn::ParamsAdamW {
            lr: LR,
            weight_decay: 1e-3,
            ..Default::default()
        },
    )?;
    for _ in 0..STEPS {
        let loss = candle_nn::loss::cross_entropy(&layer.forward(&x)?, &y)?;
        opt.backward_step(&loss)?;
    }
    let pred: Vec<u32> = layer.forward(&xt)?.argmax(D::Minus1)?.to_vec1()?;
    Ok(pred.iter().zip(sy).filter(|(p, t)| p == t).count() as f64 / sy.len().max(1) as f64)
}

fn majority(ty: &[u32], sy: &[u32]) -> f64 {
    let mut counts = std::collections::HashMap::new();
    ty.iter().for_each(|c| *counts.entry(c).or_insert(0) += 1);
    let top = counts.into_iter().max_by_key(|(_, n)| *n).map(|(c, _)| *c);
    sy.iter().filter(|c| Some(**c) == top).count() as f64 / sy.len().max(1) as f64
}

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let dir = PathBuf::from(args.next().expect("RUN/grounding"));
    let bench = PathBuf::from(args.next().expect("BENCH"));
    let dev = Device::Cpu;
    let lib = read_library(&bench)?;
    let train = GroundingSet::load(&dir.join("train"), &dev)?;
    // Scored on the validation scenes: the test scenes hold categories never trained on.
    let test = GroundingSet::load(&dir.join("validation"), &dev)?;
    type Pick = Box<Features>;
    let sets: [(&str, Pick); 4] = [
        (
            "box features of eq. 1",
            Box::new(|d, _| d[..BOX_FEATURES].to_vec()),
        ),
        ("object descriptor", Box::new(|d, _| d.to_vec())),
        ("crop appearance", Box::new(|_, a| a.to_vec())),
        ("descriptor + appearance", Box::new(|d, a| [d, a].concat())),
    ];
    println!("| features | category | colour |");
    println!("|---|---|---|");
    for (name, pick) in &sets {
        let mut names = (Vec::new(), Vec::new());
        let tr = rows(&train, &lib, pick.as_ref(), &mut names)?;
        let te = rows(&test, &lib, pick.as_ref(), &mut names)?;
        let cat = probe(&tr.x, &tr.category, &te.x, &te.category, names.0.len())?;
        let col = probe(&tr.x, &tr.colour, &te.x, &te.colour, names.1.len())?;
        if name.starts_with("box") {
            println!(
                "| majority class | {:.1} % | {:.1} % |",
                100.0 * majority(&tr.category, &te.category),
                100.0 * majority(&tr.colour, &te.colour)
            );
            eprintln!("{} training boxes, {} test boxes", tr.x.len(), te.x.len());
        }
        println!("| {name} | {:.1} % | {:.1} % |", 100.0 * cat, 100.0 * col);
    }
    Ok(())
}
