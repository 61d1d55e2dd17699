//! `mmgrasp sim`: the seed paper's Table III in the rapier simulation (crate `mmgrasp-sim`):
//! seeded trials with one of four policies, a summary table, per-trial JSON, pictures of chosen
//! trials, and the oracle's expert demonstrations for Stage 2.
//!
//! Policies: `mmgrasp` (the whole pipeline on the front camera's RGB-D frame, or on each camera's
//! with `--all-cameras`: geometric branch, K candidates, semantic branch's choice first,
//! [`crate::app::sim_mmgrasp`]); `classical` (the antipodal detector, the target
//! picked by instruction keywords from the cloud's object boxes: no ground truth); `random`
//! (antipodal grasps in random order, blind to the instruction); `oracle` (ground-truth target and
//! labels: the simulator's own ceiling).

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use mmgrasp_geometry::{Grasp, Point3};
use mmgrasp_semantic::boxes::object_boxes;
use mmgrasp_semantic::demonstrations::{
    FEATURES as DEMONSTRATION_FEATURES, INDEX as DEMONSTRATIONS_FILE,
};
use mmgrasp_semantic::pipeline::{CandidateOrder, Grounder};
use mmgrasp_semantic::reference::ReferenceFrame;
use mmgrasp_semantic::samples::{labelled_frame, Sample, Stage2Data};
use mmgrasp_sim::episode::{
    object_points, run_trial_recorded, Decision, Moment, Outcome, Policy, Protocol,
};
use mmgrasp_sim::execute::gripper_overlaps;
use mmgrasp_sim::metrics::{MetricsByAmbiguity, TrialMetrics};
use mmgrasp_sim::observe::{observe, INTRINSICS};
use mmgrasp_sim::policy::{antipodal_on_cloud, closes_on_others, on_points, Oracle, RandomGrasps};
use mmgrasp_synth::objects::{LibraryConfig, ObjectLibrary, PALETTE};
use serde::Serialize;

use crate::app::sim_mmgrasp::{front_frame, MmgraspPolicy};

/// Colour words and the rule that picks an object box for other keywords.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Pick {
    Colour([f64; 3]),
    Widest,
    Tallest,
    Longest,
    Smallest,
    Roundest,
    Largest,
}

/// The keyword rule for an instruction (first match wins; colours before shapes).
fn keyword_pick(instruction: &str) -> Pick {
    let text = instruction.to_lowercase();
    let words: Vec<&str> = text
        .split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .collect();
    let has = |list: &[&str]| words.iter().any(|w| list.contains(w));
    if let Some((_, c)) = PALETTE.iter().find(|(name, _)| words.contains(name)) {
        return Pick::Colour(c.map(|v| f64::from(v) / 255.0));
    }
    if has(&["container", "bowl", "plate", "things", "box"]) {
        Pick::Widest
    } else if has(&["drink", "cup", "mug", "can", "bottle", "spray"]) {
        Pick::Tallest
    } else if has(&["tool", "marker", "hammer", "drill", "banana"]) {
        Pick::Longest
    } else if has(&["eat", "fruit", "apple", "lemon", "donut"]) {
        Pick::Smallest
    } else if has(&["round", "ball", "toy", "play", "block"]) {
        Pick::Roundest
    } else {
        Pick::Largest
    }
}

/// The classical pipeline: the antipodal detector on the front view, restricted to the object box
/// that the instruction's keywords pick (colour nearest the named colour; else by size and shape).
pub struct ClassicalPolicy {
    pub seed: u64,
}

impl Policy for ClassicalPolicy {
    fn name(&self) -> &str {
        "classical"
    }

    fn begin_trial(&mut self, seed: u64) {
        self.seed = mmgrasp_sim::policy::trial_seed(seed);
    }

    fn grasps(&mut self, d: &Decision) -> Vec<Grasp> {
        self.seed = self.seed.wrapping_add(1);
        let (cam, _) = d.observation.front();
        let (cloud, rgb) = front_frame(d.observation);
        let boxes = object_boxes(&cloud, &INTRINSICS, Some(rgb), self.seed);
        let all = antipodal_on_cloud(d, self.seed);
        // Each box's points in the base frame (z up), and its size there.
        let shapes: Vec<(Vec<Point3<f64>>, [f64; 3])> = boxes
            .iter()
            .map(|b| {
                let pts: Vec<Point3<f64>> = b.points.iter().map(|&i| cam.pose * cloud[i]).collect();
                let (mut lo, mut hi) = (
                    Point3::from([f64::INFINITY; 3]),
                    Point3::from([f64::NEG_INFINITY; 3]),
                );
                for p in &pts {
                    lo = lo.inf(p);
                    hi = hi.sup(p);
                }
                let e = hi - lo;
                (pts, [e.x.max(e.y), e.x.min(e.y), hi.z])
            })
            .collect();
        let score = |i: usize| -> f64 {
            let [long, short, height] = shapes[i].1;
            match keyword_pick(&d.instruction.text) {
                Pick::Colour(c) => -(0..3)
                    .map(|j| (boxes[i].colour[j] - c[j]).powi(2))
                    .sum::<f64>(),
                Pick::Widest => long * short / height.max(0.01),
                Pick::Tallest => height,
                Pick::Longest => long / short.max(0.005),
                Pick::Smallest => -(long * short * height),
                Pick::Roundest => -((long - short).abs() + (long - height).abs()),
                Pick::Largest => boxes[i].points.len() as f64,
            }
        };
        let target = (0..boxes.len()).max_by(|&a, &b| score(a).total_cmp(&score(b)));
        let mut out = match target {
            Some(t) => on_points(all.clone(), &shapes[t].0),
            None => Vec::new(),
        };
        out.sort_by(|a, b| b.score.total_cmp(&a.score));
        if out.is_empty() {
            out = all;
        }
        out
    }
}

/// One decision of the oracle's demonstrations: the network's K candidates and the expert's pick.
#[derive(Debug, Serialize)]
struct Demonstration {
    trial: u64,
    action: usize,
    instruction: String,
    /// Library ids that satisfy the instruction.
    targets: Vec<u32>,
    /// The frame (rgb.png, depth.png in mm, camK.npy) under the dataset folder.
    frame: String,
    /// The candidates, camera frame, GraspNet's 17 columns, the geometric branch's order.
    candidates: Vec<[f64; 17]>,
    /// Per candidate: on a correct target (within `ON_OBJECT_M` of its points), and free of the
    /// world's colliders along the approach with nothing else between the fingers.
    on_target: Vec<bool>,
    feasible: Vec<bool>,
    /// The expert's choice: the best-scored candidate that is on a target and feasible.
    expert: Option<usize>,
}

/// The oracle, also writing the network's candidates and the expert's choice per decision.
pub struct Demonstrator {
    pub oracle: Oracle,
    pub grounder: Grounder,
    pub dir: PathBuf,
    pub trial: u64,
    action: usize,
    log: std::fs::File,
}

impl Demonstrator {
    pub fn new(grounder: Grounder, dir: &Path, oracle: Oracle) -> Result<Self> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let path = dir.join(DEMONSTRATIONS_FILE);
        Ok(Self {
            oracle,
            grounder,
            dir: dir.to_path_buf(),
            trial: 0,
            action: 0,
            log: std::fs::File::create(&path)
                .with_context(|| format!("creating {}", path.display()))?,
        })
    }

    fn demonstrate(&mut self, d: &Decision) -> Result<()> {
        let (cam, frame) = d.observation.front();
        let (cloud, rgb) = front_frame(d.observation);
        let x = self.grounder.prepare(
            &cloud,
            rgb,
            &INTRINSICS,
            Some(ReferenceFrame::from_base(cam.pose)),
        )?;
        let name = format!("trial_{:04}/action_{}", self.trial, self.action);
        let at = self.dir.join(&name);
        std::fs::create_dir_all(&at)?;
        mmgrasp_data::image::write_rgb(&at.join("rgb.png"), &frame.rgb)?;
        mmgrasp_data::image::write_depth(&at.join("depth.png"), &frame.depth)?;
        mmgrasp_data::npy::write_matrix3(&at.join("camK.npy"), &INTRINSICS.matrix())?;
        // Ground truth beside the frame: the label image (object id + 1) and what each id is.
        mmgrasp_data::image::write_label(&at.join("label.png"), &frame.label)?;
        let objects: Vec<serde_json::Value> = d
            .objects
            .iter()
            .map(|o| {
                serde_json::json!({
                    "id": o.info.id, "label": o.info.id + 1,
                    "category": o.info.category, "colour": o.info.colour,
                })
            })
            .collect();
        std::fs::write(
            at.join("objects.json"),
            serde_json::to_vec_pretty(&objects)?,
        )?;
        let target_points: Vec<Point3<f64>> = d
            .instruction
            .satisfied_by
            .iter()
            .flat_map(|&id| object_points(d.observation, id))
            .collect();
        let others: Vec<Point3<f64>> = d
            .observation
            .cloud
            .iter()
            .zip(&d.observation.labels)
            .filter(|(_, &l)| l != 0 && !d.instruction.satisfied_by.contains(&(u32::from(l) - 1)))
            .map(|(p, _)| *p)
            .collect();
        let mut on_target = Vec::new();
        let mut feasible = Vec::new();
        for g in &x.grasps.grasps {
            let b = g.transformed(&cam.pose);
            on_target.push(!on_points(vec![b], &target_points).is_empty());
            feasible.push(!gripper_overlaps(d.world, &b) && !closes_on_others(&b, &others));
        }
        let expert = (0..on_target.len()).find(|&i| on_target[i] && feasible[i]);
        // The decision as a Stage-2 training sample (`mmgrasp train --stage 2 --demonstrations`):
        // the frozen features the policy saw, the expert's pick as eq. 8's target.
        let candidates: Vec<[f64; 17]> = x.grasps.grasps.iter().map(|g| g.to_row()).collect();
        let text = self
            .grounder
            .text
            .encode(&[d.instruction.text.as_str()])?
            .tokens
            .squeeze(0)?;
        let sample = Stage2Data {
            frames: vec![labelled_frame(
                x,
                (self.trial as u32, self.action),
                &frame.label,
                &INTRINSICS,
            )],
            samples: vec![Sample {
                frame: 0,
                instruction: d.instruction.clone(),
                text,
                expert,
            }],
        };
        sample.save(&at.join(DEMONSTRATION_FEATURES))?;
        let record = Demonstration {
            trial: self.trial,
            action: self.action,
            instruction: d.instruction.text.clone(),
            targets: d.instruction.satisfied_by.clone(),
            frame: name,
            candidates,
            on_target,
            feasible,
            expert,
        };
        writeln!(self.log, "{}", serde_json::to_string(&record)?)?;
        Ok(())
    }
}

impl Policy for Demonstrator {
    fn name(&self) -> &str {
        "oracle"
    }

    fn begin_trial(&mut self, seed: u64) {
        self.trial = seed;
        self.action = 0;
        self.oracle.begin_trial(seed);
    }

    fn grasps(&mut self, d: &Decision) -> Vec<Grasp> {
        if let Err(e) = self.demonstrate(d) {
            tracing::warn!("demonstration not written: {e:#}");
        }
        self.action += 1;
        self.oracle.grasps(d)
    }

    fn attempted(&mut self, grasp: &Grasp, attempt: &mmgrasp_sim::execute::Attempt) {
        self.oracle.attempted(grasp, attempt);
    }
}

/// Which policy `mmgrasp sim` runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PolicyKind {
    Mmgrasp,
    Classical,
    Random,
    Oracle,
}

/// What `mmgrasp sim` is asked to do.
pub struct SimRequest {
    pub trials: u64,
    pub seed: u64,
    pub policy: PolicyKind,
    pub out: PathBuf,
    /// Pictures of the first `record_trials` trials go here.
    pub record: Option<PathBuf>,
    pub record_trials: u64,
    /// With the oracle: the expert demonstrations' folder.
    pub demonstrations: Option<PathBuf>,
    pub model: Option<PathBuf>,
    pub semantic: Option<PathBuf>,
    /// The seed paper's protocol (which also yields the strict one's figures) or the strict one.
    pub protocol: Protocol,
    /// The order in which mmgrasp's policy offers its candidates.
    pub candidate_order: CandidateOrder,
    /// mmgrasp's candidates filtered by the arm's planner ([`MmgraspPolicy`]).
    pub planned_candidates: bool,
    /// mmgrasp's candidates squared up to their objects ([`mmgrasp_semantic::pipeline::FrameSettings::square_up`]).
    pub squared_candidates: bool,
    /// mmgrasp's candidates ranked by their execution risks
    /// ([`mmgrasp_semantic::pipeline::FrameSettings::execution_risks`]).
    pub execution_risks: bool,
    /// The oracle's labels from this label cache ([`Oracle::with_label_cache`]).
    pub label_cache: Option<PathBuf>,
    /// mmgrasp's grounder resolving unfamiliar target nouns by mutual exclusivity
    /// ([`Grounder::exclusivity`]).
    pub exclusivity: bool,
    /// mmgrasp's grounder joining a relation's parts ([`Grounder::relations_by_parts`]).
    pub relations_by_parts: bool,
    /// mmgrasp's grounder asking unfamiliar names by the nearest training name
    /// ([`Grounder::nearest_names`]).
    pub nearest_names: bool,
    /// mmgrasp's grounder also asking a named colour by itself ([`Grounder::colours`]).
    pub colours: bool,
    /// Seeds mmgrasp's geometric branch chooses per frame
    /// ([`mmgrasp_semantic::pipeline::FrameSettings::seeds`]).
    pub seeds: Option<usize>,
    /// mmgrasp asks every camera and fuses their answers ([`mmgrasp_semantic::views`]).
    pub all_cameras: bool,
}

/// The summary written to `summary.json` and printed.
#[derive(Debug, Serialize)]
pub struct SimSummary {
    pub policy: PolicyKind,
    pub protocol: Protocol,
    /// mmgrasp's candidate order (other policies ignore it).
    pub candidate_order: CandidateOrder,
    /// mmgrasp's candidates filtered by the arm's planner (other policies ignore it).
    pub planned_candidates: bool,
    /// mmgrasp's candidates squared up to their objects (other policies ignore it).
    pub squared_candidates: bool,
    /// mmgrasp's candidates ranked by their execution risks (other policies ignore it).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub execution_risks: bool,
    /// The oracle's label cache, if it read one (other policies ignore it).
    pub label_cache: Option<PathBuf>,
    /// mmgrasp's grounder with mutual exclusivity (other policies ignore it).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub exclusivity: bool,
    /// mmgrasp's relations grounded by their parts (other policies ignore it).
    pub relations_by_parts: bool,
    /// mmgrasp's unfamiliar names also asked by the nearest training name (others ignore it).
    pub nearest_names: bool,
    /// mmgrasp's named colours also asked by themselves (others ignore it).
    pub colours: bool,
    /// mmgrasp asked every camera and fused their answers (others ignore it).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub all_cameras: bool,
    /// mmgrasp's geometric seeds per frame, if not the model's own (others ignore it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seeds: Option<usize>,
    pub trials: u64,
    pub first_seed: u64,
    pub successes: u64,
    pub success_rate: f64,
    /// Mean actions per trial (every trial), and over successful trials.
    pub mean_actions: f64,
    pub mean_actions_successful: f64,
    pub outcomes: BTreeMap<String, u64>,
    /// Attempts by how they ended.
    pub attempts: BTreeMap<String, u64>,
    pub wall_s_per_trial: f64,
    pub real_time_factor: f64,
    /// Success, success in one action (= the strict protocol), first choice on a correct object,
    /// wrong lifts and actions per trial, with 95 % intervals; all trials, unambiguous and
    /// ambiguous instructions apart.
    pub metrics: MetricsByAmbiguity,
}

/// Draws the front camera's view of a moment (the tried grasp in yellow) to `path`.
fn picture(moment: &Moment, library: &ObjectLibrary, path: &Path) -> Result<()> {
    let obs = observe(moment.world, moment.objects, library, 0)?;
    let (cam, frame) = obs.front();
    let grasps: Vec<(Grasp, [u8; 3])> = moment
        .grasp
        .map(|g| (g.transformed(&cam.pose.inverse()), [255, 220, 0]))
        .into_iter()
        .collect();
    mmgrasp::show::draw_on_image(&frame.rgb, &INTRINSICS, &[], &grasps, path)
}

/// Runs the trials.
pub fn run(req: &SimRequest) -> Result<SimSummary> {
    let library = ObjectLibrary::generate(&LibraryConfig::default(), 0);
    std::fs::create_dir_all(&req.out).with_context(|| format!("creating {}", req.out.display()))?;
    let load = || -> Result<Grounder> {
        let mut g =
            mmgrasp::instructed::load_grounder(req.model.as_deref(), req.semantic.as_deref())?;
        g.order = req.candidate_order;
        g.settings.square_up = req.squared_candidates;
        g.settings.execution_risks = req.execution_risks;
        g.settings.seeds = req.seeds;
        g.exclusivity = req.exclusivity;
        g.relations_by_parts = req.relations_by_parts;
        g.nearest_names = req.nearest_names;
        g.colours = req.colours;
        Ok(g)
    };
    let oracle = || match &req.label_cache {
        Some(dir) => Oracle::new(req.seed).with_label_cache(dir.clone()),
        None => Oracle::new(req.seed),
    };
    let mut policy: Box<dyn Policy> = match (req.policy, &req.demonstrations) {
        (PolicyKind::Mmgrasp, _) => Box::new(MmgraspPolicy::new(
            load()?,
            req.planned_candidates,
            req.all_cameras,
        )),
        (PolicyKind::Classical, _) => Box::new(ClassicalPolicy { seed: req.seed }),
        (PolicyKind::Random, _) => Box::new(RandomGrasps { seed: req.seed }),
        (PolicyKind::Oracle, None) => Box::new(oracle()),
        (PolicyKind::Oracle, Some(dir)) => Box::new(Demonstrator::new(load()?, dir, oracle())?),
    };
    let bar = indicatif::ProgressBar::new(req.trials);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} trials {msg} ({elapsed}, eta {eta})",
        )
        .expect("template")
        .progress_chars("=> "),
    );
    bar.set_prefix(format!("sim {:?}", req.policy).to_lowercase());
    let mut outcomes = BTreeMap::new();
    let mut attempts = BTreeMap::new();
    let (mut successes, mut actions, mut actions_ok) = (0u64, 0usize, 0usize);
    let (mut wall, mut sim) = (0.0, 0.0);
    let mut records = Vec::new();
    for seed in req.seed..req.seed + req.trials {
        let record_dir = req
            .record
            .as_ref()
            .filter(|_| seed - req.seed < req.record_trials)
            .map(|d| d.join(format!("trial_{seed:04}")));
        if let Some(d) = &record_dir {
            std::fs::create_dir_all(d)?;
        }
        let mut frames = Vec::new();
        let mut show = |m: &Moment| {
            if let Some(d) = &record_dir {
                let path = d.join(format!("{:02}.png", m.index));
                match picture(m, &library, &path) {
                    Ok(()) => frames.push((path, m.caption.clone())),
                    Err(e) => tracing::warn!("picture {}: {e:#}", path.display()),
                }
            }
        };
        let r = run_trial_recorded(&library, policy.as_mut(), seed, req.protocol, &mut show)?;
        if let Some(d) = &record_dir {
            let captions: Vec<String> = frames
                .iter()
                .map(|(p, c)| {
                    format!(
                        "{}: {c}",
                        p.file_name().unwrap_or_default().to_string_lossy()
                    )
                })
                .collect();
            std::fs::write(d.join("captions.txt"), captions.join("\n") + "\n")?;
        }
        *outcomes.entry(format!("{:?}", r.outcome)).or_insert(0) += 1;
        for a in &r.actions {
            *attempts.entry(a.attempt.kind().to_string()).or_insert(0) += 1;
        }
        if r.outcome == Outcome::Success {
            successes += 1;
            actions_ok += r.actions.len();
        }
        actions += r.actions.len();
        wall += r.wall_s;
        sim += r.sim_s;
        let path = req.out.join(format!("trial_{seed:04}.json"));
        std::fs::write(&path, serde_json::to_string_pretty(&r)?)
            .with_context(|| format!("writing {}", path.display()))?;
        bar.set_message(format!("{successes} successes"));
        bar.inc(1);
        records.push(r);
    }
    bar.finish();
    let n = req.trials.max(1) as f64;
    let summary = SimSummary {
        policy: req.policy,
        protocol: req.protocol,
        candidate_order: req.candidate_order,
        planned_candidates: req.planned_candidates,
        squared_candidates: req.squared_candidates,
        execution_risks: req.execution_risks,
        label_cache: req.label_cache.clone(),
        exclusivity: req.exclusivity,
        relations_by_parts: req.relations_by_parts,
        nearest_names: req.nearest_names,
        colours: req.colours,
        all_cameras: req.all_cameras,
        seeds: req.seeds,
        trials: req.trials,
        first_seed: req.seed,
        successes,
        success_rate: successes as f64 / n,
        mean_actions: actions as f64 / n,
        mean_actions_successful: actions_ok as f64 / successes.max(1) as f64,
        outcomes,
        attempts,
        wall_s_per_trial: wall / n,
        real_time_factor: sim / wall.max(1e-9),
        metrics: MetricsByAmbiguity::of(&records),
    };
    std::fs::write(
        req.out.join("summary.json"),
        serde_json::to_string_pretty(&summary)?,
    )?;
    if let Some(dir) = &req.demonstrations {
        let path = dir.join(DEMONSTRATIONS_FILE);
        let n = std::fs::read_to_string(&path).map_or(0, |t| t.lines().count());
        println!("wrote {n} demonstrations to {}", path.display());
    }
    Ok(summary)
}

fn print_metrics(name: &str, m: &TrialMetrics) {
    let rate = |r: &mmgrasp_sim::metrics::Rate| {
        format!(
            "{:>5.1} % ({:.0}-{:.0})",
            100.0 * r.rate,
            100.0 * r.lo,
            100.0 * r.hi
        )
    };
    let mean = |v: &mmgrasp_sim::metrics::Mean| format!("{:.2} ({:.2}-{:.2})", v.mean, v.lo, v.hi);
    println!(
        "{name:<13} {:>6}  {:<22} {:<22} {:<22} {:<18} {:<18}",
        m.trials,
        rate(&m.success),
        rate(&m.success_in_one_action),
        rate(&m.first_choice_on_a_correct_object),
        mean(&m.wrong_lifts_per_trial),
        mean(&m.actions_per_trial)
    );
}

/// Prints a summary as a table.
pub fn print_summary(s: &SimSummary) {
    println!(
        "policy {:?}: {} / {} trials succeeded ({:.1} %), {:.2} actions per trial ({:.2} in successful ones)",
        s.policy,
        s.successes,
        s.trials,
        100.0 * s.success_rate,
        s.mean_actions,
        s.mean_actions_successful
    );
    println!(
        "{:<13} {:>6}  {:<22} {:<22} {:<22} {:<18} {:<18}",
        "instructions",
        "trials",
        "success",
        "success in 1 action",
        "first on a correct obj",
        "wrong lifts/trial",
        "actions/trial"
    );
    for (name, m) in [
        ("all", &s.metrics.all),
        ("unambiguous", &s.metrics.unambiguous),
        ("ambiguous", &s.metrics.ambiguous),
    ] {
        print_metrics(name, m);
    }
    println!(
        "(95 % intervals: Wilson for rates, normal approximation for means; protocol {:?})",
        s.protocol
    );
    println!("outcome                      trials");
    for (k, v) in &s.outcomes {
        println!("{k:<28} {v:>6}");
    }
    println!("attempt                      count");
    for (k, v) in &s.attempts {
        println!("{k:<28} {v:>6}");
    }
    println!(
        "{:.2} s per trial (wall, 2 threads), real-time factor {:.1}",
        s.wall_s_per_trial, s.real_time_factor
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keywords_pick_colours_before_shapes() {
        assert!(matches!(keyword_pick("grasp a yellow object"), Pick::Colour(c) if c[0] > 0.9));
        assert_eq!(keyword_pick("I need a container"), Pick::Widest);
        assert_eq!(keyword_pick("get something to drink"), Pick::Tallest);
        assert_eq!(keyword_pick("I need a tool"), Pick::Longest);
        assert_eq!(keyword_pick("give me the apple"), Pick::Smallest);
        assert_eq!(keyword_pick("grasp a round object"), Pick::Roundest);
        assert_eq!(keyword_pick("hand me that"), Pick::Largest);
    }
}
