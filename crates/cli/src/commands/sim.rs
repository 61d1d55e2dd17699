//! `mmgrasp sim`: the instruction-driven grasping simulation.

use std::path::PathBuf;

use anyhow::{bail, Result};
use clap::{Args, ValueEnum};

#[derive(Clone, Copy, ValueEnum)]
enum ProtocolArg {
    /// Up to 8 attempts, each wrong object lifted is removed (the seed paper's).
    Seed,
    /// One attempt, nothing removed.
    Strict,
}

#[derive(Clone, Copy, ValueEnum)]
enum OrderArg {
    /// Every candidate on the grounded object first, each object's by the policy's probability.
    BoxFirst,
    /// By the policy's probability alone (eq. 8; the order before 2026-12-18).
    Policy,
    /// Every candidate on a box at least a tenth as probable as the most probable one (other
    /// objects the instruction may mean, pieces of one object), best geometric score first; then
    /// box first.
    LikelyBoxesByScore,
    /// As likely-boxes-by-score, the likely boxes' candidates by the hold model's probability
    /// (what the camera shows between the fingers, fitted to rehearsals on seeds 1000-1499).
    LikelyBoxesByHold,
}

/// The arguments of `mmgrasp sim`.
#[derive(Args)]
pub struct SimArgs {
    /// Trials (seeds SEED .. SEED + TRIALS).
    #[arg(long, default_value_t = 100)]
    trials: u64,
    /// First trial's seed (scene, instruction, sensor noise).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// mmgrasp (the whole pipeline), classical (antipodal detector + keyword target pick),
    /// random (antipodal, instruction-blind) or oracle (ground-truth target and labels).
    #[arg(long, value_enum, default_value = "mmgrasp")]
    policy: crate::app::simulate::PolicyKind,
    /// Per-trial JSON and summary.json go here.
    #[arg(long, default_value = "runs/sim")]
    out: PathBuf,
    /// Write PNG frames (front camera, the tried grasp drawn) of the first --record-trials
    /// trials here.
    #[arg(long)]
    record: Option<PathBuf>,
    #[arg(long, default_value_t = 5)]
    record_trials: u64,
    /// With --policy oracle: write the network's K candidates and the expert's choice per
    /// decision (demonstrations.jsonl and the frames) here.
    #[arg(long)]
    demonstrations: Option<PathBuf>,
    /// Geometric branch (training output folder; default built in).
    #[arg(long)]
    model: Option<PathBuf>,
    /// A `mmgrasp train --stage 2` output folder (default: the built-in one).
    #[arg(long)]
    semantic: Option<PathBuf>,
    /// seed: the paper's (up to 8 attempts, wrong objects removed; its first actions give the
    /// strict figures too); strict: one attempt, nothing removed.
    #[arg(long, value_enum, default_value = "seed")]
    protocol: ProtocolArg,
    /// The order in which --policy mmgrasp tries its candidates (likely-boxes-by-hold since
    /// 2026-12-24, twenty-ninth session: in one action on fresh seeds 2000-2299 150 -> 160 of 300,
    /// 14 trials gained and 4 lost; level on seeds 0-299, 176 and 176; likely-boxes-by-score since
    /// 2026-12-23).
    #[arg(long, value_enum, default_value = "likely-boxes-by-hold")]
    candidate_order: OrderArg,
    /// --policy mmgrasp without the arm's planner choosing among each object's candidates (by
    /// default each object's are its best that the planner accepts; before 2026-12-20 its best
    /// alone, and the executor then rejected the ones the arm could not follow).
    #[arg(long)]
    unplanned_candidates: bool,
    /// --policy mmgrasp offering the geometric branch's candidates as they are, instead of each
    /// squared up to its object's points (`mmgrasp_geometry::refine`; the default since
    /// 2026-12-24).
    #[arg(long)]
    unsquared_candidates: bool,
    /// --policy mmgrasp offering its candidates without looking at their sweep: by default, among
    /// the candidates its order puts together, those whose open gripper would come down on another
    /// object's points are offered last, and after them those that squaring up could not replace
    /// (`mmgrasp_semantic::execution`; the default since 2026-12-24: in one action 172 -> 176 of
    /// seeds 0-299 with the two reasoners shipped then, within noise; the squared-up ones first
    /// since the twenty-eighth session). The grip measures are taken with the risks, so with this
    /// flag the hold order ranks by the geometric score.
    #[arg(long)]
    ignore_neighbours: bool,
    /// With --policy oracle: read the objects' labels from this label cache (`data/label-cache`
    /// in the repository holds the library's, 96 points an object) instead of labelling 24
    /// points an object on the fly; an object the cache lacks is labelled as before.
    #[arg(long)]
    label_cache: Option<PathBuf>,
    /// --policy mmgrasp resolving a target noun that is no training name ("give me the hammer")
    /// by mutual exclusivity: the boxes that no training category's name claims weighted up
    /// (`mmgrasp_semantic::exclusivity`; measured 2026-12-23 on seeds 0-99: no gain, so off).
    #[arg(long)]
    exclusivity: bool,
    /// --policy mmgrasp grounding a spatial relation as the object reasoner reads it whole,
    /// instead of by its parts (the target's and the anchor's names joined by where the objects
    /// stand, `mmgrasp_semantic::composition`; the default since 2026-12-23).
    #[arg(long)]
    whole_relations: bool,
    /// --policy mmgrasp reading a name that is no training name only as the object reasoner
    /// does, instead of also asking it by the nearest training category's label
    /// (`mmgrasp_semantic::nearest_name`; the default since 2026-12-23).
    #[arg(long)]
    exact_names: bool,
    /// --policy mmgrasp reading a colour named with the target or a relation's anchor ("the white
    /// can", "left of the red box") only within the name, instead of also asking it by itself
    /// ("grasp a white object", `mmgrasp_semantic::colours`).
    #[arg(long)]
    colours_in_names: bool,
    /// Seeds the geometric branch chooses per frame for --policy mmgrasp and the demonstrations
    /// (0: the model's own, the training's 256). `detect` takes 1024 for AP; here 1024 gave the
    /// same 58 of 100 in one action on seeds 0-99 with the strict protocol (2026-12-24).
    #[arg(long, default_value_t = 0)]
    seeds: usize,
    /// --policy mmgrasp asking all three cameras, each on its own frame, and fusing their
    /// answers (`mmgrasp_semantic::views`: an object's probability the cameras' mean, a
    /// gripper's sweep checked against every camera's other objects, its hold judged by every
    /// camera that sees its object, "not found" when most say so), instead of the front camera
    /// alone. Strict protocol, in one action: 67 / 67 / 54 / 62 of seeds 2000 / 2100 / 2200 /
    /// 2300 (100 each) against 59 / 62 / 58 / 59; the first two blocks chose among its variants
    /// and the last two are level, so it is not the default (docs/simulation.md, thirty-fifth
    /// session).
    #[arg(long)]
    all_cameras: bool,
}

/// Runs `mmgrasp sim`.
pub fn run(args: SimArgs) -> Result<()> {
    let SimArgs {
        trials,
        seed,
        policy,
        out,
        record,
        record_trials,
        demonstrations,
        model,
        semantic,
        protocol,
        candidate_order,
        unplanned_candidates,
        unsquared_candidates,
        ignore_neighbours,
        label_cache,
        exclusivity,
        whole_relations,
        exact_names,
        colours_in_names,
        seeds,
        all_cameras,
    } = args;
    if demonstrations.is_some() && policy != crate::app::simulate::PolicyKind::Oracle {
        bail!("--demonstrations records the oracle's choices: use it with --policy oracle");
    }
    if let Some(dir) = &label_cache {
        if policy != crate::app::simulate::PolicyKind::Oracle {
            bail!("--label-cache gives the oracle its labels: use it with --policy oracle");
        }
        if !dir.is_dir() {
            bail!("--label-cache {}: no such folder", dir.display());
        }
    }
    let summary = crate::app::simulate::run(&crate::app::simulate::SimRequest {
        trials,
        seed,
        policy,
        out: out.clone(),
        record,
        record_trials,
        demonstrations,
        model,
        semantic,
        protocol: match protocol {
            ProtocolArg::Seed => mmgrasp::sim::episode::Protocol::Seed,
            ProtocolArg::Strict => mmgrasp::sim::episode::Protocol::Strict,
        },
        candidate_order: match candidate_order {
            OrderArg::BoxFirst => mmgrasp_semantic::pipeline::CandidateOrder::BoxFirst,
            OrderArg::Policy => mmgrasp_semantic::pipeline::CandidateOrder::Policy,
            OrderArg::LikelyBoxesByScore => {
                mmgrasp_semantic::pipeline::CandidateOrder::LikelyBoxesByScore
            }
            OrderArg::LikelyBoxesByHold => {
                mmgrasp_semantic::pipeline::CandidateOrder::LikelyBoxesByHold
            }
        },
        planned_candidates: !unplanned_candidates,
        squared_candidates: !unsquared_candidates,
        execution_risks: !ignore_neighbours,
        label_cache,
        exclusivity,
        relations_by_parts: !whole_relations,
        nearest_names: !exact_names,
        colours: !colours_in_names,
        seeds: (seeds > 0).then_some(seeds),
        all_cameras,
    })?;
    crate::app::simulate::print_summary(&summary);
    println!("wrote {}", out.join("summary.json").display());
    Ok(())
}
