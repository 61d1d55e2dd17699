//! Trains object-reasoner variants on cached grounding sets (a run's `grounding/` folder) and
//! reports each on the test scenes by split and phrasing: which change helps the held-out
//! phrasings and the Unknown split, not only the validation scenes.
//!
//! `cargo run --release -p mmgrasp-semantic --example reasoner_variants -- SETS OUT VARIANT [EPOCHS] [SEED]`
//! (SETS: a run's `grounding/` folder; OUT: where a trained variant's weights go)
//!
//! VARIANT: `trained` (no training: the reasoner SETS' run trained, reported), `base` (the sets as
//! built) or `known-absent` (training drops the absent-object instructions that name an
//! Unknown-split category: "give me the banana" on a training scene taught the word itself to mean
//! "none", so it could never ground a banana later; sets built since name only training
//! categories there), `relations` / `no-relations` (the reasoner with or without the pairwise
//! terms of [`mmgrasp_semantic::relations`]; `base` keeps the sets' own configuration),
//! `sentence` (the sentence-embedding token), `both`, `modifiers` (training names and relations
//! with a word before the label, [`mmgrasp_synth::instructions::with_modifier`]) and
//! `relations-modifiers`, `sentence-modifiers`, `all` (relations, sentence and modifiers),
//! `sizes` / `sizes=LOG` (the training objects resized, [`mmgrasp_semantic::objects::jitter_sizes`],
//! by up to [`mmgrasp_semantic::objects::SIZE_JITTER`] or LOG), and
//! `ensemble=W1,W2,...` (no training: reasoners of the sets' configuration with the weights of
//! each file, their probabilities averaged). A `+exclusivity` suffix (e.g.
//! `ensemble=W1,W2+exclusivity`) answers with mutual exclusivity for unfamiliar target nouns
//! ([`mmgrasp_semantic::exclusivity`]), as `mmgrasp predict --exclusivity` does. `+unknown-names`
//! takes the Unknown split's category names as known to the rules (reasoners trained with a root
//! of `data generate --seen-unknown-per-category`). `+nearest-parts` (with `+nearest`) also asks
//! a relation's target and anchor by their nearest training names, and `+nearest-uncoloured` looks
//! the phrases up without their colour words, as the pipeline has done since 2026-12-25;
//! `+nearest-product` joins a nearest name's answer by the plain product, "none" included, as the
//! pipeline did until then, instead of [`mmgrasp_semantic::nearest_name::with_nearest`]; `+verb`
//! also asks an instruction whose request verb is a held-out one with a training verb
//! ([`mmgrasp_semantic::request`]); `+nearest-two=D` (with `+nearest`) also asks the best other
//! category when its similarity is within D of the nearest one's, and keeps the answer of the two
//! whose "none" is lower, `+nearest-mix=D` their boxes summed and "none" the lower (measured
//! 2026-12-25, not in the pipeline); `+nearest-fallback=T` asks the second nearest category only
//! where the nearest one's "none" is at least T and keeps its answer where its own is below, as
//! the pipeline does at its model's threshold T since 2026-12-25 (from similarity
//! `nearest_name::SECOND_MIN_SIMILARITY`, `+nearest-second-floor=F` for another; `+nearest-two=D`
//! for a margin, the pipeline's is `nearest_name::SECOND_MARGIN`).

use std::path::PathBuf;

use candle_core::{DType, Device, D};
use mmgrasp_semantic::grounding::{
    choose_threshold, init_reasoner, load_trained, score, score_by, summarise, summarise_by_split,
    train, MAX_ANSWERABLE_REFUSED,
};
use mmgrasp_semantic::grounding_set::{GroundingSample, GroundingSet};
use mmgrasp_semantic::reasoner::{ObjectReasoner, ReasonerConfig, ReasonerInput};
use mmgrasp_semantic::stage2::Schedule;
use mmgrasp_semantic::{composition, exclusivity, nearest_name};
use mmgrasp_synth::instructions::{InstructionKind, Phrasing, Rephrasing};
use mmgrasp_synth::objects::category::Category;

fn names_unknown_category(text: &str) -> bool {
    Category::UNKNOWN.iter().any(|c| text.contains(c.label()))
}

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let sets = PathBuf::from(args.next().expect("SETS"));
    let out = PathBuf::from(args.next().expect("OUT"));
    let variant = args.next().expect("VARIANT");
    let mut flags = variant.split('+');
    let (variant, flags): (String, Vec<String>) = (
        flags.next().unwrap_or_default().to_owned(),
        flags.map(str::to_owned).collect(),
    );
    let exclusivity = flags.iter().any(|f| f == "exclusivity");
    // The reasoners also read the Unknown split's names (a root with their instances): the
    // answer-time rules take those names as known.
    let known =
        mmgrasp_semantic::branch::named_categories(flags.iter().any(|f| f == "unknown-names"));
    // Relations by their parts ([`mmgrasp_semantic::composition`]); "parts-own" also multiplies
    // in the reasoner's own answer to the whole relation.
    let parts = flags.iter().any(|f| f.starts_with("parts"));
    let parts_own = flags.iter().any(|f| f == "parts-own");
    // `nearest-parts`: a relation's target and anchor also asked by their nearest training names
    // (with `nearest`).
    let nearest_parts = flags.iter().any(|f| f == "nearest-parts");
    // `nearest-uncoloured`: the phrase's colour words left out of its nearest-name lookup.
    let uncoloured = flags.iter().any(|f| f == "nearest-uncoloured");
    // `nearest-product`: the two answers joined by their plain product, "none" included (the
    // rule until 2026-12-25), instead of [`nearest_name::with_nearest`].
    let product = flags.iter().any(|f| f == "nearest-product");
    // `verb`: an instruction with a held-out request verb also asked with a training one
    // ([`mmgrasp_semantic::request`]).
    let verb = flags.iter().any(|f| f == "verb");
    // `nearest-mix=D`: as `nearest-two=D`, the two answers' boxes summed, "none" the lower.
    let mix = flags.iter().any(|f| f.starts_with("nearest-mix="));
    // `nearest-fallback=T`: the second nearest category asked where the nearest one's "none" is
    // at least T (the model's threshold) and its answer kept where its own is below, as
    // [`nearest_name::resolve`] does (within `nearest-two=D` of the nearest, if given).
    let fallback: Option<f64> = flags
        .iter()
        .find_map(|f| f.strip_prefix("nearest-fallback="))
        .map(str::parse)
        .transpose()?;
    // `nearest-second-floor=F`: the second nearest category asked from similarity F (with
    // `nearest-fallback`; else [`nearest_name::SECOND_MIN_SIMILARITY`], and `nearest`'s
    // threshold without it).
    let second_floor: Option<f32> = flags
        .iter()
        .find_map(|f| f.strip_prefix("nearest-second-floor="))
        .map(str::parse)
        .transpose()?
        .or(fallback.map(|_| nearest_name::SECOND_MIN_SIMILARITY));
    let two: Option<f32> = flags
        .iter()
        .find_map(|f| {
            f.strip_prefix("nearest-two=")
                .or_else(|| f.strip_prefix("nearest-mix="))
        })
        .map(str::parse)
        .transpose()?;
    // Colours named with a target or an anchor also asked by themselves
    // ([`mmgrasp_semantic::colours`]).
    // `colours=F`: with F instead of the rule's floor.
    let colours: Option<f32> = match flags.iter().find(|f| f.starts_with("colours")) {
        Some(f) => Some(match f.strip_prefix("colours=") {
            Some(v) => v.parse()?,
            None => mmgrasp_semantic::colours::OFF_COLOUR_FLOOR,
        }),
        None => None,
    };
    // Names whose phrase is no training name asked again by the nearest training category's
    // label (by the text encoder's sentence similarity), when at least this similar.
    let nearest: Option<f32> = match flags.iter().find(|f| f.starts_with("nearest")) {
        Some(f) => Some(match f.strip_prefix("nearest=") {
            Some(v) => v.parse()?,
            None => mmgrasp_semantic::nearest_name::MIN_SIMILARITY,
        }),
        None => None,
    };
    let epochs: usize = args.next().map_or(Ok(6), |e| e.parse())?;
    // The initialisation's and shuffling's seed (the rephrasing keeps the run's).
    let seed: u64 = args.next().map_or(Ok(0), |e| e.parse())?;
    std::fs::create_dir_all(&out)?;
    let dev = Device::Cpu;
    let info: serde_json::Value =
        serde_json::from_slice(&std::fs::read(sets.join("reasoner.json"))?)?;
    let mut cfg: ReasonerConfig = serde_json::from_value(info["model"].clone())?;
    let mut train_set = GroundingSet::load(&sets.join("train"), &dev)?;
    let validation = GroundingSet::load(&sets.join("validation"), &dev)?;
    let test = GroundingSet::load(&sets.join("test"), &dev)?;
    let before = train_set.samples.len();
    let mut size_jitter = 0.0;
    match variant.as_str() {
        "base" | "trained" => {}
        "sizes" => size_jitter = mmgrasp_semantic::objects::SIZE_JITTER,
        v if v.starts_with("sizes=") => size_jitter = v["sizes=".len()..].parse()?,
        v if v.starts_with("ensemble=") => {}
        "relations" => cfg.relations = true,
        "no-relations" => cfg.relations = false,
        "sentence" => cfg.sentence = true,
        "both" => (cfg.relations, cfg.sentence) = (true, true),
        "modifiers" => {}
        "relations-modifiers" => cfg.relations = true,
        "sentence-modifiers" => cfg.sentence = true,
        "all" => (cfg.relations, cfg.sentence) = (true, true),
        "known-absent" => train_set.samples.retain(|s| {
            !(s.absent()
                && s.instruction.kind == InstructionKind::Name
                && names_unknown_category(&s.instruction.text))
        }),
        v => anyhow::bail!("unknown variant {v}"),
    }
    let trained = variant == "trained" || variant.starts_with("ensemble=");
    if !trained && info["rephrased"].as_bool().unwrap_or(false) {
        // As the run did (`train --stage 2` rephrases its training set after loading it).
        let home = mmgrasp_semantic::assets::ModelHome::from_env();
        let text = mmgrasp_semantic::text::TextEncoder::load(&home.text_model(), &dev)?;
        let seed = info["schedule"]["seed"].as_u64().unwrap_or(0);
        let n = if variant.contains("modifiers") || variant == "all" {
            let how = Rephrasing {
                modifiers: true,
                synonyms: false,
            };
            train_set.rephrase_with(&text, seed, |i, r| how.apply(i, r))?
        } else {
            train_set.rephrase(&text, seed)?
        };
        println!("rephrased {n} training instructions, as the run");
    }
    println!(
        "{variant}: {} of {before} training samples",
        train_set.samples.len()
    );
    let nets = if let Some(list) = variant.strip_prefix("ensemble=") {
        list.split(',')
            .map(|w| {
                // SAFETY of the memory map: the file is only read while loaded.
                let vb = unsafe {
                    candle_nn::VarBuilder::from_mmaped_safetensors(&[w], DType::F32, &dev)?
                };
                Ok(ObjectReasoner::load(vb, &cfg)?)
            })
            .collect::<anyhow::Result<Vec<_>>>()?
    } else if variant == "trained" {
        vec![load_trained(&sets, &dev)?.0]
    } else {
        let schedule = Schedule {
            epochs,
            lr: 1e-3,
            decay_every: epochs.div_ceil(3) * 2,
            batch: 16,
            seed,
        };
        let (map, net) = init_reasoner(&cfg, schedule.seed, &dev)?;
        train(
            &net,
            &map,
            &train_set,
            (schedule, 0),
            size_jitter,
            |log, _| {
                let v = summarise(&score(&net, &validation, Phrasing::Seen)?, 1.0);
                println!(
                    "epoch {} loss {:.3} validation {:.1} % ({:.0} s)",
                    log.epoch,
                    log.loss,
                    100.0 * v.grounded_ignoring_none,
                    log.seconds
                );
                Ok(())
            },
        )?;
        map.save(out.join("reasoner.safetensors"))?;
        vec![net]
    };
    let home = mmgrasp_semantic::assets::ModelHome::from_env();
    let encoder = if exclusivity || parts || colours.is_some() || nearest.is_some() {
        Some(mmgrasp_semantic::text::TextEncoder::load(
            &home.text_model(),
            &dev,
        )?)
    } else {
        None
    };
    let encoded: std::cell::RefCell<std::collections::HashMap<String, candle_core::Tensor>> =
        Default::default();
    let encode = |s: &str| -> mmgrasp_semantic::Result<candle_core::Tensor> {
        if let Some(t) = encoded.borrow().get(s) {
            return Ok(t.clone());
        }
        let t = encoder
            .as_ref()
            .expect("an encoder")
            .encode(&[s])?
            .tokens
            .squeeze(0)?;
        encoded.borrow_mut().insert(s.to_owned(), t.clone());
        Ok(t)
    };
    // With exclusivity: each training category asked for by its label, as the pipeline does.
    let named_tokens = if exclusivity {
        let text = encoder.as_ref().expect("an encoder");
        known
            .iter()
            .map(|c| {
                let ins = format!("{} {}", exclusivity::NAME_TEMPLATE, c.label());
                Ok(text.encode(&[ins.as_str()])?.tokens.squeeze(0)?)
            })
            .collect::<anyhow::Result<Vec<_>>>()?
    } else {
        Vec::new()
    };
    // The nets' probabilities averaged (one net: its own).
    let mean = |x: &ReasonerInput| -> mmgrasp_semantic::Result<Vec<f32>> {
        let mut sum = vec![0f32; 1 + x.objects.dim(0)?];
        for n in &nets {
            let p = candle_nn::ops::softmax(&n.forward(x)?, D::Minus1)?.to_vec1::<f32>()?;
            for (a, b) in sum.iter_mut().zip(p) {
                *a += b;
            }
        }
        Ok(sum.into_iter().map(|p| p / nets.len() as f32).collect())
    };
    let sentence = |t: &str| -> mmgrasp_semantic::Result<Vec<f32>> {
        Ok(encoder
            .as_ref()
            .expect("an encoder")
            .encode(&[t])?
            .sentence
            .squeeze(0)?
            .to_vec1()?)
    };
    let training_names = nearest_name::training_names(known);
    let categories: Vec<Category> = training_names.iter().map(|(c, _)| *c).collect();
    let name_vectors: Vec<Vec<f32>> = if nearest.is_some() {
        training_names
            .iter()
            .map(|(_, n)| sentence(n))
            .collect::<mmgrasp_semantic::Result<_>>()?
    } else {
        Vec::new()
    };
    let mapped: std::cell::RefCell<std::collections::BTreeMap<String, (&str, f32)>> =
        Default::default();
    let seconds: std::cell::RefCell<std::collections::BTreeMap<String, (&str, f32)>> =
        Default::default();
    let answer = |set: &GroundingSet, s: &GroundingSample| -> mmgrasp_semantic::Result<Vec<f32>> {
        let f = &set.frames[s.frame];
        let x = ReasonerInput {
            text: &s.text,
            objects: &f.descriptors,
            appearance: &f.appearance,
        };
        let mut p = mean(&x)?;
        let n = f.descriptors.dim(0)?;
        let relation = composition::parts(&s.instruction.text).is_some();
        // As the pipeline does ([`mmgrasp_semantic::nearest_name::resolve`]).
        let with_nearest = |text: &str, p: Vec<f32>| -> mmgrasp_semantic::Result<Vec<f32>> {
            let (Some(tau), Some(phrase)) = (
                nearest,
                mmgrasp_synth::instructions::name_phrase(text, known).and_then(|phrase| {
                    if uncoloured {
                        nearest_name::uncoloured(&phrase)
                    } else {
                        Some(phrase)
                    }
                }),
            ) else {
                return Ok(p);
            };
            let v = sentence(&phrase)?;
            let (i, sim) = nearest_name::nearest(&v, &name_vectors).expect("names");
            let c = training_names[i].0;
            mapped.borrow_mut().insert(phrase.clone(), (c.label(), sim));
            if sim < tau {
                return Ok(p);
            }
            let q = encode(&format!("{} {}", nearest_name::NAME_TEMPLATE, c.label()))?;
            let mut other = mean(&ReasonerInput { text: &q, ..x })?;
            // `nearest-two=D`: the best other category too when within D of the nearest; the
            // answer of the two whose "none" is lower.
            let asked_second = match fallback {
                Some(t) => f64::from(other[0]) >= t && training_names[i].1 != phrase,
                None => two.is_some(),
            };
            if asked_second {
                let d = two.unwrap_or(f32::INFINITY);
                let second = nearest_name::second_nearest(&v, &name_vectors, &categories, c)
                    .map(|(j, s2)| (training_names[j].0, s2));
                let floor = second_floor.unwrap_or(tau);
                if let Some((k, s2)) = second.filter(|(_, s2)| sim - s2 <= d && *s2 >= floor) {
                    seconds.borrow_mut().insert(phrase.clone(), (k.label(), s2));
                    let q2 = encode(&format!("{} {}", nearest_name::NAME_TEMPLATE, k.label()))?;
                    let alt = mean(&ReasonerInput { text: &q2, ..x })?;
                    if mix {
                        // The boxes of both meanings, "none" the lower one.
                        let none = other[0].min(alt[0]);
                        let boxes: Vec<f32> = other[1..]
                            .iter()
                            .zip(&alt[1..])
                            .map(|(a, b)| a + b)
                            .collect();
                        let total: f32 = boxes.iter().sum();
                        other = std::iter::once(none)
                            .chain(boxes.iter().map(|b| b / total * (1.0 - none)))
                            .collect();
                    } else if let Some(t) = fallback {
                        if nearest_name::second_asked(&other, &alt, t) {
                            other = alt;
                        }
                    } else if alt[0] < other[0] {
                        other = alt;
                    }
                }
            }
            Ok(match product {
                true => composition::with_own(&other, &p),
                false => nearest_name::with_nearest(&other, &p),
            })
        };
        if !(relation && parts) && n > 0 {
            let own = p.clone();
            p = with_nearest(&s.instruction.text, p)?;
            // As [`mmgrasp_semantic::request::resolve`] does, when no nearest name was asked.
            let asked = mmgrasp_semantic::request::with_training_verb(&s.instruction.text);
            if let (true, true, Some(asked)) = (verb, p == own, asked) {
                let q = encode(&asked)?;
                let other = mean(&ReasonerInput { text: &q, ..x })?;
                p = nearest_name::with_nearest(&other, &p);
            }
        }
        // As [`mmgrasp_semantic::colours::resolve`] does.
        let with_colour = |text: &str, p: Vec<f32>| -> mmgrasp_semantic::Result<Vec<f32>> {
            match (colours, mmgrasp_semantic::colours::question(text)) {
                (Some(floor), Some(q)) if n > 0 => {
                    let t = encode(&q.asked)?;
                    let c = mean(&ReasonerInput { text: &t, ..x })?;
                    let weight: Vec<f32> = c[1..].iter().map(|c| c + floor).collect();
                    Ok(mmgrasp_semantic::asking::reweighted(&p, &weight))
                }
                _ => Ok(p),
            }
        };
        if parts && n > 0 {
            if let Some(parts) = composition::parts(&s.instruction.text) {
                let sign = composition::side_sign(&parts.side).expect("a side");
                let tt = encode(&parts.target)?;
                let at = encode(&parts.anchor)?;
                let (mut target, mut anchor) = (
                    mean(&ReasonerInput { text: &tt, ..x })?,
                    mean(&ReasonerInput { text: &at, ..x })?,
                );
                if nearest_parts {
                    target = with_nearest(&parts.target, target)?;
                    anchor = with_nearest(&parts.anchor, anchor)?;
                }
                let target = with_colour(&parts.target, target)?;
                let anchor = with_colour(&parts.anchor, anchor)?;
                let lateral: Vec<f32> = f
                    .descriptors
                    .narrow(1, mmgrasp_semantic::objects::CENTROID_COLUMN + 1, 1)?
                    .flatten_all()?
                    .to_vec1()?;
                let target = if parts_own {
                    let own: Vec<f32> = target.iter().zip(&p).map(|(a, b)| a * b).collect();
                    let total: f32 = own.iter().sum();
                    own.iter().map(|v| v / total).collect()
                } else {
                    target
                };
                return Ok(composition::by_parts(&target, &anchor, &lateral, sign));
            }
        }
        let p = with_colour(&s.instruction.text, p)?;
        if named_tokens.is_empty()
            || n == 0
            || mmgrasp_synth::instructions::unfamiliar_name(&s.instruction.text, known).is_none()
        {
            return Ok(p);
        }
        let named = named_tokens
            .iter()
            .map(|t| mean(&ReasonerInput { text: t, ..x }))
            .collect::<mmgrasp_semantic::Result<Vec<_>>>()?;
        Ok(exclusivity::exclusive(&p, &exclusivity::unnamed(&named, n)))
    };
    // Every test sample answered once per phrasing, for the reports below.
    let scored_test = [Phrasing::Seen, Phrasing::Unseen]
        .into_iter()
        .map(|phrasing| Ok((phrasing, score_by(&test, phrasing, |x| answer(&test, x))?)))
        .collect::<anyhow::Result<Vec<_>>>()?;
    // The samples each score belongs to (score_by keeps the set's order within a phrasing).
    let samples_of = |phrasing: Phrasing| {
        test.samples
            .iter()
            .filter(move |s| s.instruction.phrasing == phrasing)
    };
    println!("| split | phrasing | answerable | ignoring none | by kind |");
    println!("|---|---|---|---|---|");
    for (name, phrasing, s) in summarise_by_split(&test, &scored_test) {
        println!(
            "| {name} | {phrasing:?} | {} | {:.1} % | {} |",
            s.answerable,
            100.0 * s.grounded_ignoring_none,
            s.kinds_line(0)
        );
    }
    // Every test answer, one JSON line each, for offline analysis ("not found" thresholds).
    if let Ok(path) = std::env::var("MMGRASP_VARIANTS_DUMP") {
        let mut lines = String::new();
        for (phrasing, scored) in &scored_test {
            for (s, r) in samples_of(*phrasing).zip(scored) {
                let row = serde_json::json!({
                    "scene": test.frames[s.frame].scene,
                    "phrasing": phrasing,
                    "kind": s.instruction.kind,
                    "text": s.instruction.text,
                    "absent": r.absent,
                    "reachable": r.reachable,
                    "hit": r.hit,
                    "none": r.none,
                });
                lines.push_str(&row.to_string());
                lines.push('\n');
            }
        }
        std::fs::write(&path, lines)?;
        println!("wrote {path}");
    }
    // Names by the label they use (the text after the verb): which words the reasoner misreads.
    for (phrasing, scored) in &scored_test {
        let phrasing = *phrasing;
        let samples = test
            .samples
            .iter()
            .filter(|s| s.instruction.phrasing == phrasing);
        let mut by_label: std::collections::BTreeMap<String, (usize, usize)> = Default::default();
        for (s, r) in samples.zip(scored) {
            if r.kind != InstructionKind::Name || r.absent {
                continue;
            }
            let words: Vec<&str> = s.instruction.text.split(' ').collect();
            let after = words.iter().rposition(|w| *w == "the").map_or(0, |i| i + 1);
            let e = by_label.entry(words[after..].join(" ")).or_default();
            e.0 += 1;
            e.1 += usize::from(r.hit);
        }
        let row: Vec<String> = by_label
            .iter()
            .map(|(l, (n, h))| format!("{l} {:.0} ({n})", 100.0 * *h as f64 / *n as f64))
            .collect();
        println!("names, {phrasing:?}, ignoring none: {}", row.join(", "));
    }
    if nearest.is_some() {
        let line = |m: &std::collections::BTreeMap<String, (&str, f32)>| {
            let row: Vec<String> = m
                .iter()
                .map(|(p, (c, sim))| format!("{p} -> {c} ({sim:.2})"))
                .collect();
            row.join(", ")
        };
        println!("nearest training names: {}", line(&mapped.borrow()));
        println!(
            "second nearest categories asked: {}",
            line(&seconds.borrow())
        );
    }
    // "Not found" at the threshold the CLI would choose on the validation scenes.
    let validated = score_by(&validation, Phrasing::Seen, |x| answer(&validation, x))?;
    let threshold = choose_threshold(&validated, MAX_ANSWERABLE_REFUSED);
    for (phrasing, scored) in &scored_test {
        let s = summarise(scored, 1.0);
        let t = summarise(scored, threshold);
        println!(
            "all test, {phrasing:?}: {:.1} % ignoring none; not found at p(none) >= {threshold:.6}: \
             {:.1} % of absent refused, {:.1} % of answerable ({:.1} % of reachable)",
            100.0 * s.grounded_ignoring_none,
            100.0 * t.absent_refused,
            100.0 * t.answerable_refused,
            100.0 * t.reachable_refused
        );
    }
    Ok(())
}
