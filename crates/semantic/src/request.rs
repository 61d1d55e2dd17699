//! An instruction whose request verb no training instruction used ("hand me the drill", "I am
//! looking for a tool") asked again with a training verb ("give me the drill", "bring me a tool"),
//! and the two answers joined: the boxes by their product, "none" as the training verb's answer
//! says ([`crate::nearest_name::with_nearest`], the same join).
//!
//! Why: the verb asks for the object, it does not choose it, yet the reasoner's "none" was
//! calibrated on training verbs only. With a held-out verb it said "none" less for absent objects
//! (absent names asked "hand me the …": 65 % refused, against 77-87 % for each training verb,
//! the test scenes, 2026-12-25), so the verb moved the answer the "not found" threshold reads.

use mmgrasp_synth::instructions::training_verbs;

use crate::asking::Asking;
use crate::Result;

/// The word each request's object phrase starts with, and the training verb it is asked again
/// with: "the" for names and relations ("give me the" is a name template's training verb), "a"
/// and "an" for classes and attributes ("bring me a" is both templates' training verb),
/// "something" for affordances ("get something to").
pub const TRAINING_REQUESTS: [(&str, &str); 4] = [
    ("the", "give me the"),
    ("a", "bring me a"),
    ("an", "bring me a"),
    ("something", "get something"),
];

/// `text` with its request verb swapped for [`TRAINING_REQUESTS`]' training verb: the words
/// before the first determiner word of [`TRAINING_REQUESTS`] replaced, the rest kept as written
/// ("Hand me the red drill" → "give me the red drill"). None when the verb already is a training
/// verb ([`training_verbs`], compared up to that word and ignoring case), or there is no such
/// word.
pub fn with_training_verb(text: &str) -> Option<String> {
    let words: Vec<&str> = text.split_whitespace().collect();
    let (at, verb) = words.iter().enumerate().find_map(|(i, w)| {
        TRAINING_REQUESTS
            .iter()
            .find(|(d, _)| d.eq_ignore_ascii_case(w))
            .map(|(_, v)| (i, *v))
    })?;
    let asked = words[..=at]
        .iter()
        .map(|w| match w.to_lowercase() {
            w if w == "an" => "a".to_owned(),
            w => w,
        })
        .collect::<Vec<_>>()
        .join(" ");
    let known = training_verbs().iter().any(|v| {
        let up_to: Vec<&str> = v.split(' ').collect();
        up_to
            .iter()
            .position(|w| TRAINING_REQUESTS.iter().any(|(d, _)| d == w))
            .is_some_and(|i| up_to[..=i].join(" ").to_lowercase() == asked)
    });
    if known {
        return None;
    }
    let rest = &words[at + 1..];
    Some(if rest.is_empty() {
        verb.to_owned()
    } else {
        format!("{verb} {}", rest.join(" "))
    })
}

/// The answer over "none" and the boxes `[1 + N_b]` for `instruction`, `own` (the reasoner's
/// answer) joined with its answer to the instruction with a training verb
/// ([`with_training_verb`]); None when its verb is a training one, there are no boxes or the
/// branch has no object reasoner. The answer comes with the instruction asked.
pub fn resolve(
    frame: &Asking,
    instruction: &str,
    own: &[f32],
) -> Result<Option<(String, Vec<f32>)>> {
    let (Some(asked), true) = (with_training_verb(instruction), frame.boxes()? > 0) else {
        return Ok(None);
    };
    let Some(other) = frame.ask(&asked)? else {
        return Ok(None);
    };
    let joined = crate::nearest_name::with_nearest(&other, own);
    Ok(Some((asked, joined)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_held_out_verb_is_swapped_for_a_training_one() {
        for (text, asked) in [
            ("Hand me the red drill", "give me the red drill"),
            (
                "could you fetch the cup left of the box",
                "give me the cup left of the box",
            ),
            ("I am looking for a tool", "bring me a tool"),
            ("please take an orange object", "bring me a orange object"),
            ("I would like something to eat", "get something to eat"),
        ] {
            assert_eq!(with_training_verb(text).as_deref(), Some(asked), "{text}");
        }
    }

    #[test]
    fn training_verbs_and_phrases_without_a_determiner_are_left_alone() {
        for text in [
            "give me the drill",
            "Pick up the cup left of the red box",
            "grasp a red object",
            "I need a tool",
            "get something to drink",
            "I want a red object",
            "xyzzy frobnicate",
        ] {
            assert_eq!(with_training_verb(text), None, "{text}");
        }
    }
}
