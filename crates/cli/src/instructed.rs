//! `mmgrasp predict --text`: the whole pipeline on one RGB-D frame: the built-in (or a given)
//! geometric branch proposes K candidates, the Stage-2 semantic branch grounds the instruction and
//! ranks them; the chosen grasp, the ranked candidates and the grounded object are printed, written
//! as a GraspNet `.npy` (chosen first) and drawn.

use std::path::Path;

use anyhow::{Context, Result};
use mmgrasp_data::image::RgbImage;
use mmgrasp_data::Intrinsics;
use mmgrasp_geometry::GraspGroup;
use mmgrasp_semantic::assets::ModelHome;
use mmgrasp_semantic::image_encoder::ImageEncoder;
use mmgrasp_semantic::pipeline::{FrameSettings, GroundedGrasps, Grounder};
use mmgrasp_semantic::stage2::Stage2Config;
use mmgrasp_semantic::text::TextEncoder;

use crate::model::TrainedModel;

/// The shipped Stage-2 model's configuration.
const POLICY_CONFIG: &[u8] = include_bytes!("../../../models/semantic/config.json");
/// The shipped Stage-2 model's weights.
const POLICY_WEIGHTS: &[u8] = include_bytes!("../../../models/semantic/model.safetensors");

/// Candidates drawn besides the chosen one.
const DRAWN: usize = 4;

/// Loads the pipeline: the geometric branch of `model` (default built in), the Stage-2 output
/// folder `policy` (config.json, model.safetensors; default built in), the encoders from the model
/// home.
pub fn load_grounder(model: Option<&Path>, policy: Option<&Path>) -> Result<Grounder> {
    grounder_for(&TrainedModel::load(model)?, policy)
}

/// The semantic pipeline on an already loaded geometric branch (shared, not loaded again: its
/// tensors are reference-counted), with the Stage-2 policy of `policy` (`None`: built in).
pub fn grounder_for(geometric: &TrainedModel, policy: Option<&Path>) -> Result<Grounder> {
    // The device the geometric branch runs on: its candidate features feed the policy.
    let device = mmgrasp_net::train::compute_device();
    let (cfg, weights): (Stage2Config, Vec<u8>) = match policy {
        None => (
            serde_json::from_slice(POLICY_CONFIG).context("the built-in Stage-2 configuration")?,
            POLICY_WEIGHTS.to_vec(),
        ),
        Some(dir) => {
            let c = dir.join("config.json");
            let w = dir.join("model.safetensors");
            (
                serde_json::from_slice(
                    &std::fs::read(&c).with_context(|| format!("reading {}", c.display()))?,
                )
                .with_context(|| format!("{}: not a Stage-2 configuration", c.display()))?,
                std::fs::read(&w).with_context(|| format!("reading {}", w.display()))?,
            )
        }
    };
    if cfg.model.candidate_channels != geometric.net.candidate_channels() {
        anyhow::bail!(
            "the Stage-2 model expects candidate features {} wide, {} gives {}: train Stage 2 on this geometric branch",
            cfg.model.candidate_channels,
            geometric.source,
            geometric.net.candidate_channels()
        );
    }
    let vb = candle_nn::VarBuilder::from_buffered_safetensors(
        weights,
        candle_core::DType::F32,
        &device,
    )?;
    let policy = mmgrasp_semantic::branch::SemanticBranch::load(vb, &cfg.model)
        .context("the Stage-2 weights do not fit their configuration")?;
    let home = ModelHome::from_env();
    Ok(Grounder {
        settings: FrameSettings {
            candidates: cfg.model.candidates,
            points: geometric.points,
            seeds: None,
            image_size: mmgrasp_semantic::samples::IMAGE_INPUT,
            seed: 0,
            colour_split: cfg.model.reasoner.as_ref().and_then(|r| r.colour_split),
            // Both measured in the simulation only (`mmgrasp sim` turns them on): predict and
            // serve return the geometric branch's grasps as they are, in the order's own ranking.
            square_up: false,
            execution_risks: false,
        },
        text: TextEncoder::load(&home.text_model(), &device)?,
        image: ImageEncoder::load(&home.image_model(), &device)?,
        geometric: geometric.net.clone(),
        policy,
        device,
        order: Default::default(),
        exclusivity: false,
        relations_by_parts: true,
        nearest_names: true,
        name_vectors: Default::default(),
        colours: true,
        training_verbs: true,
    })
}

/// The warning of a [`GroundedGrasps::doubtful`] answer (CLI and HTTP).
pub fn doubt(g: &GroundedGrasps, instruction: &str) -> String {
    format!(
        "the instruction models doubt that any object in view fits {instruction:?} (probability of none {:.2}): the object may be absent, or of a kind they never learned; check the chosen object before executing",
        g.none_probability.unwrap_or(1.0)
    )
}

/// A warning when an unfamiliar name was answered by its second nearest category: the nearest
/// one found nothing, so the object grasped is what the phrase's second meaning names.
pub fn second_meaning(n: &mmgrasp_semantic::nearest_name::NearestName) -> Option<String> {
    let s = n.second.as_ref().filter(|s| s.used)?;
    Some(format!(
        "{:?} is no training name and no {} (its nearest, similarity {:.2}) was found; answered as a {} (similarity {:.2})",
        n.phrase, n.label, n.similarity, s.label, s.similarity
    ))
}

/// Prints the result of an instructed prediction.
pub fn print_grounded(g: &GroundedGrasps, instruction: &str) {
    if !g.unknown_words.is_empty() {
        println!(
            "warning: the text encoder does not know {:?} (split into word pieces)",
            g.unknown_words
        );
    }
    if g.nothing_to_ground {
        println!(
            "{instruction:?} → not found: it names no object, class, use, colour or shape the instruction models know; no grasp chosen"
        );
        return;
    }
    if g.not_found {
        println!(
            "{instruction:?} → not found: no object in view fits it (probability of none {:.2}); no grasp chosen",
            g.none_probability.unwrap_or(1.0)
        );
        return;
    }
    if g.doubtful() {
        println!("warning: {}", doubt(g, instruction));
    }
    if let Some(w) = g.nearest_name.as_ref().and_then(second_meaning) {
        println!("warning: {w}");
    }
    let Some(best) = g.chosen() else {
        println!("no grasp candidate in this scene");
        return;
    };
    match g.grounded_object() {
        Some(b) => println!(
            "{instruction:?} → object at ({:.3}, {:.3}, {:.3}) m (camera frame), image box [{:.0}, {:.0}, {:.0}, {:.0}] px, of {} objects found",
            b.centroid.x, b.centroid.y, b.centroid.z, b.image[0], b.image[1], b.image[2], b.image[3], g.boxes.len()
        ),
        None => println!(
            "{instruction:?} → a grasp outside the {} object boxes found",
            g.boxes.len()
        ),
    }
    let q = mmgrasp_geometry::UnitQuaternion::from_matrix(&best.grasp.rotation);
    let t = best.grasp.translation;
    println!(
        "chosen grasp (camera frame, m): at ({:.3}, {:.3}, {:.3}), quaternion (x, y, z, w) = ({:.3}, {:.3}, {:.3}, {:.3}), width {:.3} m, probability {:.2}",
        t.x, t.y, t.z, q.i, q.j, q.k, q.w, best.grasp.width, best.probability
    );
    println!("rank  policy p  geometric rank  score  object  centre (m)");
    for (i, r) in g.ranked.iter().enumerate() {
        let t = r.grasp.translation;
        println!(
            "{i:>4}  {:>8.3}  {:>14}  {:>5.3}  {:>6}  ({:.3}, {:.3}, {:.3})",
            r.probability,
            r.geometric_rank,
            r.grasp.score,
            r.object.map_or("-".into(), |o| o.to_string()),
            t.x,
            t.y,
            t.z
        );
    }
}

/// Writes the ranked candidates (chosen first) as a GraspNet `.npy`, their policy probability as
/// the score column.
pub fn write_ranked(g: &GroundedGrasps, out: &Path) -> Result<()> {
    let group = GraspGroup::new(
        g.ranked
            .iter()
            .map(|r| r.grasp.with_score(r.probability))
            .collect(),
    );
    group.write_npy(out)?;
    Ok(())
}

/// Draws the grounded object's box (green), the chosen grasp (yellow) and the next candidates
/// (blue) on the image.
pub fn draw_grounded(g: &GroundedGrasps, rgb: &RgbImage, k: &Intrinsics, out: &Path) -> Result<()> {
    let rects: Vec<([f64; 4], [u8; 3])> = g
        .grounded_object()
        .map(|b| (b.image, [40, 230, 60]))
        .into_iter()
        .collect();
    let grasps: Vec<_> = g
        .ranked
        .iter()
        .take(DRAWN + 1)
        .enumerate()
        .map(|(i, r)| (r.grasp, if i == 0 { [255, 230, 0] } else { [0, 200, 255] }))
        .collect();
    crate::show::draw_on_image(rgb, k, &rects, &grasps, out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_name_answered_by_its_second_meaning_is_warned_of() {
        use mmgrasp_semantic::nearest_name::{NearestName, SecondName};
        let mut n = NearestName {
            phrase: "dish".into(),
            name: "dinner plate".into(),
            label: "plate".into(),
            similarity: 0.62,
            second: None,
        };
        assert_eq!(second_meaning(&n), None);
        let bowl = |used| SecondName {
            label: "bowl".into(),
            similarity: 0.52,
            used,
        };
        n.second = Some(bowl(false));
        assert_eq!(second_meaning(&n), None);
        n.second = Some(bowl(true));
        let w = second_meaning(&n).unwrap();
        assert!(
            w.contains("\"dish\"") && w.contains("no plate") && w.contains("as a bowl"),
            "{w}"
        );
    }
}
