//! `mmgrasp train --stage 2 --reasoner-only` and the first part of `--stage 2`: the object
//! reasoner (which box an instruction means, or none) trained on every frame of the training
//! scenes, its "not found" threshold chosen on validation scenes, measured on the test scenes by
//! instruction kind and phrasing. Writes `OUT/grounding/`: the sets (reused), `reasoner.safetensors`,
//! `reasoner.json` (its config and threshold), `metrics.jsonl` and `summary.json`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use mmgrasp_data::Camera;
use mmgrasp_semantic::assets::ModelHome;
use mmgrasp_semantic::ensemble::{member_path, ReasonerEnsemble};
use mmgrasp_semantic::grounding::{
    choose_threshold, ensemble_score, init_reasoner, score, summarise, train, Summary,
    MAX_ANSWERABLE_REFUSED,
};
use mmgrasp_semantic::grounding_set::{build, GroundingSet, GroundingSpec};
use mmgrasp_semantic::image_encoder::ImageEncoder;
use mmgrasp_semantic::reasoner::{ObjectReasoner, ReasonerConfig};
use mmgrasp_semantic::stage2::Schedule;
use mmgrasp_semantic::text::TextEncoder;
use mmgrasp_synth::instructions::{held_categories, Phrasing, Rephrasing};
use mmgrasp_synth::objects::category::Category;
use serde::{Deserialize, Serialize};

/// Instructions that fit no object, per kind (name, colour, class) and frame.
pub const ABSENT_PER_KIND: usize = 1;

/// Settings of one reasoner run.
#[derive(Debug, Clone)]
pub struct GroundingRun {
    pub data: PathBuf,
    /// The run's folder; the reasoner's files go to `out/grounding/`.
    pub out: PathBuf,
    pub train_scenes: Vec<u32>,
    pub validation_scenes: Vec<u32>,
    pub test_scenes: Vec<u32>,
    /// Every n-th test frame.
    pub test_stride: usize,
    pub schedule: Schedule,
    pub model: ReasonerConfig,
    pub resume: bool,
    /// Draw each training instruction's verb from a wider set of training verbs
    /// ([`GroundingSet::rephrase`]).
    pub rephrase: bool,
    /// With `rephrase`: a word before the target's label in some training names and relations
    /// ([`mmgrasp_synth::instructions::with_modifier`]).
    pub modifiers: bool,
    /// With `rephrase`: training labels swapped for training-only synonyms in some names and
    /// relations ([`mmgrasp_synth::instructions::with_synonyms`]).
    pub synonyms: bool,
    /// Reasoners trained alike from seeds `seed..seed + members` (the rephrasing is seed's for all),
    /// answering together ([`ReasonerEnsemble`]); the reported figures and threshold are theirs.
    pub members: usize,
    /// Training objects resized by up to this log factor ([`mmgrasp_semantic::objects::jitter_sizes`];
    /// 0: none).
    pub size_jitter: f64,
    /// Further dataset roots whose `train_scenes` join the training set (e.g. one generated with
    /// more object instances, `data generate --seen-per-category`); validation and test stay `data`'s.
    pub extra_data: Vec<PathBuf>,
    /// Training categories each member never reads the names of, named instead by nouns of no
    /// category ([`mmgrasp_synth::instructions::held_categories`], different per member; 0: none).
    pub novel_words: usize,
    /// The training sets' absent-object instructions also name the Unknown split's categories
    /// ("give me the drill" where no drill is): for members trained with a root that holds their
    /// instances (`data generate --seen-unknown-per-category`), which teaches those names as
    /// objects too. Without it a member never learns that such a name can mean nothing.
    pub absent_unknown_names: bool,
}

/// What `reasoner.json` holds: enough to load and use the reasoner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReasonerFile {
    pub model: ReasonerConfig,
    /// "Not found" when p(none) is at least this.
    pub threshold: f64,
    pub schedule: Schedule,
    pub epochs_done: usize,
    /// Trained on rephrased instructions ([`GroundingRun::rephrase`]; false in files before it).
    #[serde(default)]
    pub rephrased: bool,
    /// With modifiers before labels ([`GroundingRun::modifiers`]; false in files before it).
    #[serde(default)]
    pub modifiers: bool,
    /// With synonyms of labels ([`GroundingRun::synonyms`]; false in files before it).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub synonyms: bool,
    /// [`GroundingRun::size_jitter`] (0 in files before it).
    #[serde(default)]
    pub size_jitter: f64,
    /// [`GroundingRun::extra_data`] (none in files before it).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub extra_data: Vec<PathBuf>,
    /// The training categories whose names this member never read ([`GroundingRun::novel_words`];
    /// none in files before it).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub held_categories: Vec<Category>,
    /// [`GroundingRun::absent_unknown_names`] (false in files before it).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub absent_unknown_names: bool,
}

/// The set of `frames` (a dataset root, its scenes, every n-th frame), cached as `dir/stem`.
fn set(
    run: &GroundingRun,
    (root, scenes, stride): (&Path, &[u32], usize),
    dir: &Path,
    stem: &str,
    (phrasings, vocabulary): (&[Phrasing], &[Category]),
    enc: (&TextEncoder, &ImageEncoder, &candle_core::Device),
) -> Result<GroundingSet> {
    // Holding names out needs each frame's objects, which sets before them did not keep.
    let complete =
        |s: &GroundingSet| run.novel_words == 0 || s.frames.iter().all(|f| !f.objects.is_empty());
    let path = dir.join(stem);
    let spec = GroundingSpec {
        root,
        camera: Camera::Realsense,
        scenes,
        frame_stride: stride,
        phrasings,
        absent_per_kind: ABSENT_PER_KIND,
        seed: run.schedule.seed,
        colour_split: run.model.colour_split,
        absent_vocabulary: vocabulary,
    };
    if path.with_extension("json").is_file() {
        match GroundingSet::load(&path, enc.2) {
            Ok(s) if s.recipe.as_ref() == Some(&spec.recipe()) && complete(&s) => return Ok(s),
            Ok(_) => println!(
                "{}: built another way (boxes or absent-object words, or without its frames' objects), building it again",
                path.display()
            ),
            Err(_) => {}
        }
    }
    let b = super::stage2::bar(0, &format!("{stem} frames"));
    let s = build(&spec, enc.0, enc.1, enc.2, |done, total| {
        b.set_length(total as u64);
        b.set_position(done as u64);
    })?;
    b.finish_and_clear();
    s.save(&path)?;
    Ok(s)
}

/// Trains (or resumes) the reasoner and reports it, loading the encoders from the model home.
pub fn run_grounding(run: &GroundingRun) -> Result<GroundingReport> {
    let device = candle_core::Device::Cpu;
    let home = ModelHome::from_env();
    let text = TextEncoder::load(&home.text_model(), &device)?;
    let image = ImageEncoder::load(&home.image_model(), &device)?;
    run_grounding_with(run, (&text, &image, &device))
}

/// [`run_grounding`] with encoders already loaded (Stage 2 shares its own).
pub fn run_grounding_with(
    run: &GroundingRun,
    enc: (&TextEncoder, &ImageEncoder, &candle_core::Device),
) -> Result<GroundingReport> {
    let dir = run.out.join("grounding");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let device = enc.2;
    let t0 = std::time::Instant::now();
    let seen = [Phrasing::Seen];
    let both = [Phrasing::Seen, Phrasing::Unseen];
    // Training and validation scenes hold training categories only, and their absent-object
    // instructions name only those (a word is never taught as "none" alone); the test's name any.
    let known = (&seen[..], &Category::TRAINING[..]);
    let absent_in_training = match run.absent_unknown_names {
        true => (&seen[..], &Category::ALL_NAMED[..]),
        false => known,
    };
    let mut train_set = set(
        run,
        (&run.data, &run.train_scenes, 1),
        &dir,
        "train",
        absent_in_training,
        enc,
    )?;
    for (i, root) in run.extra_data.iter().enumerate() {
        // Named by place and root, so a cached set of another root is not taken for it.
        let name = root.file_name().map_or_else(
            || "root".to_owned(),
            |n| {
                n.to_string_lossy()
                    .replace(|c: char| !c.is_ascii_alphanumeric(), "_")
            },
        );
        let stem = format!("train-extra{i}-{name}");
        let extra = set(
            run,
            (root, &run.train_scenes, 1),
            &dir,
            &stem,
            absent_in_training,
            enc,
        )?;
        println!(
            "{}: {} frames, {} instructions joined to the training set",
            root.display(),
            extra.frames.len(),
            extra.samples.len()
        );
        train_set.extend(extra)?;
    }
    let validation = set(
        run,
        (&run.data, &run.validation_scenes, 1),
        &dir,
        "validation",
        known,
        enc,
    )?;
    let any = (&both[..], &Category::ALL_NAMED[..]);
    let test = set(
        run,
        (&run.data, &run.test_scenes, run.test_stride),
        &dir,
        "test",
        any,
        enc,
    )?;
    println!(
        "grounding sets: {} / {} / {} frames, {} / {} / {} instructions (train / validation / test) in {:.0} s",
        train_set.frames.len(),
        validation.frames.len(),
        test.frames.len(),
        train_set.samples.len(),
        validation.samples.len(),
        test.samples.len(),
        t0.elapsed().as_secs_f64()
    );
    // Without held-out names every member trains on one rephrased set; with them each on its own.
    let shared = if run.novel_words == 0 {
        Some(rephrase(run, std::mem::take(&mut train_set), enc.0)?)
    } else {
        None
    };
    let mut nets = Vec::with_capacity(run.members);
    for i in 0..run.members {
        let held = member_held(run, i)?;
        let net = match &shared {
            Some(set) => train_member(run, i, &held, (set, &validation), device)?,
            None => {
                let mut own = train_set.clone();
                let (before, after) =
                    own.with_novel_words(enc.0, run.schedule.seed + i as u64, &held)?;
                println!(
                    "reasoner {}: the names of {held:?} held out ({before} -> {after} training instructions)",
                    i + 1
                );
                let own = rephrase(run, own, enc.0)?;
                train_member(run, i, &held, (&own, &validation), device)?
            }
        };
        nets.push(net);
    }
    let ensemble = ReasonerEnsemble::from_members(nets)?;
    let validated = ensemble_score(&ensemble, &validation, Phrasing::Seen)?;
    let threshold = choose_threshold(&validated, MAX_ANSWERABLE_REFUSED);
    let report = GroundingReport {
        validation: summarise(&validated, threshold),
        test_seen: summarise(
            &ensemble_score(&ensemble, &test, Phrasing::Seen)?,
            threshold,
        ),
        test_unseen: summarise(
            &ensemble_score(&ensemble, &test, Phrasing::Unseen)?,
            threshold,
        ),
    };
    std::fs::write(
        dir.join("summary.json"),
        serde_json::to_vec_pretty(&report)?,
    )?;
    print_report(&report);
    Ok(report)
}

/// The training set's instructions rephrased as `run` asks (once per set: seeded by the run).
fn rephrase(run: &GroundingRun, mut set: GroundingSet, text: &TextEncoder) -> Result<GroundingSet> {
    if run.rephrase {
        let how = Rephrasing {
            modifiers: run.modifiers,
            synonyms: run.synonyms,
        };
        let n = set.rephrase_with(text, run.schedule.seed, |i, rng| how.apply(i, rng))?;
        println!(
            "rephrased {n} of {} training instructions",
            set.samples.len()
        );
    }
    Ok(set)
}

/// The training categories member `i` never reads the names of.
fn member_held(run: &GroundingRun, i: usize) -> Result<Vec<Category>> {
    held_categories(i, run.members, run.novel_words, run.schedule.seed).map_err(anyhow::Error::msg)
}

/// Member `i`'s weights in the run folder `out`: `out/grounding/reasoner{,_<i>}.safetensors`.
pub fn reasoner_weights(out: &Path, i: usize) -> PathBuf {
    out.join("grounding")
        .join(format!("{}.safetensors", member_path("reasoner", i)))
}

/// Trains (or resumes) member `i` of the ensemble with seed `seed + i` on the training set:
/// `OUT/grounding/{reasoner, reasoner_<i>}.{safetensors, json}` and `metrics{, _<i>}.jsonl`, its
/// own "not found" threshold (chosen on validation) in its json.
fn train_member(
    run: &GroundingRun,
    i: usize,
    held: &[Category],
    (train_set, validation): (&GroundingSet, &GroundingSet),
    device: &candle_core::Device,
) -> Result<ObjectReasoner> {
    let dir = run.out.join("grounding");
    let schedule = Schedule {
        seed: run.schedule.seed + i as u64,
        ..run.schedule
    };
    let (mut map, net) = init_reasoner(&run.model, schedule.seed, device)?;
    let weights = reasoner_weights(&run.out, i);
    let metrics = dir.join(format!("{}.jsonl", member_path("metrics", i)));
    let info = weights.with_extension("json");
    let file = |epochs_done: usize, threshold: f64| ReasonerFile {
        model: run.model.clone(),
        threshold,
        schedule,
        epochs_done,
        rephrased: run.rephrase,
        modifiers: run.rephrase && run.modifiers,
        synonyms: run.rephrase && run.synonyms,
        size_jitter: run.size_jitter,
        extra_data: run.extra_data.clone(),
        held_categories: held.to_vec(),
        absent_unknown_names: run.absent_unknown_names,
    };
    let mut start = 0;
    if run.resume && weights.is_file() && info.is_file() {
        let f: ReasonerFile = serde_json::from_slice(&std::fs::read(&info)?)?;
        // Everything that shaped the member's training but the epochs (which --resume may extend).
        let how = |f: &ReasonerFile| {
            let data = (f.rephrased, f.modifiers, f.synonyms, f.size_jitter);
            let names = f.held_categories.clone();
            (
                f.model.clone(),
                f.schedule.seed,
                f.extra_data.clone(),
                data,
                names,
            )
        };
        if how(&f) != how(&file(0, 0.0)) {
            anyhow::bail!(
                "{} was trained another way ({:?}, seed {}, extra training roots {:?}, \
                 rephrased / modifiers / synonyms / size jitter {:?}, names held out {:?}): remove it \
                 or train into another --out",
                info.display(),
                f.model,
                f.schedule.seed,
                f.extra_data,
                how(&f).3,
                f.held_categories
            );
        }
        map.load(&weights)
            .with_context(|| format!("resuming from {}", weights.display()))?;
        start = f.epochs_done;
    } else {
        std::fs::write(&metrics, b"")?;
    }
    let label = if run.members > 1 {
        format!("epochs (reasoner {} of {})", i + 1, run.members)
    } else {
        "epochs (reasoner)".to_owned()
    };
    let bar = super::stage2::bar(schedule.epochs, &label);
    bar.set_position(start as u64);
    train(
        &net,
        &map,
        train_set,
        (schedule, start),
        run.size_jitter,
        |log, map| {
            let v = summarise(&score(&net, validation, Phrasing::Seen)?, 1.0);
            let line = serde_json::json!({
                "epoch": log.epoch, "lr": log.lr, "loss": log.loss, "seconds": log.seconds,
                "validation_grounded": v.grounded_ignoring_none, "validation_by_kind": v.by_kind,
            });
            let write = || -> Result<()> {
                use std::io::Write;
                let mut f = std::fs::OpenOptions::new()
                    .append(true)
                    .create(true)
                    .open(&metrics)?;
                writeln!(f, "{line}")?;
                super::stage2::write_atomic_safetensors(map, &weights)?;
                std::fs::write(&info, serde_json::to_vec_pretty(&file(log.epoch + 1, 1.0))?)?;
                Ok(())
            };
            write().map_err(|e| mmgrasp_semantic::Error::Dataset(format!("{e:#}")))?;
            bar.set_message(format!(
                "loss {:.3}, validation {:.1} %",
                log.loss,
                100.0 * v.grounded_ignoring_none
            ));
            bar.inc(1);
            Ok(())
        },
    )?;
    bar.finish_and_clear();
    let own = choose_threshold(
        &score(&net, validation, Phrasing::Seen)?,
        MAX_ANSWERABLE_REFUSED,
    );
    std::fs::write(
        &info,
        serde_json::to_vec_pretty(&file(schedule.epochs, own))?,
    )?;
    Ok(net)
}

/// The reasoner's figures on the validation and test scenes.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GroundingReport {
    pub validation: Summary,
    pub test_seen: Summary,
    pub test_unseen: Summary,
}

fn print_report(r: &GroundingReport) {
    println!(
        "object reasoner, \"not found\" when p(none) >= {:.6} (chosen on validation: at most {:.0} % of the answerable ones a box shows refused)",
        r.validation.threshold,
        100.0 * MAX_ANSWERABLE_REFUSED
    );
    println!("| set | answerable | reachable | grounded | ignoring none | absent refused | answerable refused | reachable refused |");
    println!("|---|---|---|---|---|---|---|---|");
    for (name, s) in [
        ("validation", &r.validation),
        ("test, seen phrasings", &r.test_seen),
        ("test, held-out phrasings", &r.test_unseen),
    ] {
        println!(
            "| {name} | {} | {:.1} % | {:.1} % | {:.1} % | {:.1} % of {} | {:.1} % | {:.1} % |",
            s.answerable,
            100.0 * s.reachable as f64 / s.answerable.max(1) as f64,
            100.0 * s.grounded,
            100.0 * s.grounded_ignoring_none,
            100.0 * s.absent_refused,
            s.absent,
            100.0 * s.answerable_refused,
            100.0 * s.reachable_refused
        );
    }
    for (name, s) in [("seen", &r.test_seen), ("held out", &r.test_unseen)] {
        let kinds: Vec<String> = s
            .by_kind
            .iter()
            .map(|(k, (n, g))| format!("{k} {:.1} % of {n}", 100.0 * g))
            .collect();
        println!("test by kind ({name}): {}", kinds.join(", "));
    }
}
