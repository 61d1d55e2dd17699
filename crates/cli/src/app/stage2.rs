//! `mmgrasp train --stage 2`: builds the frozen features of the training and test scenes (the
//! built-in geometric branch's K candidates, EfficientNet-Lite0 image tokens, boxes from the cloud,
//! MiniLM token features of generated instructions), trains the semantic branch and the policy
//! (eq. 8), and reports grounding accuracy on held-out scenes for seen and unseen phrasings, beside
//! the text-blind variant and the instruction-blind geometric choice.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use mmgrasp_data::Camera;
use mmgrasp_semantic::assets::ModelHome;
use mmgrasp_semantic::cascade::MatcherConfig;
use mmgrasp_semantic::image_encoder::ImageEncoder;
use mmgrasp_semantic::samples::{build, Encoders, SampleSpec, Stage2Data};
use mmgrasp_semantic::stage2::{
    evaluate, init, init_matcher, train, train_matcher, Chooser, Grounding, Stage2Config,
};
use mmgrasp_semantic::text::TextEncoder;
use mmgrasp_synth::instructions::Phrasing;

use mmgrasp::model::TrainedModel;

/// Settings of one Stage-2 run.
#[derive(Debug, Clone)]
pub struct Stage2Run {
    pub data: PathBuf,
    pub out: PathBuf,
    pub train_scenes: Vec<u32>,
    pub test_scenes: Vec<u32>,
    /// Every n-th frame of a training / test scene.
    pub train_stride: usize,
    pub test_stride: usize,
    pub epochs: usize,
    pub seed: u64,
    /// Image size the encoder sees (width, height).
    pub image_size: (usize, usize),
    /// Continue each learner from its checkpoint in `out` (the epochs `metrics.jsonl` records).
    pub resume: bool,
    /// Train the semantic branch with its grounding head (off: the ablation).
    pub grounding_head: bool,
    /// The geometric branch whose candidates the policy learns to choose from (a Stage-1 output
    /// folder; `None`: the built-in one). A policy belongs to the geometric branch it was trained on.
    pub geometric: Option<PathBuf>,
    /// The object reasoner as the grounding head, trained first on every training frame (its
    /// files in `out/grounding/`) and frozen while the policy learns; None: the bilinear head.
    pub reasoner: Option<super::grounding::GroundingRun>,
    /// Folders of the simulator's expert demonstrations added to the training samples.
    pub demonstrations: Vec<PathBuf>,
    /// Training scenes whose frames the policy does not train on: its grounding on them after
    /// each epoch chooses the epoch kept (the reasoner's validation scenes).
    pub validation_scenes: Vec<u32>,
}

/// Where a learner starts: epoch 0, or with `resume` after the epochs `metrics` records for it,
/// its last checkpoint `out/<variant>.last.safetensors` loaded into `map`; and the best validation
/// grounding recorded so far.
fn resume_point(
    run: &Stage2Run,
    metrics: &Path,
    variant: &str,
    map: &mut candle_nn::VarMap,
) -> Result<(usize, Option<f64>)> {
    let checkpoint = last_checkpoint(&run.out, variant);
    if !run.resume || !checkpoint.is_file() {
        return Ok((0, None));
    }
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(metrics)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v["variant"] == variant)
        .collect();
    let best = lines
        .iter()
        .filter_map(|v| v["validation"].as_f64())
        .reduce(f64::max);
    map.load(&checkpoint)
        .with_context(|| format!("resuming from {}", checkpoint.display()))?;
    Ok((lines.len(), best))
}

/// A learner's last weights, for `--resume` (its best are `out/<variant>.safetensors`).
fn last_checkpoint(out: &Path, variant: &str) -> PathBuf {
    out.join(format!("{variant}.last.safetensors"))
}

pub(crate) fn bar(len: usize, what: &str) -> indicatif::ProgressBar {
    let b = indicatif::ProgressBar::new(len as u64);
    b.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{{elapsed_precise}} [{{bar:40}}] {{pos}}/{{len}} {what} (eta {{eta}})"
        ))
        .expect("static template")
        .progress_chars("=> "),
    );
    b
}

fn samples(
    run: &Stage2Run,
    enc: &Encoders,
    scenes: &[u32],
    stride: usize,
    phrasings: &[Phrasing],
    cascade: bool,
    what: &str,
) -> Result<Stage2Data> {
    let spec = SampleSpec {
        root: &run.data,
        camera: Camera::Realsense,
        scenes,
        frame_stride: stride,
        candidates: mmgrasp_semantic::branch::DEFAULT_CANDIDATES,
        points: 4096,
        phrasings,
        seed: run.seed,
        image_size: run.image_size,
        label_quality: true,
        cascade,
        colour_split: run.reasoner.as_ref().and_then(|r| r.model.colour_split),
    };
    let b = bar(0, what);
    let d = build(&spec, enc, |done, total| {
        b.set_length(total as u64);
        b.set_position(done as u64);
    })?;
    b.finish_and_clear();
    Ok(d)
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_extension("partial");
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))
}

/// Saves `map` to `path` through a temporary file, so a stop mid-write keeps the previous file.
pub(crate) fn write_atomic_safetensors(map: &candle_nn::VarMap, path: &Path) -> Result<()> {
    let tmp = path.with_extension("partial.safetensors");
    map.save(&tmp)?;
    std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))
}

/// Appends the epoch's log line (with its variant and validation grounding) to `metrics`,
/// checkpoints the variant's weights atomically as `out/<variant>.last.safetensors`, and as
/// `out/<variant>.safetensors` when validation improved on `best` (every epoch without validation).
fn record_epoch(
    out: &Path,
    metrics: &Path,
    variant: &str,
    (log, validation): (&mmgrasp_semantic::stage2::EpochLog, Option<f64>),
    map: &candle_nn::VarMap,
    best: &mut Option<f64>,
) -> Result<()> {
    use std::io::Write;
    let mut line = serde_json::to_value(log)?;
    line["variant"] = variant.into();
    if let Some(v) = validation {
        line["validation"] = v.into();
    }
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(metrics)
        .with_context(|| format!("opening {}", metrics.display()))?;
    writeln!(f, "{line}").with_context(|| format!("writing {}", metrics.display()))?;
    write_atomic_safetensors(map, &last_checkpoint(out, variant))?;
    if validation.is_none() || validation > *best {
        *best = validation;
        write_atomic_safetensors(map, &out.join(format!("{variant}.safetensors")))?;
    }
    Ok(())
}

/// Each epoch's record: its line in metrics.jsonl, the last and the best checkpoints
/// ([`record_epoch`]); `validate` gives the learner's grounding on the validation frames (None
/// without any), which decides the best.
fn epoch_recorder<'a>(
    (out, metrics): (&'a Path, &'a Path),
    name: &'static str,
    bar: indicatif::ProgressBar,
    mut best: Option<f64>,
    validate: &'a dyn Fn() -> mmgrasp_semantic::Result<Option<f64>>,
) -> impl FnMut(
    &mmgrasp_semantic::stage2::EpochLog,
    &candle_nn::VarMap,
) -> mmgrasp_semantic::Result<()>
       + 'a {
    move |log, map| {
        let v = validate()?;
        record_epoch(out, metrics, name, (log, v), map, &mut best)
            .map_err(|e| mmgrasp_semantic::Error::Dataset(format!("{e:#}")))?;
        bar.set_message(match v {
            Some(v) => format!("loss {:.3}, validation {:.1} %", log.loss, 100.0 * v),
            None => format!("loss {:.3}", log.loss),
        });
        bar.inc(1);
        Ok(())
    }
}

/// A learner thread's result, a panic turned into an error.
fn joined<T>(r: std::thread::Result<Result<T>>) -> Result<T> {
    r.map_err(|_| anyhow::anyhow!("a Stage-2 learner panicked"))?
}

fn row(name: &str, seen: &Grounding, unseen: &Grounding) -> String {
    let pct = |v: Option<f64>| v.map_or("     -".into(), |v| format!("{:>6.1}", 100.0 * v));
    format!(
        "{name:<26} {:>6.1} % {} %   {:>6.1} % {} %",
        100.0 * seen.accuracy,
        pct(seen.success),
        100.0 * unseen.accuracy,
        pct(unseen.success)
    )
}

/// Runs Stage 2 and writes `out/{config.json, model.safetensors, text_blind.safetensors,
/// cascade.safetensors, metrics.jsonl, grounding.json}` (each learner's best epoch by validation;
/// its last in `<variant>.last.safetensors`, for `--resume`) and the frozen features
/// (`{train,test}_features.*`, reused when present: delete them after changing the data or the
/// geometric branch).
pub fn run_stage2(run: &Stage2Run) -> Result<()> {
    std::fs::create_dir_all(&run.out).with_context(|| format!("creating {}", run.out.display()))?;
    // The geometric branch's device (its candidate features are part of the samples).
    let device = mmgrasp_net::train::compute_device();
    let geometric = TrainedModel::load(run.geometric.as_deref())?;
    let home = ModelHome::from_env();
    let text = TextEncoder::load(&home.text_model(), &device)?;
    let image = ImageEncoder::load(&home.image_model(), &device)?;
    let enc = Encoders {
        geometric: &geometric.net,
        text: &text,
        image: &image,
        device: &device,
        models: Default::default(),
        eval: Default::default(),
    };
    let t0 = std::time::Instant::now();
    // The frozen features are built once per output folder and reused by later runs in it.
    let cached = |stem: &str| -> Option<Stage2Data> {
        let p = run.out.join(stem);
        p.with_extension("json")
            .is_file()
            .then(|| Stage2Data::load(&p, &device).ok())
            .flatten()
    };
    let features = |stem: &str,
                    scenes: &[u32],
                    stride: usize,
                    phrasings: &[Phrasing],
                    cascade: bool,
                    what: &str|
     -> Result<Stage2Data> {
        if let Some(d) = cached(stem) {
            return Ok(d);
        }
        let d = samples(run, &enc, scenes, stride, phrasings, cascade, what)?;
        d.save(&run.out.join(stem))?;
        Ok(d)
    };
    let all_train = features(
        "train_features",
        &run.train_scenes,
        run.train_stride,
        &[Phrasing::Seen],
        false,
        "training frames",
    )?;
    let test_data = features(
        "test_features",
        &run.test_scenes,
        run.test_stride,
        &[Phrasing::Seen, Phrasing::Unseen],
        true,
        "test frames",
    )?;
    // Frames of the validation scenes choose the policy's epoch and are not trained on.
    let held_out = |scene: u32| run.validation_scenes.contains(&scene);
    let validation = all_train.on_scenes(held_out);
    let mut train_data = all_train.on_scenes(|scene| !held_out(scene));
    for dir in &run.demonstrations {
        let demos = mmgrasp_semantic::demonstrations::read(dir, &device)?;
        println!(
            "demonstrations: {} decisions ({} with an expert pick) from {}",
            demos.samples.len(),
            demos.samples.iter().filter(|s| s.expert.is_some()).count(),
            dir.display()
        );
        train_data.append(demos);
    }
    println!(
        "features: {} training frames ({} instructions, {} of them on validation scenes), {} test frames ({} instructions) in {:.0} s",
        train_data.frames.len(),
        train_data.samples.len() + validation.samples.len(),
        validation.samples.len(),
        test_data.frames.len(),
        test_data.samples.len(),
        t0.elapsed().as_secs_f64()
    );
    let mut cfg = Stage2Config::new(geometric.net.candidate_channels());
    cfg.epochs = run.epochs;
    cfg.seed = run.seed;
    cfg.model.grounding_head = run.grounding_head;
    if let Some(r) = &run.reasoner {
        let report = super::grounding::run_grounding_with(r, (&text, &image, &device))?;
        cfg.model.reasoner = Some(r.model.clone());
        cfg.model.reasoners = r.members;
        cfg.model.not_found_threshold = Some(report.validation.threshold);
    }
    std::fs::write(
        run.out.join("config.json"),
        serde_json::to_vec_pretty(&cfg)?,
    )?;
    let metrics = run.out.join("metrics.jsonl");
    if !run.resume || !metrics.is_file() {
        std::fs::write(&metrics, b"")?;
    }
    // The three learners train side by side (one thread each; the machine has few cores and each
    // learner's small ops use about one): the semantic branch, its text-blind copy and the cascaded
    // baseline's box matcher, with the same samples, optimiser and epochs.
    let bars = indicatif::MultiProgress::new();
    let progress = |name: &str| bars.add(bar(cfg.epochs, &format!("epochs ({name})")));
    let paths = (run.out.as_path(), metrics.as_path());
    let no_validation = || Ok(None);
    let branch = |blind: bool| -> Result<mmgrasp_semantic::branch::SemanticBranch> {
        let mut c = cfg.clone();
        c.model.text_blind = blind;
        if blind {
            // The text-blind copy keeps the first design's head (the reasoner reads the words).
            c.model.reasoner = None;
            c.model.not_found_threshold = None;
        }
        let name = if blind { "text_blind" } else { "model" };
        let (mut map, net) = init(&c.model, c.seed, &device)?;
        let (start, best) = resume_point(run, &metrics, name, &mut map)?;
        if start == 0 && c.model.reasoner.is_some() {
            for i in 0..c.model.reasoners {
                mmgrasp_semantic::stage2::load_prefixed(
                    &map,
                    &super::grounding::reasoner_weights(&run.out, i),
                    &mmgrasp_semantic::branch::reasoner_prefix(i),
                )?;
            }
        }
        let b = progress(name);
        b.set_position(start as u64);
        let validate = || -> mmgrasp_semantic::Result<Option<f64>> {
            if validation.samples.is_empty() {
                return Ok(None);
            }
            Ok(Some(
                evaluate(&Chooser::Policy(&net), &validation, Phrasing::Seen)?.accuracy,
            ))
        };
        train(
            &net,
            &map,
            &train_data,
            &c,
            start,
            epoch_recorder(paths, name, b, best, &validate),
        )?;
        // The best epoch's weights are the run's result.
        let kept = run.out.join(format!("{name}.safetensors"));
        map.load(&kept)
            .with_context(|| format!("loading {}", kept.display()))?;
        Ok(net)
    };
    let (net, blind, matcher) = std::thread::scope(|scope| {
        let net = scope.spawn(|| branch(false));
        let blind = scope.spawn(|| branch(true));
        let matcher = scope.spawn(|| -> Result<_> {
            let (mut map, m) = init_matcher(&MatcherConfig::default(), cfg.seed, &device)?;
            let (start, best) = resume_point(run, &metrics, "cascade", &mut map)?;
            let b = progress("cascade");
            b.set_position(start as u64);
            let record = epoch_recorder(paths, "cascade", b, best, &no_validation);
            train_matcher(&m, &map, &train_data, &cfg, start, record)?;
            Ok(m)
        });
        Ok::<_, anyhow::Error>((
            joined(net.join())?,
            joined(blind.join())?,
            joined(matcher.join())?,
        ))
    })?;
    let mut report = serde_json::Map::new();
    for (name, chooser) in [
        ("model", Chooser::Policy(&net)),
        ("box_first", Chooser::BoxFirst(&net)),
        ("text_blind", Chooser::Policy(&blind)),
        ("cascade", Chooser::Cascade(&matcher)),
        ("geometric_score", Chooser::GeometricScore),
    ] {
        let seen = evaluate(&chooser, &test_data, Phrasing::Seen)?;
        let unseen = evaluate(&chooser, &test_data, Phrasing::Unseen)?;
        report.insert(
            name.into(),
            serde_json::json!({"seen": seen, "unseen": unseen}),
        );
    }
    write_atomic(
        &run.out.join("grounding.json"),
        &serde_json::to_vec_pretty(&report)?,
    )?;
    let g = |v: &str, p: &str| -> Grounding {
        serde_json::from_value(report[v][p].clone()).expect("written above")
    };
    println!(
        "grounding on test scenes: {} seen-phrasing, {} unseen-phrasing instructions; {:.1} % / {:.1} % have a candidate on a correct target",
        g("model", "seen").samples,
        g("model", "unseen").samples,
        100.0 * g("model", "seen").reachable as f64 / g("model", "seen").samples.max(1) as f64,
        100.0 * g("model", "unseen").reachable as f64 / g("model", "unseen").samples.max(1) as f64,
    );
    println!(
        "{:<26} {:>8} {:>8}   {:>8} {:>8}",
        "chooser (grounded, success)", "seen", "", "unseen", ""
    );
    println!(
        "{}",
        row(
            "semantic branch (eq. 1-8)",
            &g("model", "seen"),
            &g("model", "unseen")
        )
    );
    println!(
        "{}",
        row(
            "  offered box first",
            &g("box_first", "seen"),
            &g("box_first", "unseen")
        )
    );
    println!(
        "{}",
        row(
            "text-blind",
            &g("text_blind", "seen"),
            &g("text_blind", "unseen")
        )
    );
    println!(
        "{}",
        row(
            "cascaded (object, then grasp)",
            &g("cascade", "seen"),
            &g("cascade", "unseen")
        )
    );
    println!(
        "{}",
        row(
            "geometric score only",
            &g("geometric_score", "seen"),
            &g("geometric_score", "unseen")
        )
    );
    println!(
        "{:<26} {:>6.1} %            {:>6.1} %",
        "random candidate",
        100.0 * g("model", "seen").random,
        100.0 * g("model", "unseen").random
    );
    println!("written to {}", run.out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_best_validated_epoch_is_kept_and_the_last_resumed() {
        let dir = tempfile::tempdir().unwrap();
        let metrics = dir.path().join("metrics.jsonl");
        std::fs::write(&metrics, b"").unwrap();
        let map = candle_nn::VarMap::new();
        let w = map
            .get(
                1,
                "w",
                candle_nn::Init::Const(0.0),
                candle_core::DType::F32,
                &candle_core::Device::Cpu,
            )
            .unwrap();
        let mut best = None;
        for (epoch, v) in [0.5, 0.7, 0.6].into_iter().enumerate() {
            map.data().lock().unwrap()["w"]
                .set(&candle_core::Tensor::new(&[epoch as f32], w.device()).unwrap())
                .unwrap();
            let log = mmgrasp_semantic::stage2::EpochLog {
                epoch,
                lr: 1e-3,
                loss: 1.0,
                seconds: 0.0,
            };
            record_epoch(
                dir.path(),
                &metrics,
                "model",
                (&log, Some(v)),
                &map,
                &mut best,
            )
            .unwrap();
        }
        let read = |name: &str| -> f32 {
            candle_core::safetensors::load(dir.path().join(name), &candle_core::Device::Cpu)
                .unwrap()["w"]
                .to_vec1::<f32>()
                .unwrap()[0]
        };
        assert_eq!(read("model.safetensors"), 1.0, "epoch 1 validated best");
        assert_eq!(read("model.last.safetensors"), 2.0);
        assert_eq!(best, Some(0.7));
        let lines = std::fs::read_to_string(&metrics).unwrap();
        assert_eq!(lines.lines().count(), 3);
        assert!(lines.contains("\"validation\":0.7"), "{lines}");
    }
}
