//! Stage-1 losses: eq. 7 (rotation cross-entropy; smooth L1 for approach distance, width, score and,
//! weighted by λ_T, tolerance), the seed supervision the heads need (objectness, graspness, views), and
//! eq. 16's multi-manifold regulariser (eq. 17) with λ_hyp and λ_sph.

use candle_core::{DType, Device, Result, Tensor, D};
use candle_nn::loss::cross_entropy;
use mmgrasp_geometry::views::{DEPTHS_M, NUM_ANGLES, NUM_VIEWS};
use serde::{Deserialize, Serialize};

use crate::model::{Forward, GeometricBranch};
use crate::targets::{Sample, SampleReader};

/// How label grasps become head targets. Both keep eq. 7's terms; `docs/supervision.md` compares
/// them with GraspNet-baseline / GSNet and with the seed paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Supervision {
    /// The first design: view targets are the best label score along each view; every seed is
    /// grouped along its label-best view; widths regressed in decimetres; targets from the nearest
    /// label point within [`crate::targets::LABEL_MATCH_M`].
    #[default]
    Quality,
    /// GSNet's principles: view targets are the view graspness (fraction of collision-free cells
    /// holding at μ ≤ 0.6, per-seed normalised); scores on GSNet's log scale of μ; half the seeds are grouped along the branch's own best view, so
    /// the score head learns to rank the views inference will use; widths regressed in centimetres;
    /// teacher seeds only where a label point lies within [`GRASPNESS_SEED_MATCH_M`].
    Graspness,
}

/// Under [`Supervision::Graspness`], a point may be a teacher seed only if a label point of its
/// object lies this close, m (the labels' point spacing is ~1-2 cm; a grasp at 2 cm is another grasp).
pub const GRASPNESS_SEED_MATCH_M: f32 = 0.01;
/// Under [`Supervision::Graspness`], the share of seeds grouped along the branch's own best view.
pub const OWN_VIEW_SHARE: f64 = 0.5;

impl std::str::FromStr for Supervision {
    type Err = String;

    /// `quality` or `graspness`.
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "quality" => Ok(Self::Quality),
            "graspness" => Ok(Self::Graspness),
            _ => Err(format!(
                "unknown supervision {s:?}: quality (the first design) or graspness (GSNet's)"
            )),
        }
    }
}

impl Supervision {
    /// View targets by view graspness (GSNet) rather than by the best grasp along the view.
    pub fn views_by_fraction(self) -> bool {
        self == Self::Graspness
    }

    /// Score targets on GSNet's log scale of μ rather than 1.1 - μ.
    pub fn log_scores(self) -> bool {
        self == Self::Graspness
    }

    /// Width regression units per metre.
    fn width_units(self) -> f64 {
        match self {
            Self::Quality => 10.0,
            Self::Graspness => 100.0,
        }
    }

    /// Inverse temperature of L_reg^d's softmax over the predicted depth scores.
    fn depth_sharpness(self) -> f64 {
        match self {
            Self::Quality => 1.0,
            Self::Graspness => SCORE_UNITS,
        }
    }
}

/// Loss weights.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LossWeights {
    /// λ_T of eq. 7.
    pub tolerance: f64,
    /// λ_hyp of eq. 17.
    pub hyperbolic: f64,
    /// λ_sph of eq. 17.
    pub spherical: f64,
}

impl Default for LossWeights {
    /// The paper's best setting: λ_T = 0.1, λ_hyp = λ_sph = 0.05.
    fn default() -> Self {
        Self {
            tolerance: 0.1,
            hyperbolic: 0.05,
            spherical: 0.05,
        }
    }
}

/// The terms of one step, for logging.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct LossTerms {
    /// Everything, weighted.
    pub total: f32,
    /// Objectness cross-entropy.
    pub objectness: f32,
    /// Graspness smooth L1.
    pub graspness: f32,
    /// Approach-view score smooth L1.
    pub view: f32,
    /// L_cls^rot.
    pub rotation: f32,
    /// L_reg^d.
    pub depth: f32,
    /// L_reg^w.
    pub width: f32,
    /// L_reg^s.
    pub score: f32,
    /// L_reg^tol.
    pub tolerance: f32,
    /// L_reg (eq. 17).
    pub manifold: f32,
}

impl LossTerms {
    /// The mean of each term over `all`.
    pub fn mean(all: &[LossTerms]) -> LossTerms {
        let n = all.len().max(1) as f32;
        let mut m = LossTerms::default();
        for t in all {
            m.total += t.total / n;
            m.objectness += t.objectness / n;
            m.graspness += t.graspness / n;
            m.view += t.view / n;
            m.rotation += t.rotation / n;
            m.depth += t.depth / n;
            m.width += t.width / n;
            m.score += t.score / n;
            m.tolerance += t.tolerance / n;
            m.manifold += t.manifold / n;
        }
        m
    }
}

/// Scores (grasp and view quality, 1.1 - μ ∈ [0.1, 1]) are regressed in tenths: smooth L1 on raw
/// scores sits in its quadratic range, where a 0.1 error costs 0.005 and barely moves the heads.
pub const SCORE_UNITS: f64 = 10.0;

/// Smooth L1 (Huber with β = 1), elementwise: 0.5 d² for d < 1, d - 0.5 beyond.
pub fn smooth_l1(x: &Tensor, y: &Tensor) -> Result<Tensor> {
    let d = (x - y)?.abs()?;
    let q = d.clamp(0.0, 1.0)?;
    (q.sqr()? * 0.5)? + (d - q)?
}

fn masked_mean(x: &Tensor, mask: &Tensor) -> Result<Tensor> {
    let n = mask.sum_all()?.to_scalar::<f32>()?;
    if n <= 0.0 {
        return Tensor::zeros((), DType::F32, x.device());
    }
    (x * mask)?.sum_all()? / f64::from(n)
}

/// The Stage-1 loss of one forward pass against its sample (seeds grouped along `fwd.approaches`).
pub fn stage1_loss(
    net: &GeometricBranch,
    fwd: &Forward,
    sample: &Sample,
    reader: &SampleReader,
    w: &LossWeights,
    supervision: Supervision,
    device: &Device,
) -> Result<(Tensor, LossTerms)> {
    let n = sample.points.len();
    let obj_t: Vec<u32> = sample
        .owner
        .iter()
        .map(|o| u32::from(o.is_some()))
        .collect();
    let l_obj = cross_entropy(&fwd.points.objectness, &Tensor::from_vec(obj_t, n, device)?)?;
    let l_grasp = smooth_l1(
        &fwd.points.graspness,
        &Tensor::from_vec(sample.graspness.clone(), n, device)?,
    )?
    .mean_all()?;

    // Seeds with labels.
    let cells = NUM_ANGLES * DEPTHS_M.len();
    let (mut rows, mut views, mut score, mut width, mut tol, mut rot, mut rot_rows, mut depth_t) = (
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
    );
    let maps = reader.view_maps(sample);
    let wu = supervision.width_units() as f32;
    for (m, (&seed, a)) in fwd.seeds.indices.iter().zip(&fwd.approaches).enumerate() {
        let Some(t) = reader.seed_target(sample, seed, a, supervision.log_scores()) else {
            continue;
        };
        if let Some(v) = reader.view_target(sample, &maps, seed, supervision.views_by_fraction()) {
            views.push((m as u32, v));
        }
        let (best, bs) = (0..cells).fold((0, 0f32), |b, c| {
            if t.score[c] > b.1 {
                (c, t.score[c])
            } else {
                b
            }
        });
        if bs > 0.0 {
            rot.push((best / DEPTHS_M.len()) as u32);
            rot_rows.push(rows.len() as u32);
            depth_t.push(100.0 * DEPTHS_M[best % DEPTHS_M.len()] as f32);
        }
        rows.push(m as u32);
        score.extend(t.score);
        width.extend(t.width.iter().map(|x| wu * x));
        tol.extend(t.tolerance);
    }
    let zero = || Tensor::zeros((), DType::F32, device);
    let l_view = if views.is_empty() {
        zero()?
    } else {
        let k = views.len();
        let idx = Tensor::from_vec(views.iter().map(|v| v.0).collect::<Vec<_>>(), k, device)?;
        let tgt = Tensor::from_vec(
            views.into_iter().flat_map(|v| v.1).collect::<Vec<_>>(),
            (k, NUM_VIEWS),
            device,
        )?;
        smooth_l1(
            &(fwd.seeds.view_scores.index_select(&idx, 0)? * SCORE_UNITS)?,
            &(tgt * SCORE_UNITS)?,
        )?
        .mean_all()?
    };
    let (mut l_rot, mut l_depth, mut l_width, mut l_score, mut l_tol) =
        (zero()?, zero()?, zero()?, zero()?, zero()?);
    if !rows.is_empty() {
        let r = rows.len();
        let idx = Tensor::from_vec(rows, r, device)?;
        let pick = |t: &Tensor| -> Result<Tensor> { t.index_select(&idx, 0)?.reshape((r, cells)) };
        let (ps, pw, pt) = (
            pick(&fwd.grasps.score)?,
            pick(&fwd.grasps.width)?,
            pick(&fwd.grasps.tolerance)?,
        );
        let ts = Tensor::from_vec(score, (r, cells), device)?;
        let valid = ts.gt(0f32)?.to_dtype(DType::F32)?;
        l_score = smooth_l1(&(&ps * SCORE_UNITS)?, &(&ts * SCORE_UNITS)?)?.mean_all()?;
        l_width = masked_mean(
            &smooth_l1(
                &(pw * f64::from(wu))?,
                &Tensor::from_vec(width, (r, cells), device)?,
            )?,
            &valid,
        )?;
        l_tol = masked_mean(
            &smooth_l1(&pt, &Tensor::from_vec(tol, (r, cells), device)?)?,
            &valid,
        )?;
        if !rot.is_empty() {
            let k = rot.len();
            let ridx = Tensor::from_vec(rot_rows, k, device)?;
            let angle_logits = fwd
                .grasps
                .angle_logits
                .index_select(&idx, 0)?
                .index_select(&ridx, 0)?;
            let tgt = Tensor::from_vec(rot.clone(), k, device)?;
            l_rot = cross_entropy(&angle_logits, &tgt)?;
            // L_reg^d: the expected depth (cm) under the predicted scores at the target angle.
            let at_angle = ps
                .index_select(&ridx, 0)?
                .reshape((k, NUM_ANGLES, DEPTHS_M.len()))?;
            let onehot = Tensor::from_vec(
                rot.iter()
                    .flat_map(|&a| {
                        (0..NUM_ANGLES).map(move |i| if i == a as usize { 1f32 } else { 0.0 })
                    })
                    .collect::<Vec<_>>(),
                (k, NUM_ANGLES, 1),
                device,
            )?;
            let sel = at_angle.broadcast_mul(&onehot)?.sum(1)?; // [k, 4]
            let p = candle_nn::ops::softmax(&(sel * supervision.depth_sharpness())?, D::Minus1)?;
            let depths = Tensor::from_vec(
                DEPTHS_M
                    .iter()
                    .map(|d| 100.0 * *d as f32)
                    .collect::<Vec<_>>(),
                (1, DEPTHS_M.len()),
                device,
            )?;
            let expected = p.broadcast_mul(&depths)?.sum(D::Minus1)?;
            l_depth = smooth_l1(&expected, &Tensor::from_vec(depth_t, k, device)?)?.mean_all()?;
        }
    }
    let l_reg = net
        .heads()
        .manifold_loss(&fwd.grasps, w.hyperbolic, w.spherical)?;
    let l_grasp_eq7 = ((((&l_rot + &l_depth)? + &l_width)? + &l_score)? + (&l_tol * w.tolerance)?)?;
    let total = (((((&l_grasp_eq7 + &l_reg)? + &l_obj)? + &l_grasp)? + &l_view)?).clone();
    let s = |t: &Tensor| t.to_scalar::<f32>().unwrap_or(f32::NAN);
    let terms = LossTerms {
        total: s(&total),
        objectness: s(&l_obj),
        graspness: s(&l_grasp),
        view: s(&l_view),
        rotation: s(&l_rot),
        depth: s(&l_depth),
        width: s(&l_width),
        score: s(&l_score),
        tolerance: s(&l_tol),
        manifold: s(&l_reg),
    };
    Ok((total, terms))
}
