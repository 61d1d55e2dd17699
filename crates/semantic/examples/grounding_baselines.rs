//! The grounding table's baselines ([`mmgrasp_semantic::object_matcher`]): the cascaded
//! baseline's box matcher and its text-blind copy, trained on a run's cached grounding sets as the
//! run's reasoners were (its training set and extra roots, rephrased alike, the same schedule) and
//! scored on its test scenes by split, phrasing and kind, ignoring "none", beside the reasoner's
//! rows of `reasoner_variants`.
//!
//! `cargo run --release -p mmgrasp-semantic --example grounding_baselines -- SETS [EPOCHS]`
//! (SETS: a `train --stage 2 --reasoner-only` run's `grounding/` folder; EPOCHS: default the run's)

use std::path::{Path, PathBuf};

use candle_core::{Device, D};
use mmgrasp_semantic::grounding::{input, score_by, summarise, summarise_by_split, Scored};
use mmgrasp_semantic::grounding_set::GroundingSet;
use mmgrasp_semantic::object_matcher::{self, ObjectMatcher, ObjectMatcherConfig};
use mmgrasp_semantic::reasoner::ReasonerInput;
use mmgrasp_semantic::stage2::Schedule;
use mmgrasp_synth::instructions::{Phrasing, Rephrasing};

/// The run's training set: `train` and every `train-extra*` root beside it.
fn training_set(sets: &Path, dev: &Device) -> anyhow::Result<GroundingSet> {
    let mut set = GroundingSet::load(&sets.join("train"), dev)?;
    let mut extras: Vec<PathBuf> = std::fs::read_dir(sets)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().is_some_and(|x| x == "safetensors")
                && p.file_stem()
                    .is_some_and(|s| s.to_string_lossy().starts_with("train-extra"))
        })
        .collect();
    extras.sort();
    for p in extras {
        set.extend(GroundingSet::load(&p.with_extension(""), dev)?)?;
    }
    Ok(set)
}

/// The test rows by split and phrasing, then over the whole test, as `reasoner_variants` prints
/// them.
fn print_rows(label: &str, test: &GroundingSet, scored: &[(Phrasing, Vec<Scored>)]) {
    for (name, phrasing, s) in summarise_by_split(test, scored) {
        println!(
            "| {label} | {name} | {phrasing:?} | {} | {:.1} % | {} |",
            s.answerable,
            100.0 * s.grounded_ignoring_none,
            s.kinds_line(0)
        );
    }
    for (phrasing, rows) in scored {
        let s = summarise(rows, 1.0);
        println!(
            "| {label} | all test | {phrasing:?} | {} | {:.1} % | {} |",
            s.answerable,
            100.0 * s.grounded_ignoring_none,
            s.kinds_line(1)
        );
    }
}

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let sets = PathBuf::from(args.next().expect("SETS"));
    let dev = Device::Cpu;
    let info: serde_json::Value =
        serde_json::from_slice(&std::fs::read(sets.join("reasoner.json"))?)?;
    let mut schedule: Schedule = serde_json::from_value(info["schedule"].clone())?;
    if let Some(e) = args.next() {
        schedule.epochs = e.parse()?;
    }
    let mut train_set = training_set(&sets, &dev)?;
    let test = GroundingSet::load(&sets.join("test"), &dev)?;
    if info["rephrased"].as_bool().unwrap_or(false) {
        // As the run did (`train --stage 2` rephrases its training set after loading it).
        let home = mmgrasp_semantic::assets::ModelHome::from_env();
        let text = mmgrasp_semantic::text::TextEncoder::load(&home.text_model(), &dev)?;
        let how = Rephrasing {
            modifiers: info["modifiers"].as_bool().unwrap_or(false),
            synonyms: info["synonyms"].as_bool().unwrap_or(false),
        };
        let n = train_set.rephrase_with(&text, schedule.seed, |i, r| how.apply(i, r))?;
        println!(
            "rephrased {n} of {} training instructions, as the run",
            train_set.samples.len()
        );
    }
    println!("| chooser | split | phrasing | answerable | ignoring none | by kind |");
    println!("|---|---|---|---|---|---|");
    for text_blind in [false, true] {
        let label = if text_blind {
            "text-blind matcher"
        } else {
            "cascaded matcher"
        };
        let cfg = ObjectMatcherConfig {
            // The cascade's own width.
            dim: mmgrasp_semantic::cascade::MatcherConfig::default().dim,
            text_blind,
        };
        let (map, net) = object_matcher::init(&cfg, schedule.seed, &dev)?;
        object_matcher::train(&net, &map, &train_set, schedule, |log, _| {
            eprintln!(
                "{label}: epoch {} loss {:.3} ({:.0} s)",
                log.epoch, log.loss, log.seconds
            );
            Ok(())
        })?;
        let answer = |s: &mmgrasp_semantic::grounding_set::GroundingSample| {
            probabilities(&net, &input(&test, s))
        };
        let scored = [Phrasing::Seen, Phrasing::Unseen]
            .into_iter()
            .map(|phrasing| Ok((phrasing, score_by(&test, phrasing, answer)?)))
            .collect::<anyhow::Result<Vec<_>>>()?;
        print_rows(label, &test, &scored);
    }
    Ok(())
}

fn probabilities(net: &ObjectMatcher, x: &ReasonerInput) -> mmgrasp_semantic::Result<Vec<f32>> {
    Ok(candle_nn::ops::softmax(&net.forward(x)?, D::Minus1)?.to_vec1()?)
}
