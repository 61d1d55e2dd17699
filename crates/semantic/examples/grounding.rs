//! Grounding accuracy of a saved Stage-2 model on saved test features, per instruction kind and
//! phrasing (what `mmgrasp train --stage 2` prints, split finer).
//!
//! `cargo run --release -p mmgrasp-semantic --example grounding -- RUN_DIR [model|text_blind]
//! [DEMONSTRATIONS_DIR...]` (with demonstration folders of `mmgrasp sim --policy oracle
//! --demonstrations`: on the simulator's decisions instead of the run's test features)
//!
//! Columns: grounding (the chosen grasp lies on a correct target) of the policy, of the same
//! policy offering its candidates box first (`ranking::box_first`), the cascaded
//! baseline (when the run has `cascade.safetensors`), the geometric score and a random candidate;
//! then label success (on target and force closure at μ = 0.8, collision-free) of policy and cascade.

use std::collections::BTreeMap;
use std::path::PathBuf;

use candle_core::Device;
use mmgrasp_semantic::cascade::{BoxMatcher, MatcherConfig};
use mmgrasp_semantic::samples::Stage2Data;
use mmgrasp_semantic::stage2::{evaluate, load, Chooser, Stage2Config};
use mmgrasp_synth::instructions::Phrasing;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let run = PathBuf::from(args.next().expect("RUN_DIR"));
    let variant = args.next().unwrap_or_else(|| "model".into());
    let dev = Device::Cpu;
    let mut cfg: Stage2Config = serde_json::from_slice(&std::fs::read(run.join("config.json"))?)?;
    cfg.model.text_blind = variant == "text_blind";
    let net = load(
        &run.join(format!("{variant}.safetensors")),
        &cfg.model,
        &dev,
    )?;
    let demos: Vec<PathBuf> = args.map(PathBuf::from).collect();
    let data = if demos.is_empty() {
        Stage2Data::load(&run.join("test_features"), &dev)?
    } else {
        let mut d = Stage2Data::default();
        for dir in &demos {
            d.append(mmgrasp_semantic::demonstrations::read(dir, &dev)?);
        }
        d
    };
    let cascade_path = run.join("cascade.safetensors");
    let cascade = if cascade_path.is_file() {
        // SAFETY of the memory map: the file is only read while loaded.
        let vb = unsafe {
            candle_nn::VarBuilder::from_mmaped_safetensors(
                &[&cascade_path],
                candle_core::DType::F32,
                &dev,
            )
        }?;
        Some(BoxMatcher::load(vb, &MatcherConfig::default())?)
    } else {
        None
    };
    println!(
        "{variant}: {} frames, {} instructions",
        data.frames.len(),
        data.samples.len()
    );
    let mut kinds: BTreeMap<String, Stage2Data> = BTreeMap::new();
    for s in &data.samples {
        let k = format!("{:?}", s.instruction.kind);
        let e = kinds.entry(k).or_insert_with(|| Stage2Data {
            frames: data.frames.clone(),
            samples: Vec::new(),
        });
        e.samples.push(s.clone());
    }
    println!(
        "{:<12} {:>6} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} | {:>9} {:>9}",
        "kind",
        "n",
        "policy",
        "box first",
        "cascade",
        "geometric",
        "random",
        "reachable",
        "succ pol",
        "succ casc"
    );
    let pct = |v: Option<f64>| v.map_or("-".into(), |v| format!("{:.1}%", 100.0 * v));
    for (k, d) in kinds
        .iter()
        .chain(std::iter::once((&"all".to_string(), &data)))
    {
        for ph in [Phrasing::Seen, Phrasing::Unseen] {
            let p = evaluate(&Chooser::Policy(&net), d, ph)?;
            if p.samples == 0 {
                continue;
            }
            let b = evaluate(&Chooser::BoxFirst(&net), d, ph)?;
            let g = evaluate(&Chooser::GeometricScore, d, ph)?;
            let c = cascade
                .as_ref()
                .map(|m| evaluate(&Chooser::Cascade(m), d, ph))
                .transpose()?;
            println!(
                "{:<12} {:>6} {:>8.1}% {:>8.1}% {:>9} {:>8.1}% {:>8.1}% {:>8.1}% | {:>9} {:>9}  ({ph:?})",
                k,
                p.samples,
                100.0 * p.accuracy,
                100.0 * b.accuracy,
                pct(c.as_ref().map(|c| c.accuracy)),
                100.0 * g.accuracy,
                100.0 * p.random,
                100.0 * p.reachable as f64 / p.samples.max(1) as f64,
                pct(p.success),
                pct(c.and_then(|c| c.success)),
            );
        }
    }
    Ok(())
}
