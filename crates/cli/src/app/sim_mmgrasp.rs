//! `mmgrasp sim`'s mmgrasp policy: the whole pipeline on the simulation's cameras, the front one
//! alone or all three fused ([`mmgrasp_semantic::views`]), and its diagnostics
//! (`MMGRASP_SIM_DEBUG`, `MMGRASP_SIM_REHEARSE`).

use std::path::Path;

use mmgrasp_data::camera::{depth_to_cloud, GRASPNET_FACTOR_DEPTH};
use mmgrasp_data::image::RgbImage;
use mmgrasp_geometry::{Grasp, Isometry3, Point3};
use mmgrasp_net::model::Feasible;
use mmgrasp_semantic::boxes::ObjectBox;
use mmgrasp_semantic::pipeline::{GroundedGrasps, Grounder};
use mmgrasp_semantic::reference::ReferenceFrame;
use mmgrasp_semantic::views::{fuse, HoldFrom, ViewAnswer};
use mmgrasp_sim::episode::{Decision, Policy};
use mmgrasp_sim::execute::plan_grasp;
use mmgrasp_sim::observe::{Observation, INTRINSICS};

/// The front camera's frame as the network takes it: its own cloud (camera frame, m) and RGB.
pub(crate) fn front_frame(obs: &Observation) -> (Vec<Point3<f64>>, &RgbImage) {
    camera_frame(obs, 0)
}

/// Camera `v`'s frame as the network takes it (0 front, 1 left, 2 right).
pub(crate) fn camera_frame(obs: &Observation, v: usize) -> (Vec<Point3<f64>>, &RgbImage) {
    let (_, frame) = &obs.views[v];
    let cloud = depth_to_cloud(&frame.depth, &INTRINSICS, GRASPNET_FACTOR_DEPTH)
        .into_iter()
        .map(|(_, p)| p)
        .collect();
    (cloud, &frame.rgb)
}

/// The grounding head's most probable box: its index, the library id the front camera's label
/// image shows at its centroid (ground truth, for the debug lines only) and its candidates.
fn grounded_box(g: &GroundedGrasps, obs: &Observation) -> Option<(usize, Option<u32>, usize)> {
    let p = g.box_probabilities.as_ref()?;
    let b = (0..p.len()).max_by(|&i, &j| p[i].total_cmp(&p[j]))?;
    let candidates = g.ranked.iter().filter(|r| r.object == Some(b)).count();
    Some((b, object_at(&g.boxes[b], obs), candidates))
}

/// The object a box shows: its points index the workspace, which the answer does not keep, so the
/// front camera's point nearest its centroid stands for it.
fn object_at(b: &ObjectBox, obs: &Observation) -> Option<u32> {
    let (_, frame) = obs.front();
    let c = b.centroid;
    depth_to_cloud(&frame.depth, &INTRINSICS, GRASPNET_FACTOR_DEPTH)
        .into_iter()
        .min_by(|a, b| (a.1 - c).norm().total_cmp(&(b.1 - c).norm()))
        .map(|(i, _)| frame.label.data[i])
        .filter(|&l| l > 0)
        .map(|l| u32::from(l) - 1)
}

/// The whole mmgrasp pipeline as a policy: ranked candidates (camera frame) to the base frame.
pub struct MmgraspPolicy {
    pub grounder: Grounder,
    /// Each object's candidates are its best that the arm's planner accepts from where the arm is
    /// ([`mmgrasp_sim::execute::plan_grasp`], the test the executor applies), as a robot's own
    /// motion planner would filter them before the choice.
    planned: bool,
    /// The trial running (for `MMGRASP_SIM_DEBUG`'s lines; trials run side by side).
    trial: u64,
    debug: bool,
    /// `MMGRASP_SIM_REHEARSE`: every candidate tried in a copy of the world, one JSON line per
    /// decision on stderr ([`rehearse_each`]).
    rehearse: bool,
    /// Every camera asked, their answers fused ([`mmgrasp_semantic::views`]); else the front
    /// camera's alone.
    all_cameras: bool,
    /// With every camera: whose grip measures judge a candidate's hold (every camera's that sees
    /// its object: seeds 2100-2199, strict, 65 → 67 of 100 in one action against its own
    /// camera's; 2000-2099 in the rehearsals 68 → 67, within noise).
    hold_from: HoldFrom,
}

impl MmgraspPolicy {
    pub fn new(grounder: Grounder, planned: bool, all_cameras: bool) -> Self {
        Self {
            grounder,
            planned,
            all_cameras,
            hold_from: HoldFrom::EveryCamera,
            trial: 0,
            debug: std::env::var("MMGRASP_SIM_DEBUG").is_ok(),
            rehearse: std::env::var("MMGRASP_SIM_REHEARSE").is_ok(),
        }
    }
}

impl Policy for MmgraspPolicy {
    fn name(&self) -> &str {
        "mmgrasp"
    }

    fn begin_trial(&mut self, seed: u64) {
        self.trial = seed;
    }

    fn grasps(&mut self, d: &Decision) -> Vec<Grasp> {
        if self.all_cameras {
            return self.fused_grasps(d);
        }
        let (cam, _) = d.observation.front();
        match self.answer(d, 0) {
            Ok(g) => {
                if self.debug {
                    // One line per decision, so that a "not found" threshold and the grounding
                    // (apart from the candidates it had) can be judged offline.
                    let grounded = grounded_box(&g, d.observation);
                    eprintln!(
                        "trial {}: {:?} p(none) {:?}, not found {}, grounded box {:?} on object {:?} with {} candidates",
                        self.trial,
                        d.instruction.text,
                        g.none_probability,
                        g.not_found,
                        grounded.map(|x| x.0),
                        grounded.and_then(|x| x.1),
                        grounded.map_or(0, |x| x.2),
                    );
                    if let Some(e) = &g.exclusivity {
                        let objects: Vec<Option<u32>> = (0..g.boxes.len())
                            .map(|b| object_at(&g.boxes[b], d.observation))
                            .collect();
                        eprintln!(
                            "trial {}: exclusivity {}",
                            self.trial,
                            serde_json::json!({
                                "instruction": d.instruction.text,
                                "word": e.word,
                                "objects": objects,
                                "boxes": g.box_probabilities,
                                "unnamed": e.unnamed,
                                "named": e.named,
                            })
                        );
                    }
                }
                if self.rehearse {
                    rehearse_each(d, &g, cam.pose, self.trial);
                    if let Ok(dir) = std::env::var("MMGRASP_SIM_REHEARSE_CLOUDS") {
                        dump_cloud_near(d, &g, cam.pose, self.trial, Path::new(&dir));
                    }
                }
                // "Not found": no grasp to try.
                if g.not_found {
                    return Vec::new();
                }
                g.ranked
                    .iter()
                    .map(|r| r.grasp.transformed(&cam.pose))
                    .collect()
            }
            Err(e) => {
                tracing::warn!("mmgrasp policy: {e:#}");
                Vec::new()
            }
        }
    }
}

impl MmgraspPolicy {
    /// Camera `v`'s answer: the pipeline on its frame alone, its candidates in its frame.
    fn answer(&self, d: &Decision, v: usize) -> mmgrasp_semantic::Result<GroundedGrasps> {
        let (cam, _) = &d.observation.views[v];
        let (cloud, rgb) = camera_frame(d.observation, v);
        // Spatial words are in the world frame the instructions were written in.
        let reference = Some(ReferenceFrame::from_base(cam.pose));
        let plans = |g: &Grasp| plan_grasp(d.world, &g.transformed(&cam.pose), &d.arm).is_ok();
        self.grounder.predict_for_robot(
            &cloud,
            rgb,
            &INTRINSICS,
            reference,
            self.planned.then_some(Feasible(&plans)),
            &d.instruction.text,
        )
    }

    /// Every camera's answer fused ([`fuse`]): base-frame candidates, none where most cameras
    /// answer "not found".
    fn fused_grasps(&self, d: &Decision) -> Vec<Grasp> {
        let answers: Vec<(Isometry3<f64>, GroundedGrasps)> = (0..d.observation.views.len())
            .filter_map(|v| match self.answer(d, v) {
                Ok(g) => Some((d.observation.views[v].0.pose, g)),
                Err(e) => {
                    tracing::warn!("mmgrasp policy, camera {v}: {e:#}");
                    None
                }
            })
            .collect();
        let views: Vec<ViewAnswer> = answers
            .iter()
            .map(|(pose, g)| ViewAnswer {
                base_from_camera: *pose,
                answer: g,
            })
            .collect();
        let fused = fuse(&views, self.hold_from);
        if self.debug {
            let first = fused.ranked.first();
            eprintln!(
                "trial {}: {:?} cameras not found {}, first from camera {:?} (its rank {:?}), object p {:?}, hold {:?}, aimed {:?}",
                self.trial,
                d.instruction.text,
                fused.views_not_found,
                first.map(|c| c.view),
                first.map(|c| c.rank),
                first.map(|c| c.object_probability),
                first.map(|c| c.hold),
                first.and_then(|c| mmgrasp_sim::episode::aimed_at(d.observation, &c.grasp)),
            );
        }
        if self.rehearse {
            let own = fuse(&views, HoldFrom::OwnCamera);
            rehearse_fused(d, &fused, &own, &views, self.trial);
        }
        if fused.not_found {
            return Vec::new();
        }
        fused.ranked.into_iter().map(|c| c.grasp).collect()
    }
}

/// Grasp `b` (base frame) tried in a copy of the world: the aimed object and how the attempt
/// ends, as the rehearsal lines give them (null where the arm cannot plan it).
fn rehearsal_fields(d: &Decision, b: &Grasp) -> serde_json::Value {
    let aimed = mmgrasp_sim::episode::aimed_at(d.observation, b);
    let tried = plan_grasp(d.world, b, &d.arm)
        .ok()
        .map(|plan| mmgrasp_sim::oracle::rehearse_attempt(d.world, d.objects, &d.arm, b, plan));
    serde_json::json!({
        "aimed_id": aimed,
        "on_target": aimed.is_some_and(|a| d.instruction.satisfied_by.contains(&a)),
        "attempt": tried.as_ref().map(|t| format!("{:?}", t.attempt)),
        "lifted_id": tried.as_ref().and_then(|t| t.lifted_id),
        "disturbance_m": tried.as_ref().map(|t| t.disturbance_m),
    })
}

/// `value`'s fields and `more`'s in one object.
fn joined(mut value: serde_json::Value, more: serde_json::Value) -> serde_json::Value {
    if let (Some(a), serde_json::Value::Object(b)) = (value.as_object_mut(), more) {
        a.extend(b);
    }
    value
}

/// [`rehearse_each`] for the fused ranking: each candidate on a likely object (at least
/// [`mmgrasp_semantic::ranking::LIKELY_BOX_FRACTION`] of the most probable's probability) tried
/// in a copy of the world, with its hold as its own camera alone judges it (`own_camera`) beside
/// the policy's, and its own camera's risk beside the fused one, one `rehearse-fused {...}` line
/// per decision on stderr.
fn rehearse_fused(
    d: &Decision,
    fused: &mmgrasp_semantic::views::FusedGrasps,
    own_camera: &mmgrasp_semantic::views::FusedGrasps,
    views: &[ViewAnswer],
    trial: u64,
) {
    let top = fused
        .ranked
        .iter()
        .map(|c| c.object_probability)
        .fold(0.0, f64::max);
    let fraction = f64::from(mmgrasp_semantic::ranking::LIKELY_BOX_FRACTION);
    let candidates: Vec<serde_json::Value> = fused
        .ranked
        .iter()
        .filter(|c| c.object_probability >= fraction * top)
        .map(|c| {
            let b = &c.grasp;
            let own = &views[c.view].answer.ranked[c.rank];
            let hold_own = own_camera
                .ranked
                .iter()
                .find(|e| e.view == c.view && e.rank == c.rank)
                .map(|e| e.hold);
            let fields = serde_json::json!({
                "view": c.view,
                "rank": c.rank,
                "object_probability": c.object_probability,
                "hold": c.hold,
                "hold_own": hold_own,
                "crowds": c.risk.crowds_a_neighbour,
                "crowds_own": own.risk.map(|k| k.crowds_a_neighbour),
                "not_squared_up": c.risk.not_squared_up,
                "score": b.score,
                "down": -b.approach().z,
            });
            joined(fields, rehearsal_fields(d, b))
        })
        .collect();
    eprintln!(
        "rehearse-fused {}",
        serde_json::json!({
            "trial": trial,
            "instruction": d.instruction.text,
            "satisfied_by": d.instruction.satisfied_by,
            "views_not_found": fused.views_not_found,
            "candidates": candidates,
        })
    );
}

/// A diagnostic of the candidates' physical quality, apart from the order the policy gives them:
/// each candidate (base frame, z up, m) is tried in a copy of the world
/// ([`mmgrasp_sim::oracle::rehearse_attempt`]) and printed with its box, the policy's numbers and how the
/// attempt ended, one JSON line per decision (`rehearse {...}` on stderr).
fn rehearse_each(d: &Decision, g: &GroundedGrasps, base_from_camera: Isometry3<f64>, trial: u64) {
    let grounded = grounded_box(g, d.observation).map(|x| x.0);
    let candidates: Vec<serde_json::Value> = g
        .ranked
        .iter()
        .enumerate()
        .map(|(rank, r)| {
            let b = r.grasp.transformed(&base_from_camera);
            let centroid = r.object.map(|o| base_from_camera * g.boxes[o].centroid);
            let lever = centroid.map(|c| mmgrasp_sim::oracle::lever_m(&b, &c));
            let fields = serde_json::json!({
                "rank": rank,
                "object": r.object,
                "crowds_a_neighbour": r.risk.map(|k| k.crowds_a_neighbour),
                "not_squared_up": r.risk.map(|k| k.not_squared_up),
                "grip": r.grip.map(|f| f.as_array()),
                "probability": r.probability,
                "geometric_rank": r.geometric_rank,
                "score": b.score,
                "position_m": [b.translation.x, b.translation.y, b.translation.z],
                "approach": [b.approach().x, b.approach().y, b.approach().z],
                "closing": [b.rotation[(0, 1)], b.rotation[(1, 1)], b.rotation[(2, 1)]],
                "width_m": b.width,
                "depth_m": b.depth,
                "centroid_m": centroid.map(|c| [c.x, c.y, c.z]),
                "lever_m": lever,
            });
            joined(fields, rehearsal_fields(d, &b))
        })
        .collect();
    eprintln!(
        "rehearse {}",
        serde_json::json!({
            "trial": trial,
            "instruction": d.instruction.text,
            "satisfied_by": d.instruction.satisfied_by,
            "grounded_box": grounded,
            "boxes": g.box_probabilities,
            "candidates": candidates,
        })
    );
}

/// `MMGRASP_SIM_REHEARSE_CLOUDS=DIR`: the front camera's points within 15 cm of a candidate
/// (base frame, m) and the object each shows (label image, 0 = none), `[N, 4]` f32, written to
/// `DIR/trial_NNNN.npy` beside the rehearsal lines, so that the candidates' geometry can be read
/// offline against how they ended.
fn dump_cloud_near(
    d: &Decision,
    g: &GroundedGrasps,
    base_from_camera: Isometry3<f64>,
    trial: u64,
    dir: &Path,
) {
    const NEAR_M: f64 = 0.15;
    let (_, frame) = d.observation.front();
    let centres: Vec<Point3<f64>> = g
        .ranked
        .iter()
        .map(|r| r.grasp.transformed(&base_from_camera).translation)
        .collect();
    let rows: Vec<[f32; 4]> = depth_to_cloud(&frame.depth, &INTRINSICS, GRASPNET_FACTOR_DEPTH)
        .into_iter()
        .map(|(i, p)| (base_from_camera * p, frame.label.data[i]))
        .filter(|(p, _)| centres.iter().any(|c| (p - c).norm() < NEAR_M))
        .map(|(p, l)| [p.x as f32, p.y as f32, p.z as f32, f32::from(l)])
        .collect();
    let array =
        ndarray::Array2::from_shape_vec((rows.len(), 4), rows.into_iter().flatten().collect())
            .expect("rows of four");
    let path = dir.join(format!("trial_{trial:04}.npy"));
    if let Err(e) = std::fs::create_dir_all(dir)
        .map_err(anyhow::Error::from)
        .and_then(|()| ndarray_npy::write_npy(&path, &array).map_err(anyhow::Error::from))
    {
        tracing::warn!("{}: {e:#}", path.display());
    }
}
