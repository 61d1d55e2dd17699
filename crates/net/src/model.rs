//! The geometric branch end to end (Stage 1): encoder (eq. 9) → scene-aware generation (eq. 10-13) →
//! cylinder groups and grasp heads (eq. 6) → ranked grasps.

use candle_core::{Device, Result, Tensor};
use candle_nn::VarBuilder;
use mmgrasp_geometry::gripper_spec::GripperSpec;
use mmgrasp_geometry::group::{NMS_ROTATION_DEG, NMS_TRANSLATION_M};
use mmgrasp_geometry::table_clearance::TableClearance;
use mmgrasp_geometry::views::{angle_of, approach_to_rotation, ViewGrid, DEPTHS_M, NUM_ANGLES};
use mmgrasp_geometry::{Grasp, GraspGroup, Point3, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::collision::CollisionCloud;
use crate::encoder::{EncoderConfig, PointTransformerUNet};
use crate::generation::{GenerationConfig, PointScores, SceneAwareGeneration, Seeds};
use crate::grasp_head::{CylinderGroups, GraspHeadConfig, GraspHeads, GraspPrediction};
use crate::hierarchy::{Hierarchy, NET_UNITS_PER_M};

mod second_look;
pub use second_look::{SECOND_LOOK_SEEDS, SECOND_LOOK_VIEWS};

/// Widest predicted opening, m.
pub const MAX_WIDTH_M: f64 = 0.1;

/// Approach views each seed is grouped along at inference: its best [`DEFAULT_VIEWS_PER_SEED`] by the
/// view head. Measured with the default model on test scenes 100-104 (40 frames): AP 29.2 with the best
/// view only, 31.2 with two, 32.1 with four (the heads' cost grows with it).
pub const DEFAULT_VIEWS_PER_SEED: usize = 2;

fn default_views_per_seed() -> usize {
    DEFAULT_VIEWS_PER_SEED
}

/// The geometric branch's configuration (serde, one per trained model).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeometricConfig {
    /// Encoder sizes.
    pub encoder: EncoderConfig,
    /// Generation sizes.
    pub generation: GenerationConfig,
    /// Head sizes.
    pub heads: GraspHeadConfig,
    /// Views per seed at inference (training groups each seed along its ground-truth view).
    #[serde(default = "default_views_per_seed")]
    pub views_per_seed: usize,
}

impl Default for GeometricConfig {
    fn default() -> Self {
        Self {
            encoder: EncoderConfig::default(),
            generation: GenerationConfig::default(),
            heads: GraspHeadConfig::default(),
            views_per_seed: DEFAULT_VIEWS_PER_SEED,
        }
    }
}

/// The head outputs of a forward pass on the host, for decoding.
pub struct DecodedCells {
    rot: Vec<Vec<f32>>,
    score: Vec<Vec<Vec<f32>>>,
    width: Vec<Vec<Vec<f32>>>,
}

impl DecodedCells {
    /// Copies the heads' outputs `[M, 12(, 4)]` off the device.
    pub fn new(fwd: &Forward) -> Result<Self> {
        Ok(Self {
            rot: candle_nn::ops::softmax(&fwd.grasps.angle_logits, 1)?.to_vec2()?,
            score: fwd.grasps.score.to_vec3()?,
            width: fwd.grasps.width.to_vec3()?,
        })
    }

    /// The decoded (angle, depth) cell of row `m`: the one with the highest predicted score, weighted
    /// by the rotation head's probability of its angle (the rotation classifier alone is a hard target:
    /// a seed has ~4 valid bins of 12 in the labels).
    pub fn cell(&self, m: usize) -> (usize, usize) {
        self.cell_where(m, |_, _| true)
            .expect("every row has at least one cell")
    }

    /// The best cell of row `m` (as [`Self::cell`]) among those `admissible(angle, depth)` accepts.
    pub fn cell_where(
        &self,
        m: usize,
        admissible: impl Fn(usize, usize) -> bool,
    ) -> Option<(usize, usize)> {
        let mut best: Option<(usize, usize, f32)> = None;
        for (k, row) in self.score[m].iter().enumerate().take(NUM_ANGLES) {
            for (d, &s) in row.iter().enumerate() {
                let v = s * (0.5 + self.rot[m][k]);
                if best.is_none_or(|b| v > b.2) && admissible(k, d) {
                    best = Some((k, d, v));
                }
            }
        }
        best.map(|(k, d, _)| (k, d))
    }

    /// Row `m`'s best cell (as [`Self::cell`]) whose grasp `grasp_of(cell)` `passes`, with that
    /// grasp and true; the best cell's grasp and false when no cell passes.
    pub fn best_passing(
        &self,
        m: usize,
        grasp_of: impl Fn((usize, usize)) -> Grasp,
        passes: impl Fn(&Grasp) -> bool,
    ) -> (Grasp, bool) {
        let best = grasp_of(self.cell(m));
        if passes(&best) {
            return (best, true);
        }
        self.cell_where(m, |k, d| passes(&grasp_of((k, d))))
            .map_or((best, false), |cell| (grasp_of(cell), true))
    }
}

/// A test a grasp's cell must pass to be chosen for its row (e.g. the fingers clear the table).
pub type Clears<'a> = &'a (dyn Fn(&Grasp) -> bool + Sync);

/// A caller's own test of a candidate (same frame as the grasps): e.g. a robot's motion planner.
#[derive(Clone, Copy)]
pub struct Feasible<'a>(pub &'a dyn Fn(&Grasp) -> bool);

impl std::fmt::Debug for Feasible<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Feasible(..)")
    }
}

/// How a row's (angle, depth) cell is chosen against the gripper's collision check.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum CellChoice {
    /// The best cell that clears the table, then checked: a row whose cell collides is dropped.
    ClearThenCheck,
    /// The best cell that passes both. For a second look only: on the first pass this swapped
    /// many good grasps for poorer ones (in the simulation, success in one action 47 → 40 of
    /// 100, docs/simulation.md).
    BestPassing,
}

/// What a candidate must pass besides NMS.
#[derive(Debug, Clone, Copy, Default)]
pub struct CandidateChecks<'a> {
    /// The gripper check against these points (same frame as the grasps).
    pub collision_cloud: Option<&'a [Point3<f64>]>,
    /// The open fingers clear the table: a row whose best (angle, depth) cell does not takes its
    /// best cell that does (a shallower depth, another angle); a row with none is dropped. (A
    /// second look takes the best cell that passes the collision check too.)
    pub clearance: Option<TableClearance>,
    /// Applied after NMS, best first, so it costs one call per surviving candidate.
    pub feasible: Option<Feasible<'a>>,
}

/// The `n` best views of each row of `scores` `[M, V]`, best first: `[M][n]`.
fn top_views(scores: &Tensor, n: usize) -> Result<Vec<Vec<usize>>> {
    let order: Vec<Vec<u32>> = scores.arg_sort_last_dim(false)?.to_vec2()?;
    Ok(order
        .into_iter()
        .map(|o| o.into_iter().take(n).map(|v| v as usize).collect())
        .collect())
}

/// Ground truth that replaces the branch's own choices during training (teacher forcing).
#[derive(Debug, Clone)]
pub struct Teacher {
    /// Seed indices into the cloud.
    pub seeds: Vec<usize>,
    /// The approach of each seed (unit, camera frame).
    pub approaches: Vec<Vector3<f64>>,
    /// Per seed: group it along the branch's own best view instead of `approaches` (so the heads
    /// also learn to score the views inference picks; empty = none).
    pub own_view: Vec<bool>,
}

/// Everything one forward pass produces.
#[derive(Debug, Clone)]
pub struct Forward {
    /// Per-point objectness and graspness.
    pub points: PointScores,
    /// The encoder's per-point features `[N, C]` (eq. 9), kept for a second look at chosen seeds.
    pub point_features: Tensor,
    /// Seeds, their fused features and view scores; at inference each seed appears once per view it
    /// was grouped along (rows aligned with `approaches` and the head outputs).
    pub seeds: Seeds,
    /// The approach each row was grouped along (unit, camera frame).
    pub approaches: Vec<Vector3<f64>>,
    /// Head outputs.
    pub grasps: GraspPrediction,
}

/// Encoder, generation and heads. Checkpoint prefixes: `encoder`, `generation`, `heads`.
#[derive(Debug, Clone)]
pub struct GeometricBranch {
    /// The configuration it was built from.
    pub cfg: GeometricConfig,
    encoder: PointTransformerUNet,
    generation: SceneAwareGeneration,
    heads: GraspHeads,
    grid: ViewGrid,
}

impl GeometricBranch {
    /// The same branch (shared parameters) choosing `seeds` seeds per scene at inference.
    pub fn with_seeds(&self, seeds: usize) -> Self {
        let mut b = self.clone();
        b.cfg.generation.seeds = seeds;
        b.generation = self.generation.with_seeds(seeds);
        b
    }

    /// Creates (or loads, with a checkpoint-backed `vb`) the parameters.
    pub fn load(vb: VarBuilder, cfg: &GeometricConfig) -> Result<Self> {
        Ok(Self {
            cfg: cfg.clone(),
            encoder: PointTransformerUNet::load(vb.pp("encoder"), &cfg.encoder)?,
            generation: SceneAwareGeneration::load(vb.pp("generation"), &cfg.generation)?,
            heads: GraspHeads::load(vb.pp("heads"), &cfg.heads)?,
            grid: ViewGrid::default(),
        })
    }

    /// The heads (for the manifold loss).
    pub fn heads(&self) -> &GraspHeads {
        &self.heads
    }

    /// Runs the branch on a cloud (camera frame, m). `teacher` overrides the seeds and their approaches
    /// (training); `None` uses eq. 10 and the view head's best `views_per_seed` views.
    pub fn forward(
        &self,
        points: &[Point3<f64>],
        teacher: Option<&Teacher>,
        device: &Device,
    ) -> Result<Forward> {
        let h = Hierarchy::build(
            points,
            &self.cfg.encoder.strides,
            self.cfg.encoder.k,
            device,
        )?;
        let centre =
            points.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / points.len().max(1) as f64;
        // Input features: coordinates relative to the cloud centre, cm.
        let rel: Vec<f32> = points
            .iter()
            .flat_map(|p| {
                (p.coords - centre)
                    .iter()
                    .map(|v| (v * NET_UNITS_PER_M) as f32)
                    .collect::<Vec<_>>()
            })
            .collect();
        let feats = self
            .encoder
            .forward(&h, &Tensor::from_vec(rel, (points.len(), 3), device)?)?;
        let (scores, mut seeds) =
            self.generation
                .forward(points, &feats, teacher.map(|t| t.seeds.as_slice()))?;
        let approaches = match teacher {
            Some(t) if t.own_view.iter().any(|&o| o) => {
                let best = top_views(&seeds.view_scores, 1)?;
                t.approaches
                    .iter()
                    .enumerate()
                    .map(|(m, a)| {
                        if t.own_view.get(m).copied().unwrap_or(false) {
                            -self.grid.views()[best[m][0]]
                        } else {
                            *a
                        }
                    })
                    .collect()
            }
            Some(t) => t.approaches.clone(),
            None => {
                let (rows, approaches) = self.along_best_views(seeds, self.cfg.views_per_seed)?;
                seeds = rows;
                approaches
            }
        };
        self.heads_on(points, scores, feats, seeds, approaches)
    }

    /// The heads on each seed row grouped along its approach: the rest of a [`Forward`].
    fn heads_on(
        &self,
        points: &[Point3<f64>],
        scores: PointScores,
        point_features: Tensor,
        seeds: Seeds,
        approaches: Vec<Vector3<f64>>,
    ) -> Result<Forward> {
        let device = point_features.device();
        let groups =
            CylinderGroups::build(points, &seeds.indices, &approaches, &self.cfg.heads, device)?;
        let grasps = self.heads.forward(&seeds.features, &groups)?;
        Ok(Forward {
            points: scores,
            point_features,
            seeds,
            approaches,
            grasps,
        })
    }

    /// Each seed once per one of its `n` best views (rows of the heads) and those views'
    /// approaches (unit, camera frame; against the view direction).
    fn along_best_views(&self, seeds: Seeds, n: usize) -> Result<(Seeds, Vec<Vector3<f64>>)> {
        let top = top_views(&seeds.view_scores, n.max(1))?;
        let rows: Vec<u32> = (0..top.len())
            .flat_map(|m| std::iter::repeat_n(m as u32, top[m].len()))
            .collect();
        let idx = Tensor::from_vec(rows.clone(), rows.len(), seeds.features.device())?;
        let expanded = Seeds {
            indices: rows.iter().map(|&m| seeds.indices[m as usize]).collect(),
            features: seeds.features.index_select(&idx, 0)?,
            view_scores: seeds.view_scores.index_select(&idx, 0)?,
        };
        let approaches = top
            .iter()
            .flatten()
            .map(|&v| -self.grid.views()[v])
            .collect();
        Ok((expanded, approaches))
    }

    /// Per row of a forward pass its decoded grasp (camera frame): the cell of [`DecodedCells`], its
    /// width and score. No NMS.
    pub fn decode_rows(&self, points: &[Point3<f64>], fwd: &Forward) -> Result<GraspGroup> {
        Ok(self
            .decode_rows_checked(points, fwd, None, None, CellChoice::ClearThenCheck)?
            .0)
    }

    /// [`Self::decode_rows`], each row's cell the best whose grasp passes `clearance`, and with
    /// [`CellChoice::BestPassing`] the gripper check against `collision` too (otherwise that
    /// cell is then checked against it); beside the rows, whether each passes every check given
    /// (a row with no cell that does keeps its best cell).
    fn decode_rows_checked(
        &self,
        points: &[Point3<f64>],
        fwd: &Forward,
        clearance: Option<Clears>,
        collision: Option<&CollisionCloud>,
        choice: CellChoice,
    ) -> Result<(GraspGroup, Vec<bool>)> {
        let out = DecodedCells::new(fwd)?;
        let grasp = |m: usize, seed: usize, a: &Vector3<f64>, (k, d): (usize, usize)| {
            let r = approach_to_rotation(a, angle_of(k));
            let w = f64::from(out.width[m][k][d]).clamp(0.0, MAX_WIDTH_M);
            Grasp::new(r, points[seed], w, DEPTHS_M[d]).with_score(f64::from(out.score[m][k][d]))
        };
        let (grasps, passing) = fwd
            .seeds
            .indices
            .par_iter()
            .zip(&fwd.approaches)
            .enumerate()
            .map(|(m, (&seed, a))| {
                let near = collision.map(|c| c.near(&points[seed]));
                let clears = |g: &Grasp| clearance.is_none_or(|c| c(g));
                let free = |g: &Grasp| {
                    collision.is_none_or(|c| c.passes(g, near.as_deref().unwrap_or(&[])))
                };
                let grasp_of = |cell| grasp(m, seed, a, cell);
                match choice {
                    CellChoice::BestPassing => {
                        out.best_passing(m, grasp_of, |g| clears(g) && free(g))
                    }
                    CellChoice::ClearThenCheck => {
                        let (g, ok) = out.best_passing(m, grasp_of, clears);
                        (g, ok && free(&g))
                    }
                }
            })
            .unzip();
        Ok((GraspGroup::new(grasps), passing))
    }

    /// [`Self::decode_rows`], each row's cell the best whose grasp `clears` (e.g. the table); rows
    /// with no such cell are dropped. No NMS.
    pub fn decode_rows_clearing(
        &self,
        points: &[Point3<f64>],
        fwd: &Forward,
        clears: Clears,
    ) -> Result<GraspGroup> {
        let (rows, passing) =
            self.decode_rows_checked(points, fwd, Some(clears), None, CellChoice::ClearThenCheck)?;
        Ok(GraspGroup::new(
            rows.grasps
                .into_iter()
                .zip(passing)
                .filter_map(|(g, p)| p.then_some(g))
                .collect(),
        ))
    }

    /// Decodes a forward pass into grasps (camera frame): [`Self::decode_rows`], then NMS.
    pub fn decode(&self, points: &[Point3<f64>], fwd: &Forward) -> Result<GraspGroup> {
        Ok(self
            .decode_rows(points, fwd)?
            .nms(NMS_TRANSLATION_M, NMS_ROTATION_DEG.to_radians()))
    }

    /// The `k` best grasps after NMS (of those that pass `checks`) with the features of the rows
    /// they came from (the fused seed feature and the per-radius group features, concatenated):
    /// the candidates the semantic branch chooses from (Sec. III-A, "K geometry-aware grasp
    /// candidates").
    pub fn candidates(
        &self,
        points: &[Point3<f64>],
        fwd: &Forward,
        k: usize,
        checks: &CandidateChecks,
    ) -> Result<Candidates> {
        let (rows, mut kept) =
            self.candidate_pool(points, fwd, checks, CellChoice::ClearThenCheck)?;
        kept.truncate(k);
        self.candidate_rows(fwd, &rows, &kept)
    }

    /// Candidates on every group (object): the best `per_group` of each group `group_of` assigns
    /// (after the collision check and NMS, as [`Self::candidates`]), then the best of the rest up to
    /// `k` in all; more than `k` when the groups need them. Best first. The global top `k` alone can
    /// leave an object without any candidate, and then no policy could choose it.
    pub fn candidates_per_group(
        &self,
        points: &[Point3<f64>],
        fwd: &Forward,
        k: usize,
        per_group: usize,
        group_of: impl Fn(&Grasp) -> Option<usize>,
        checks: &CandidateChecks,
    ) -> Result<Candidates> {
        let (rows, pool) = self.candidate_pool(points, fwd, checks, CellChoice::ClearThenCheck)?;
        let mut taken = vec![false; pool.len()];
        let mut per: std::collections::HashMap<usize, usize> = Default::default();
        for (j, &i) in pool.iter().enumerate() {
            if let Some(g) = group_of(&rows.grasps[i]) {
                let n = per.entry(g).or_default();
                if *n < per_group {
                    *n += 1;
                    taken[j] = true;
                }
            }
        }
        let mut room = k.saturating_sub(taken.iter().filter(|t| **t).count());
        for t in taken.iter_mut().filter(|t| !**t) {
            if room == 0 {
                break;
            }
            *t = true;
            room -= 1;
        }
        let kept: Vec<usize> = pool
            .iter()
            .zip(&taken)
            .filter_map(|(&i, &t)| t.then_some(i))
            .collect();
        self.candidate_rows(fwd, &rows, &kept)
    }

    /// Every decoded row (cells chosen by `choice`) and, best first, the rows that pass `checks`
    /// and NMS.
    fn candidate_pool(
        &self,
        points: &[Point3<f64>],
        fwd: &Forward,
        checks: &CandidateChecks,
        choice: CellChoice,
    ) -> Result<(GraspGroup, Vec<usize>)> {
        let collision = checks
            .collision_cloud
            .map(|c| CollisionCloud::new(c, GripperSpec::default()));
        let table = checks.clearance.map(|c| move |g: &Grasp| c.clears(g));
        let (rows, passing) = self.decode_rows_checked(
            points,
            fwd,
            table.as_ref().map(|c| c as Clears),
            collision.as_ref(),
            choice,
        )?;
        let free: Vec<usize> = (0..rows.len()).filter(|&i| passing[i]).collect();
        let kept: Vec<usize> = GraspGroup::new(free.iter().map(|&i| rows.grasps[i]).collect())
            .nms_indices(NMS_TRANSLATION_M, NMS_ROTATION_DEG.to_radians())
            .into_iter()
            .map(|j| free[j])
            .filter(|&i| checks.feasible.is_none_or(|f| (f.0)(&rows.grasps[i])))
            .collect();
        Ok((rows, kept))
    }

    /// The candidates of rows `kept` of `rows`, with their features.
    fn candidate_rows(
        &self,
        fwd: &Forward,
        rows: &GraspGroup,
        kept: &[usize],
    ) -> Result<Candidates> {
        let mut parts = vec![fwd.seeds.features.clone()];
        parts.extend(fwd.grasps.scale_features.iter().cloned());
        let all = Tensor::cat(&parts, 1)?;
        let idx = Tensor::from_vec(
            kept.iter().map(|&i| i as u32).collect::<Vec<_>>(),
            kept.len(),
            all.device(),
        )?;
        Ok(Candidates {
            grasps: GraspGroup::new(kept.iter().map(|&i| rows.grasps[i]).collect()),
            features: all.index_select(&idx, 0)?,
        })
    }

    /// Width of [`Candidates::features`].
    pub fn candidate_channels(&self) -> usize {
        self.cfg.generation.channels + self.cfg.heads.radii.len() * self.cfg.heads.group_channels
    }
}

/// Grasp candidates of the geometric branch for the semantic branch.
#[derive(Debug, Clone)]
pub struct Candidates {
    /// Best first, camera frame.
    pub grasps: GraspGroup,
    /// One row per grasp, `[K, candidate_channels]`.
    pub features: Tensor,
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use candle_nn::VarMap;

    #[test]
    fn a_row_whose_best_cell_fails_takes_its_best_cell_that_passes() {
        // One row: every angle equally likely; the deepest cell of angle 3 scores best, then
        // the shallowest of angle 7, then the rest.
        let mut score = vec![vec![0.1f32; DEPTHS_M.len()]; NUM_ANGLES];
        score[3][DEPTHS_M.len() - 1] = 0.9;
        score[7][0] = 0.6;
        let cells = DecodedCells {
            rot: vec![vec![1.0 / NUM_ANGLES as f32; NUM_ANGLES]],
            score: vec![score],
            width: vec![vec![vec![0.05; DEPTHS_M.len()]; NUM_ANGLES]],
        };
        let grasp_of = |(k, d): (usize, usize)| {
            Grasp::new(
                approach_to_rotation(&Vector3::z(), angle_of(k)),
                Point3::origin(),
                0.05,
                DEPTHS_M[d],
            )
        };
        let deepest = DEPTHS_M[DEPTHS_M.len() - 1];
        let (g, ok) = cells.best_passing(0, grasp_of, |_| true);
        assert!(ok && g.depth == deepest);
        // The deep cell collides (say): the next best that passes is angle 7's shallow cell.
        let (g, ok) = cells.best_passing(0, grasp_of, |g| g.depth < deepest);
        assert!(ok);
        assert_eq!(g, grasp_of((7, 0)));
        // Nothing passes: the best cell, flagged.
        let (g, ok) = cells.best_passing(0, grasp_of, |_| false);
        assert!(!ok && g.depth == deepest);
    }

    pub fn tiny_config() -> GeometricConfig {
        GeometricConfig {
            encoder: EncoderConfig {
                in_channels: 3,
                channels: vec![8, 16],
                k: 6,
                strides: vec![4],
                shared_dim: 4,
            },
            generation: GenerationConfig {
                channels: 8,
                seeds: 16,
                primitive_radius: 0.01,
                scene_aware: true,
            },
            heads: GraspHeadConfig {
                channels: 8,
                group_channels: 8,
                radii: vec![0.01, 0.02],
                samples: 6,
                manifold_dim: 4,
                ..GraspHeadConfig::default()
            },
            ..GeometricConfig::default()
        }
    }

    /// An untrained [`tiny_config`] branch, seed 0.
    pub fn tiny_branch(map: &VarMap, dev: &Device) -> GeometricBranch {
        GeometricBranch::load(
            crate::seeded::seeded_var_builder(map, 0, dev),
            &tiny_config(),
        )
        .unwrap()
    }

    /// A 6 cm square patch of 400 points 0.5 m in front of the camera.
    fn flat_patch() -> Vec<Point3<f64>> {
        (0..400)
            .map(|i| Point3::new((i % 20) as f64 * 0.003, (i / 20) as f64 * 0.003, 0.5))
            .collect()
    }

    #[test]
    fn more_seeds_at_inference_and_rows_that_clear() {
        let dev = Device::Cpu;
        let map = VarMap::new();
        let net = tiny_branch(&map, &dev);
        let pts = flat_patch();
        let rows = |n: &GeometricBranch| n.forward(&pts, None, &dev).unwrap().seeds.indices.len();
        let wide = net.with_seeds(48);
        assert_eq!(wide.cfg.generation.seeds, 48);
        assert!(
            rows(&wide) > rows(&net),
            "{} vs {}",
            rows(&wide),
            rows(&net)
        );
        // The same parameters: the same rows for the same seed count.
        assert_eq!(rows(&net.with_seeds(16)), rows(&net));
        // Rows that clear a test keep their cell or take their best cell that passes; the others
        // are dropped. Passing everything is plain decoding.
        let fwd = net.forward(&pts, None, &dev).unwrap();
        let all = net.decode_rows(&pts, &fwd).unwrap();
        let every = net.decode_rows_clearing(&pts, &fwd, &|_| true).unwrap();
        assert_eq!(every.grasps, all.grasps);
        let shallow = |g: &Grasp| g.depth < 0.025;
        let cleared = net.decode_rows_clearing(&pts, &fwd, &shallow).unwrap();
        assert!(cleared.grasps.iter().all(shallow));
        assert_eq!(cleared.len(), all.len(), "every row has a shallow cell");
        assert!(net
            .decode_rows_clearing(&pts, &fwd, &|_| false)
            .unwrap()
            .is_empty());
    }

    #[test]
    fn untrained_branch_runs_end_to_end_to_grasps() {
        let dev = Device::Cpu;
        let map = VarMap::new();
        let net = tiny_branch(&map, &dev);
        let pts = flat_patch();
        let fwd = net.forward(&pts, None, &dev).unwrap();
        // At most M seeds (each along views_per_seed views), all among the points the objectness head calls foreground (if any is).
        let m = fwd.seeds.indices.len();
        assert!((1..=16 * DEFAULT_VIEWS_PER_SEED).contains(&m), "{m} rows");
        assert_eq!(m % DEFAULT_VIEWS_PER_SEED, 0);
        assert_eq!(fwd.approaches.len(), m);
        // The rows of one seed follow its views from the best down, all different.
        for r in fwd.approaches.chunks(DEFAULT_VIEWS_PER_SEED) {
            assert!((r[0] - r[1]).norm() > 1e-6);
        }
        let p_obj: Vec<f32> = candle_nn::ops::softmax(&fwd.points.objectness, 1)
            .unwrap()
            .narrow(1, 1, 1)
            .unwrap()
            .squeeze(1)
            .unwrap()
            .to_vec1()
            .unwrap();
        if p_obj
            .iter()
            .any(|&p| p > crate::generation::FOREGROUND_PROB)
        {
            assert!(fwd
                .seeds
                .indices
                .iter()
                .all(|&i| p_obj[i] > crate::generation::FOREGROUND_PROB));
        }
        let g = net.decode(&pts, &fwd).unwrap();
        assert!(!g.is_empty() && g.len() <= 16 * DEFAULT_VIEWS_PER_SEED);
        assert!(g
            .grasps
            .iter()
            .all(|g| g.width >= 0.0 && g.width <= MAX_WIDTH_M && g.is_finite()));
        // Candidates: the best `k` of the same decoding, one feature row each.
        let c = net
            .candidates(&pts, &fwd, 5, &CandidateChecks::default())
            .unwrap();
        assert_eq!(c.grasps.len(), g.len().min(5));
        assert_eq!(
            c.features.dims(),
            &[c.grasps.len(), net.candidate_channels()]
        );
        assert_eq!(c.grasps.grasps[..], g.grasps[..c.grasps.len()]);
        // Per group: the worst-scored candidates' group still gets its best, beside the top one.
        let worst = g.grasps.last().unwrap().translation;
        let group = |x: &Grasp| Some(usize::from(x.translation == worst));
        let p = net
            .candidates_per_group(&pts, &fwd, 1, 1, group, &CandidateChecks::default())
            .unwrap();
        let groups = |gs: &[Grasp]| {
            gs.iter()
                .filter_map(group)
                .collect::<std::collections::BTreeSet<_>>()
        };
        if groups(&g.grasps).len() == 2 {
            assert_eq!(p.grasps.len(), 2, "one from each group although k = 1");
            assert_eq!(p.grasps.grasps[0], g.grasps[0], "best first");
            assert_eq!(groups(&p.grasps.grasps).len(), 2);
            assert_eq!(p.features.dims()[0], 2);
        }
        // A table 2.5 cm behind the points: every candidate's open fingers clear it, each with
        // its own feature row, and rows whose best cell reached the table were moved or dropped.
        let table = mmgrasp_geometry::workspace::Plane {
            normal: nalgebra::Unit::new_normalize(Vector3::new(0.0, 0.0, -1.0)),
            offset: -0.525,
        };
        let clearance = TableClearance::new(table);
        let checks = CandidateChecks {
            collision_cloud: None,
            clearance: Some(clearance),
            feasible: None,
        };
        let cleared = net.candidates(&pts, &fwd, usize::MAX, &checks).unwrap();
        assert!(cleared.grasps.grasps.iter().all(|x| clearance.clears(x)));
        assert_eq!(cleared.features.dims()[0], cleared.grasps.len());
        if g.grasps.iter().any(|x| !clearance.clears(x)) {
            assert_ne!(cleared.grasps.grasps, g.grasps);
        }
        // A caller's own test (a robot's planner): exactly the candidates that pass it, in order.
        let right = |x: &Grasp| x.translation.x > 0.0;
        let planned = net
            .candidates(
                &pts,
                &fwd,
                usize::MAX,
                &CandidateChecks {
                    feasible: Some(Feasible(&right)),
                    ..checks
                },
            )
            .unwrap();
        let want: Vec<Grasp> = cleared
            .grasps
            .grasps
            .iter()
            .copied()
            .filter(right)
            .collect();
        assert_eq!(planned.grasps.grasps, want);
        assert_eq!(planned.features.dims()[0], want.len());
    }
}
