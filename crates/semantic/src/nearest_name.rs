//! A name the reasoner never read, asked again by the nearest name it did read: "hand me the
//! saucer" is also asked as "give me the plate" when the text encoder puts "saucer" nearest a
//! plate's training name, and the two answers are joined: the boxes by their product, "none" as
//! the nearest name's answer says ([`with_nearest`]).
//!
//! Why: the reasoner reads training names well and their synonyms badly (held-out names on the
//! test scenes, 2026-12-22: "saucer" 16 %, "carton" 28 %, "tin can" 42 %, against 71-77 % for
//! their training labels); it matched the training tokens more than their meaning. The sentence
//! embedding of all-MiniLM-L6-v2 was trained for exactly that similarity, so the meaning is used
//! where it is strong, and the reasoner where it is.

use mmgrasp_synth::instructions::{name_phrase, training_synonyms};
use mmgrasp_synth::objects::{Category, PALETTE};
use serde::{Deserialize, Serialize};

use crate::asking::{reweighted, Asking};
use crate::Result;

/// The template the nearest category is asked by ("give me the plate").
pub const NAME_TEMPLATE: &str = "give me the";

/// A phrase is asked again only when it is at least this similar (cosine of the sentence
/// embeddings) to a training name: the median, over the training synonyms, of the similarity to
/// the most similar label of another category (0.26-0.65, median 0.39), so that a word is taken
/// for a name only when it is closer to it than a synonym typically is to a wrong category.
/// ("hammer" and "drill" are 0.38 from their nearest names, cup and box.)
pub const MIN_SIMILARITY: f32 = 0.39;

/// The rule as applied to one answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NearestName {
    /// The instruction's phrase without its colour words ("saucer"; [`uncoloured`]).
    pub phrase: String,
    /// The training name nearest it ("platter") and its category's label, asked ("plate").
    pub name: String,
    pub label: String,
    /// Their cosine similarity.
    pub similarity: f32,
}

/// Every training name: each `known` category's label and training synonyms (`known`: the
/// categories the reasoner read, [`crate::branch::SemanticConfig::named_categories`]).
pub fn training_names(known: &[Category]) -> Vec<(Category, &'static str)> {
    known
        .iter()
        .flat_map(|&c| {
            std::iter::once((c, c.label())).chain(training_synonyms(c).iter().map(move |s| (c, *s)))
        })
        .collect()
}

/// `phrase` without its palette colour words ("orange pen" → "pen"): the colour is asked by
/// itself ([`crate::colours`]), and left in it pulls the sentence embedding towards things of
/// that colour ("orange pen" is nearest "lemon"). None when nothing else is left.
pub fn uncoloured(phrase: &str) -> Option<String> {
    let words: Vec<&str> = phrase
        .split_whitespace()
        .filter(|w| !PALETTE.iter().any(|(c, _)| c.eq_ignore_ascii_case(w)))
        .collect();
    (!words.is_empty()).then(|| words.join(" "))
}

/// The index of the row of `names` `[M, 384]` (unit sentence embeddings) most similar to
/// `phrase` `[384]`, and the similarity.
pub fn nearest(phrase: &[f32], names: &[Vec<f32>]) -> Option<(usize, f32)> {
    names
        .iter()
        .map(|n| phrase.iter().zip(n).map(|(a, b)| a * b).sum::<f32>())
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(&b.1))
}

/// The training names' sentence embeddings, computed once (the first unfamiliar name asks for
/// them) and kept: they depend on the text encoder and the branch's known categories only, so one
/// is kept per grounder (one branch).
#[derive(Default)]
pub struct NameVectors(std::sync::OnceLock<Vec<Vec<f32>>>);

impl NameVectors {
    /// One unit vector per [`training_names`] row of `known`.
    pub fn get(&self, text: &crate::text::TextEncoder, known: &[Category]) -> Result<&[Vec<f32>]> {
        if let Some(v) = self.0.get() {
            return Ok(v);
        }
        let names: Vec<&str> = training_names(known).iter().map(|(_, n)| *n).collect();
        let v = text.encode(&names)?.sentence.to_vec2()?;
        Ok(self.0.get_or_init(|| v))
    }
}

/// The answer over "none" and the boxes `[1 + N_b]` for `instruction`, `own` (the reasoner's
/// answer) joined with its answer for the nearest training category ([`with_nearest`]), the
/// phrase looked up without its colour words ([`uncoloured`]: "the orange mug" is asked again as
/// "give me the mug"); None when the instruction names its target by a training name alone or by none
/// ([`name_phrase`]), when no training name is [`MIN_SIMILARITY`] similar, there are no boxes or
/// the branch has no object reasoner.
pub fn resolve(
    frame: &Asking,
    names: &NameVectors,
    instruction: &str,
    own: &[f32],
) -> Result<Option<(NearestName, Vec<f32>)>> {
    let known = frame.branch.config().named_categories();
    let phrase = name_phrase(instruction, known).and_then(|p| uncoloured(&p));
    let (Some(phrase), true) = (phrase, frame.boxes()? > 0) else {
        return Ok(None);
    };
    let vectors = names.get(frame.text, known)?;
    let own_phrase = frame
        .text
        .encode(&[phrase.as_str()])?
        .sentence
        .squeeze(0)?
        .to_vec1::<f32>()?;
    let Some((i, similarity)) = nearest(&own_phrase, vectors) else {
        return Ok(None);
    };
    if similarity < MIN_SIMILARITY {
        return Ok(None);
    }
    let (category, name) = training_names(known)[i];
    let Some(other) = frame.ask(&format!("{NAME_TEMPLATE} {}", category.label()))? else {
        return Ok(None);
    };
    Ok(Some((
        NearestName {
            phrase,
            name: name.to_owned(),
            label: category.label().to_owned(),
            similarity,
        },
        with_nearest(&other, own),
    )))
}

/// The nearest name's answer `nearest` and the reasoner's own `own` (both over "none" and the
/// boxes, `[1 + N_b]`) joined: each box by their product, "none" as `nearest` says.
///
/// Why not the plain product: the reasoner's own "none" for a word it never read says that the
/// word is unfamiliar, not that its object is absent, and it refused objects that were there
/// ("carton", "saucer": 49 and 70 of the test's held-out names, 2026-12-25). The training name was
/// trained with absent objects, so its "none" is the calibrated one.
pub fn with_nearest(nearest: &[f32], own: &[f32]) -> Vec<f32> {
    reweighted(nearest, &own[1..])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colour_words_are_left_out_of_the_phrase() {
        assert_eq!(uncoloured("orange pen").as_deref(), Some("pen"));
        assert_eq!(uncoloured("yellow tin can").as_deref(), Some("tin can"));
        assert_eq!(uncoloured("saucer").as_deref(), Some("saucer"));
        assert_eq!(uncoloured("red"), None);
    }

    #[test]
    fn none_is_the_nearest_names_and_the_boxes_are_both_answers() {
        // The reasoner doubts the unfamiliar word (none 0.9) but leans to box 2; the training
        // name finds boxes 1 and 2 alike and none unlikely.
        let q = with_nearest(&[0.1, 0.45, 0.45], &[0.9, 0.02, 0.08]);
        assert!((q[0] - 0.1).abs() < 1e-6, "{q:?}");
        assert!(
            (q[2] - 0.72).abs() < 1e-5 && (q[1] - 0.18).abs() < 1e-5,
            "{q:?}"
        );
        // The training name's "none" stands, whatever the reasoner's own says.
        let q = with_nearest(&[0.8, 0.1, 0.1], &[0.0, 0.5, 0.5]);
        assert!((q[0] - 0.8).abs() < 1e-6, "{q:?}");
    }

    #[test]
    fn the_nearest_name_is_the_most_similar_row() {
        let names = vec![vec![1.0, 0.0], vec![0.6, 0.8], vec![0.0, 1.0]];
        assert_eq!(nearest(&[0.8, 0.6], &names).map(|x| x.0), Some(1));
        assert_eq!(nearest(&[0.0, 1.0], &names).map(|x| x.0), Some(2));
        assert_eq!(nearest(&[1.0, 0.0], &[]), None);
        let all = training_names(&Category::TRAINING);
        assert!(all.contains(&(Category::Plate, "platter")));
        assert!(all.contains(&(Category::Box, "box")));
        assert!(all.iter().all(|(c, _)| Category::TRAINING.contains(c)));
        assert!(training_names(&Category::ALL_NAMED).contains(&(Category::Hammer, "hammer")));
    }
}
