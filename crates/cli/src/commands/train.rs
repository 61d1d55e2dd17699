//! `mmgrasp train`: Stage 1 (the geometric branch) or Stage 2 (the semantic branch and policy).

use std::path::PathBuf;

use crate::app::scene_list::parse_scene_list;
use anyhow::{bail, Context, Result};
use clap::Args;

/// The arguments of `mmgrasp train`.
#[derive(Args)]
pub struct TrainArgs {
    /// Training configuration (JSON, see `mmgrasp train --print-default`).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Print the default configuration (with --paper: the paper-sized one) and exit.
    #[arg(long)]
    print_default: bool,
    /// Without --config: the seed paper's sizes (20,000 points; for a GPU, build with
    /// `--features cuda`).
    #[arg(long)]
    paper: bool,
    /// Remove or change one part (the paper's ablations): no-shared-attention, no-scene-aware,
    /// no-manifold, lambda=HYP,SPH.
    #[arg(long)]
    ablation: Option<mmgrasp::net::train::Ablation>,
    /// Override the dataset root.
    #[arg(long)]
    data: Option<PathBuf>,
    /// Override the training scenes, e.g. 0-49.
    #[arg(long)]
    scenes: Option<String>,
    /// Override the epochs.
    #[arg(long)]
    epochs: Option<usize>,
    /// Override the seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Output folder (checkpoints, metrics, config).
    #[arg(long, default_value = "runs/default")]
    out: PathBuf,
    /// Continue from the checkpoint in --out, exactly where it stopped.
    #[arg(long)]
    resume: bool,
    /// Stage 1: write a checkpoint and stop after this many minutes (resume later with --resume).
    #[arg(long)]
    max_minutes: Option<f64>,
    /// Stage 1: override the supervision (quality: the first design; graspness: GSNet's).
    #[arg(long)]
    supervision: Option<mmgrasp::net::loss::Supervision>,
    /// Stage 1: validate every this many steps (0: only at epoch ends).
    #[arg(long)]
    validate_every: Option<usize>,
    /// Validation scenes (default 95-99; never trained on), e.g. 7 or 90-94: Stage 1's, and Stage 2's
    /// object reasoner's (its "not found" threshold is chosen on them).
    #[arg(long, conflicts_with = "no_validation")]
    validation_scenes: Option<String>,
    /// Stage 1: no validation during training.
    #[arg(long)]
    no_validation: bool,
    /// Stage 1: decay of the parameter average that is validated and kept as best.safetensors
    /// (default 0.999; 0: validate the raw parameters). May change on --resume.
    #[arg(long)]
    average_decay: Option<f64>,
    /// 1: the geometric branch; 2: the semantic branch and policy on top of the built-in
    /// geometric branch (needs `bash scripts/setup.sh`; --scenes are its training scenes,
    /// default 0-99; it tests on 100-189): first the object reasoner on every frame of the
    /// training scenes (OUT/grounding), then the policy with it frozen.
    #[arg(long, default_value_t = 1)]
    stage: u8,
    /// Stage 2: the held-out scenes it reports grounding on.
    #[arg(long, default_value = "100-189")]
    test_scenes: String,
    /// Stage 2: the image size the encoder sees, WIDTHxHEIGHT (multiples of 32).
    #[arg(long, default_value = "384x224")]
    image_size: String,
    /// Stage 2: without the grounding head (the policy of eq. 8 alone), an ablation.
    #[arg(long)]
    no_grounding_head: bool,
    /// Stage 2: the geometric branch (a Stage-1 output folder) whose candidates the policy
    /// learns to choose from (default: the built-in one); use the pair together afterwards.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Stage 2: train and report only the object reasoner (which box an instruction means, or
    /// "not found"), on every frame of the training scenes.
    #[arg(long)]
    reasoner_only: bool,
    /// Stage 2: the first design's grounding head (bilinear over the boxes) instead of the object
    /// reasoner, an ablation.
    #[arg(long)]
    no_reasoner: bool,
    /// Stage 2: epochs of the object reasoner.
    #[arg(long, default_value_t = 12)]
    reasoner_epochs: usize,
    /// Stage 2: split touching objects into boxes where neighbouring pixel colours differ by more
    /// than this RGB distance (0-1.73; 0.2 measured best, docs/semantic-branch.md); the trained
    /// pair keeps the setting. Default: boxes by distance alone.
    #[arg(long)]
    colour_split: Option<f64>,
    /// Stage 2: also learn eq. 8's policy from the simulator's expert demonstrations in this
    /// folder (`mmgrasp sim --policy oracle --demonstrations DIR`; repeatable).
    #[arg(long)]
    demonstrations: Vec<PathBuf>,
    /// Stage 2: train the object reasoner on the instruction templates' own verbs alone, without
    /// drawing each training instruction's verb from a wider set (an ablation).
    #[arg(long)]
    no_rephrase: bool,
    /// Stage 2: put a word before the target's label in half the training names and relations
    /// ("grab the old mug"). Off: no gain overall with one seed (docs/semantic-branch.md).
    #[arg(long)]
    modifiers: bool,
    /// Stage 2: swap the labels in some training names and relations (each with probability 0.3)
    /// for training-only synonyms ("grab the parcel" for a box), none of them a held-out word.
    #[arg(long)]
    synonyms: bool,
    /// Stage 2: hold the names of N training categories out of each object reasoner (different
    /// ones per member) and name their objects by nouns of no category instead, drawn afresh each
    /// time ("grasp the penguin"), so that a reasoner learns that a word it does not know means an
    /// object it cannot name (or none). 0: off, as shipped: the members learned the held
    /// categories' look instead, and lost grounding in the benchmark and the simulation
    /// (docs/semantic-branch.md).
    #[arg(long, default_value_t = 0)]
    novel_words: usize,
    /// Stage 2: the object reasoner with relation-aware attention between objects (each pair's
    /// offset as a logit bias and a value; 3-4x the training time). Off: no gain beyond the
    /// spread between seeds yet (docs/semantic-branch.md).
    #[arg(long)]
    relations: bool,
    /// Stage 2: the object reasoner with the instruction's sentence embedding as one more token.
    /// Off: no gain over two seeds (docs/semantic-branch.md).
    #[arg(long)]
    sentence_token: bool,
    /// Stage 2: train this many object reasoners alike, from seeds SEED, SEED+1, ..., and average
    /// their box probabilities (the training seed alone moves one reasoner's grounding by 5 points;
    /// docs/semantic-branch.md).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=16))]
    reasoners: u16,
    /// Stage 2: resize each training object's descriptor by a random factor of up to
    /// exp(±LOG) (e.g. 0.3: × 0.74-1.35), so names are not learned as the training instances'
    /// exact sizes. Default 0 (none): over three seeds 0.3 gained nothing (docs/semantic-branch.md).
    #[arg(long, default_value_t = 0.0)]
    size_jitter: f64,
    /// Stage 2: another dataset root whose training scenes join the object reasoner's training
    /// set (repeatable), e.g. one made with `mmgrasp data generate --seed 1 --seen-per-category 12
    /// --label-points 4 --scenes 0-94`: other objects of the training categories. Validation and
    /// test stay on --data.
    #[arg(long)]
    grounding_data: Vec<PathBuf>,
    /// Stage 2: the object reasoner's training sets also hold absent-object instructions that name
    /// the Unknown split's categories ("give me the drill" where none is), so that a member that
    /// reads their names (with a --grounding-data root of `data generate
    /// --seen-unknown-per-category`) learns that they can mean nothing. Off: one member so trained
    /// (2026-12-24) refused 77 % of absent Unknown names against 9 %, but answerable instructions
    /// more often too, so that at 5 % of them refused it refused fewer absent ones (61 against
    /// 74 %; docs/semantic-branch.md).
    #[arg(long)]
    absent_unknown_names: bool,
    /// Stage 1: another dataset root whose scenes join the training frames, ROOT or ROOT:SCENES
    /// (default scenes 0-99; repeatable), e.g. one made with `mmgrasp data generate --seed 2
    /// --seen-per-category 4 --training-meshes DIR --scenes 0-99`. Validation stays on --data.
    #[arg(long)]
    extra_data: Vec<String>,
    /// Stage 1: start a fresh run from these parameters (e.g. models/default/model.safetensors)
    /// instead of the seed's initialisation, with a fresh optimiser.
    #[arg(long)]
    init: Option<PathBuf>,
}

impl TrainArgs {
    /// Whether this trains Stage 2 (its learners train side by side, one thread each).
    pub fn is_stage2(&self) -> bool {
        self.stage == 2
    }
}

/// Runs `mmgrasp train`.
pub fn run(args: TrainArgs) -> Result<()> {
    let TrainArgs {
        config,
        print_default,
        paper,
        ablation,
        data,
        scenes,
        epochs,
        seed,
        out,
        resume,
        max_minutes,
        supervision,
        validate_every,
        validation_scenes,
        no_validation,
        average_decay,
        stage,
        test_scenes,
        image_size,
        no_grounding_head,
        model,
        reasoner_only,
        no_reasoner,
        reasoner_epochs,
        colour_split,
        demonstrations,
        no_rephrase,
        modifiers,
        synonyms,
        novel_words,
        relations,
        sentence_token,
        reasoners,
        size_jitter,
        grounding_data,
        absent_unknown_names,
        extra_data,
        init,
    } = args;
    if stage == 2 {
        if !extra_data.is_empty() || init.is_some() {
            bail!("--extra-data and --init are Stage 1's (the geometric branch); Stage 2 reads more scenes with --grounding-data and its geometric branch with --model");
        }
        if !(size_jitter.is_finite() && (0.0..=1.0).contains(&size_jitter)) {
            bail!("--size-jitter is a log factor in [0, 1] (0.3: sizes x 0.74-1.35), not {size_jitter}");
        }
        if let Some(root) = grounding_data
            .iter()
            .find(|r| !r.join("library.json").is_file())
        {
            bail!(
                "--grounding-data {}: not a generated dataset root (no library.json; make one with `mmgrasp data generate`)",
                root.display()
            );
        }
        let scenes = match scenes {
            Some(s) => parse_scene_list(&s).map_err(anyhow::Error::msg)?,
            None => (0..100).collect(),
        };
        let validation: Vec<u32> = match &validation_scenes {
            Some(v) => parse_scene_list(v).map_err(anyhow::Error::msg)?,
            None => mmgrasp::net::train::VALIDATION_SCENES.collect(),
        };
        let data = data.unwrap_or_else(|| PathBuf::from("bench"));
        let test = parse_scene_list(&test_scenes).map_err(anyhow::Error::msg)?;
        let reasoner = crate::app::grounding::GroundingRun {
            data: data.clone(),
            out: out.clone(),
            train_scenes: scenes
                .iter()
                .copied()
                .filter(|s| !validation.contains(s))
                .collect(),
            validation_scenes: validation.clone(),
            test_scenes: test.clone(),
            test_stride: 2,
            schedule: mmgrasp_semantic::stage2::Schedule {
                epochs: reasoner_epochs,
                lr: 1e-3,
                decay_every: reasoner_epochs.div_ceil(3) * 2,
                batch: 16,
                seed: seed.unwrap_or(0),
            },
            model: mmgrasp_semantic::reasoner::ReasonerConfig {
                colour_split,
                relations,
                sentence: sentence_token,
                ..Default::default()
            },
            resume,
            rephrase: !no_rephrase,
            modifiers,
            synonyms,
            members: usize::from(reasoners),
            size_jitter,
            extra_data: grounding_data,
            novel_words,
            absent_unknown_names,
        };
        if reasoner_only {
            crate::app::grounding::run_grounding(&reasoner)?;
            return Ok(());
        }
        return crate::app::stage2::run_stage2(&crate::app::stage2::Stage2Run {
            data,
            out,
            train_scenes: scenes,
            test_scenes: test,
            train_stride: 4,
            test_stride: 8,
            epochs: epochs.unwrap_or(12),
            seed: seed.unwrap_or(0),
            image_size: parse_image_size(&image_size)?,
            resume,
            grounding_head: !no_grounding_head,
            geometric: model,
            reasoner: (!no_grounding_head && !no_reasoner).then_some(reasoner),
            demonstrations,
            validation_scenes: validation,
        });
    }
    if stage != 1 {
        bail!("--stage is 1 or 2, not {stage}");
    }
    if !demonstrations.is_empty() {
        bail!("--demonstrations trains Stage 2's policy: use it with --stage 2");
    }
    if model.is_some() {
        bail!("--model is for --stage 2 (the geometric branch its policy chooses from); Stage 1 starts afresh or continues with --resume");
    }
    let overrides = TrainOverrides {
        ablation,
        data,
        scenes: scenes
            .map(|s| parse_scene_list(&s).map_err(anyhow::Error::msg))
            .transpose()?,
        epochs,
        seed,
        supervision,
        validate_every,
        validation_scenes: validation_scenes
            .map(|s| parse_scene_list(&s).map_err(anyhow::Error::msg))
            .transpose()?,
        no_validation,
        average_decay,
        extra_data: extra_data
            .iter()
            .map(|s| parse_extra_data(s))
            .collect::<Result<_>>()?,
        init,
    };
    run_train(
        config,
        print_default,
        paper,
        &overrides,
        &out,
        resume,
        max_minutes,
    )
}

/// Command-line changes to a training configuration.
struct TrainOverrides {
    ablation: Option<mmgrasp::net::train::Ablation>,
    data: Option<PathBuf>,
    scenes: Option<Vec<u32>>,
    epochs: Option<usize>,
    seed: Option<u64>,
    supervision: Option<mmgrasp::net::loss::Supervision>,
    validate_every: Option<usize>,
    validation_scenes: Option<Vec<u32>>,
    no_validation: bool,
    average_decay: Option<f64>,
    extra_data: Vec<mmgrasp::net::train::ExtraData>,
    init: Option<PathBuf>,
}

/// `ROOT` or `ROOT:SCENES` (default scenes [`EXTRA_DATA_SCENES`]).
fn parse_extra_data(s: &str) -> Result<mmgrasp::net::train::ExtraData> {
    let (root, scenes) = match s.rsplit_once(':') {
        Some((root, scenes)) if !root.is_empty() => (
            root,
            parse_scene_list(scenes)
                .map_err(|e| anyhow::anyhow!("--extra-data {s:?}: {e} (ROOT or ROOT:SCENES)"))?,
        ),
        _ => (s, EXTRA_DATA_SCENES.collect()),
    };
    let root = PathBuf::from(root);
    if !root.join("library.json").exists() {
        bail!(
            "--extra-data {}: not a generated dataset root (no library.json; make one with `mmgrasp data generate`)",
            root.display()
        );
    }
    Ok(mmgrasp::net::train::ExtraData { root, scenes })
}

/// The scenes of an `--extra-data` root when none are given: a generated root's training range.
const EXTRA_DATA_SCENES: std::ops::Range<u32> = 0..100;

impl TrainOverrides {
    fn apply(&self, cfg: &mut mmgrasp::net::train::TrainConfig) {
        if let Some(a) = self.ablation {
            a.apply(cfg);
        }
        if let Some(d) = &self.data {
            cfg.data = d.clone();
        }
        if let Some(s) = &self.scenes {
            cfg.scenes = s.clone();
        }
        if let Some(e) = self.epochs {
            cfg.epochs = e;
        }
        if let Some(s) = self.seed {
            cfg.seed = s;
        }
        if let Some(s) = self.supervision {
            cfg.supervision = s;
        }
        if self.no_validation {
            cfg.validation = None;
        }
        if let Some(d) = self.average_decay {
            cfg.average_decay = (d > 0.0).then_some(d);
        }
        if !self.extra_data.is_empty() {
            cfg.extra_data = self.extra_data.clone();
        }
        if let Some(p) = &self.init {
            cfg.init = Some(p.clone());
        }
        if let (Some(s), Some(v)) = (&self.validation_scenes, cfg.validation.as_mut()) {
            v.scenes = s.clone();
        }
        if let (Some(n), Some(v)) = (self.validate_every, cfg.validation.as_mut()) {
            v.every = n;
        }
        // Validation scenes are never trained on.
        if let Some(v) = cfg.validation.as_mut() {
            let held_out = &v.scenes;
            cfg.scenes.retain(|s| !held_out.contains(s));
        }
    }
}

/// `WIDTHxHEIGHT`, both positive multiples of 32.
fn parse_image_size(s: &str) -> Result<(usize, usize)> {
    let parsed = s.split_once('x').and_then(|(w, h)| {
        Some((
            w.trim().parse::<usize>().ok()?,
            h.trim().parse::<usize>().ok()?,
        ))
    });
    match parsed {
        Some((w, h)) if w >= 32 && h >= 32 && w % 32 == 0 && h % 32 == 0 => Ok((w, h)),
        _ => bail!("--image-size {s:?}: expected WIDTHxHEIGHT, multiples of 32 (e.g. 768x448)"),
    }
}

fn run_train(
    config: Option<PathBuf>,
    print_default: bool,
    paper: bool,
    overrides: &TrainOverrides,
    out: &std::path::Path,
    resume: bool,
    max_minutes: Option<f64>,
) -> Result<()> {
    use mmgrasp::net::train::{train, TrainConfig};
    let default = if paper {
        TrainConfig::paper(PathBuf::from("bench"))
    } else {
        TrainConfig::default_cpu(PathBuf::from("bench"))
    };
    if print_default {
        let mut cfg = default;
        overrides.apply(&mut cfg);
        println!("{}", serde_json::to_string_pretty(&cfg)?);
        return Ok(());
    }
    // Resuming without --config continues the run's own configuration (not today's default).
    let config = config.or_else(|| {
        let own = out.join("config.json");
        (resume && own.exists()).then_some(own)
    });
    let mut cfg: TrainConfig = match config {
        Some(p) => serde_json::from_slice(
            &std::fs::read(&p).with_context(|| format!("reading {}", p.display()))?,
        )
        .with_context(|| format!("{}: not a training configuration", p.display()))?,
        None => default,
    };
    overrides.apply(&mut cfg);
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "epoch {msg} [{bar:40}] {pos}/{len} frames (eta {eta})",
        )?
        .progress_chars("=> "),
    );
    let started = std::time::Instant::now();
    let deadline = max_minutes.map(|m| started + std::time::Duration::from_secs_f64(m * 60.0));
    let last_drawn = std::cell::Cell::new(None::<f64>);
    let on_step = |p: &mmgrasp::net::train::Progress| {
        bar.set_length(p.steps as u64);
        bar.set_message(format!(
            "{}{}",
            p.epoch,
            p.validation_ap
                .map_or(String::new(), |ap| format!(" (validation AP {ap:.2})"))
        ));
        bar.set_position(p.step as u64);
        // Without a terminal the bar is hidden: a line every tenth of an epoch instead.
        if bar.is_hidden() && (p.step * 10 / p.steps.max(1) != (p.step - 1) * 10 / p.steps.max(1)) {
            eprintln!(
                "epoch {}: {}/{} frames, {:.0} s in this run{}",
                p.epoch,
                p.step,
                p.steps,
                p.seconds,
                p.validation_ap
                    .map_or(String::new(), |ap| format!(", validation AP {ap:.2}"))
            );
        }
        // Redraw the learning curves after each validation, so a long run can be watched.
        if p.validation_ap != last_drawn.get() {
            last_drawn.set(p.validation_ap);
            if let Err(e) = crate::app::plot::draw_learning_curves(out) {
                tracing::warn!("learning curves: {e:#}");
            }
        }
    };
    let should_stop = || deadline.is_some_and(|d| std::time::Instant::now() >= d);
    let report = train(
        &cfg,
        out,
        resume,
        &mmgrasp::net::train::TrainHooks {
            on_step: &on_step,
            should_stop: &should_stop,
        },
    )?;
    bar.finish_and_clear();
    for l in &report.validations {
        println!(
            "validation  epoch {:3} step {:4}  AP {:.2} / AP0.8 {:.2} / AP0.4 {:.2}  width error {:.1} mm ({} matched){}  ({:.0} s)",
            l.epoch,
            l.step,
            l.scores.ap.ap,
            l.scores.ap.ap_08,
            l.scores.ap.ap_04,
            l.scores.width.width_error_median_m * 1e3,
            l.scores.width.width_matched,
            if l.best { "  best" } else { "" },
            l.seconds
        );
    }
    for l in &report.epochs {
        println!(
            "epoch {:3}  lr {:.0e}  loss {:.4}  ({:.0} s)",
            l.epoch, l.lr, l.loss.total, l.seconds
        );
    }
    if report.finished {
        println!(
            "model written to {}",
            out.join("model.safetensors").display()
        );
    } else {
        println!(
            "stopped after {:.1} min; checkpoint in {} (continue with --resume)",
            started.elapsed().as_secs_f64() / 60.0,
            out.join("checkpoint").display()
        );
    }
    if let Some(png) = crate::app::plot::draw_learning_curves(out)? {
        println!("learning curves drawn to {}", png.display());
    }
    Ok(())
}
