//! Which instructions name their target by a word no training instruction uses as a name
//! ("give me the hammer"): the cue for resolving the word by mutual exclusivity at answer time
//! (`mmgrasp_semantic::exclusivity`). Training names are the training categories' labels, their
//! training synonyms and class words; a noun phrase whose head is one of them, or a generic noun
//! ("object", "thing"), is familiar, whatever comes before it ("coffee mug", "spray bottle").

use std::collections::BTreeSet;

use super::{affordance_words, class_word, training_synonyms, SIDES};
use crate::objects::{Affordance, Category, PALETTE};

/// Nouns that name no kind of object: attribute instructions ("grasp a red object") use them.
const GENERIC_NOUNS: [&str; 6] = ["object", "objects", "thing", "things", "one", "something"];

/// Determiners after which an instruction's noun phrase starts ("give me the", "I need a").
const DETERMINERS: [&str; 4] = ["the", "a", "an", "some"];

/// The last word of every name a training instruction may use: the `known` categories' labels
/// (the reasoner's training categories, [`Category::TRAINING`] unless it also read the Unknown
/// split's) and [`training_synonyms`], their class words, and the generic nouns.
pub fn training_name_heads(known: &[Category]) -> BTreeSet<&'static str> {
    let last = |s: &'static str| s.rsplit(' ').next().unwrap_or(s);
    let mut heads: BTreeSet<&'static str> = GENERIC_NOUNS.into_iter().collect();
    for &c in known {
        heads.insert(last(c.label()));
        heads.extend(training_synonyms(c).iter().map(|s| last(s)));
        heads.extend(class_word(c));
    }
    heads
}

/// The words of the phrase an instruction names its target by, lower case: those after the last
/// determiner, before any spatial side; None when there is no determiner or nothing after it.
fn target_words(text: &str) -> Option<Vec<String>> {
    let lower = text.to_lowercase();
    let target = SIDES
        .iter()
        .filter_map(|side| lower.find(&format!(" {side} ")))
        .min()
        .map_or(lower.as_str(), |at| &lower[..at]);
    let words: Vec<&str> = target
        .split(|c: char| !(c.is_alphanumeric() || c == '-'))
        .filter(|w| !w.is_empty())
        .collect();
    let start = words.iter().rposition(|w| DETERMINERS.contains(w))? + 1;
    let phrase: Vec<String> = words[start..].iter().map(|w| (*w).to_owned()).collect();
    (!phrase.is_empty()).then_some(phrase)
}

/// The head noun of the phrase an instruction names its target by, lower case: the last word
/// after the last determiner, before any spatial side ("grasp the red hammer left of the box" →
/// "hammer"); None when the instruction has no determiner ("get something to eat").
pub fn target_head(text: &str) -> Option<String> {
    target_words(text)?.pop()
}

/// The phrase an instruction names its target by, lower case, when it names a kind of object by a
/// word that is no training name: the words after the last determiner, before any spatial side
/// ("hand me the saucer" → "saucer", "could you fetch the tin can" → "tin can"); None when there
/// is no such phrase, when it is exactly a label or training synonym of a `known` category, or
/// when its head is a generic noun or a class word ("a red object", "a tool", which name no one
/// kind).
pub fn name_phrase(text: &str, known: &[Category]) -> Option<String> {
    let words = target_words(text)?;
    let head = words.last()?.as_str();
    let class = Category::ALL_NAMED
        .iter()
        .any(|c| class_word(*c) == Some(head));
    let generic = GENERIC_NOUNS.contains(&head);
    let phrase = words.join(" ");
    let training = known
        .iter()
        .any(|&c| c.label() == phrase || training_synonyms(c).contains(&phrase.as_str()));
    (!generic && !class && !training).then_some(phrase)
}

/// The palette colour an instruction names its target with, when a noun that is no generic noun
/// follows it ("pick up the white can" → "white", "give me the red box" → "red"); None for "grasp
/// a white object", which asks for the colour alone, and for names without a colour.
pub fn target_colour(text: &str) -> Option<&'static str> {
    let words = target_words(text)?;
    let (head, before) = words.split_last()?;
    if GENERIC_NOUNS.contains(&head.as_str()) {
        return None;
    }
    PALETTE
        .iter()
        .map(|(c, _)| *c)
        .find(|c| before.iter().any(|w| w == c))
}

/// Whether `text` gives the instruction models nothing to ground: no noun phrase after a
/// determiner ("give me the …") and not one word that names a property any instruction template
/// asks for: a `known` category's label or training synonym, a class word, an affordance, a
/// colour or "round" ("xyzzy frobnicate"; "get something to eat" has "eat").
pub fn nothing_to_ground(text: &str, known: &[Category]) -> bool {
    if target_words(text).is_some() {
        return false;
    }
    let lower = text.to_lowercase();
    let words: BTreeSet<&str> = lower
        .split(|c: char| !(c.is_alphanumeric() || c == '-'))
        .filter(|w| !w.is_empty())
        .collect();
    let names = known.iter().flat_map(|&c| {
        std::iter::once(c.label())
            .chain(training_synonyms(c).iter().copied())
            .chain(class_word(c))
    });
    let affordances = [
        Affordance::Eat,
        Affordance::Drink,
        Affordance::Play,
        Affordance::HoldOtherThings,
        Affordance::Tool,
    ]
    .map(affordance_words);
    let colours = PALETTE.iter().map(|(c, _)| *c);
    let mut properties = names
        .chain(affordances)
        .chain(colours)
        .chain(std::iter::once("round"));
    // Every word of a property is needed ("hold other things", "spray bottle").
    !properties.any(|p| p.split(' ').all(|w| words.contains(w)))
}

/// The head noun of the instruction's target when it is no training name (see
/// [`training_name_heads`]): "give me the hammer" → Some("hammer"), "give me the coffee mug" →
/// None.
pub fn unfamiliar_name(text: &str, known: &[Category]) -> Option<String> {
    let head = target_head(text)?;
    (!training_name_heads(known).contains(head.as_str())).then_some(head)
}

#[cfg(test)]
mod tests {
    use super::super::{instructions_for, ObjectFacts, Phrasing};
    use super::*;

    /// The training categories: the names a reasoner of the benchmark alone reads.
    const T: &[Category] = &Category::TRAINING;

    #[test]
    fn the_target_head_is_the_last_word_after_the_last_determiner_before_a_side() {
        assert_eq!(target_head("give me the hammer").as_deref(), Some("hammer"));
        assert_eq!(
            target_head("grasp the red Hammer left of the blue box").as_deref(),
            Some("hammer")
        );
        assert_eq!(target_head("I need a tool").as_deref(), Some("tool"));
        assert_eq!(target_head("get something to eat"), None);
        assert_eq!(target_head("give me the"), None, "nothing after it");
        assert_eq!(
            target_head("hand me the felt-tip.").as_deref(),
            Some("felt-tip")
        );
    }

    #[test]
    fn nonsense_is_nothing_to_ground_and_every_template_is_something() {
        assert!(nothing_to_ground("xyzzy frobnicate", T));
        assert!(nothing_to_ground("", T));
        assert!(!nothing_to_ground("get something to eat", T));
        assert!(!nothing_to_ground(
            "I would like something to hold other things",
            T
        ));
        assert!(
            nothing_to_ground("something to hold", T),
            "part of a property"
        );
        assert!(
            !nothing_to_ground("give me the xyzzy", T),
            "a noun phrase to resolve"
        );
        assert!(!nothing_to_ground("mug", T));
        let objs = [
            super::super::tests::fact(1, Category::Mug, "red", 0.1),
            super::super::tests::fact(2, Category::Box, "blue", -0.1),
        ];
        for p in [Phrasing::Seen, Phrasing::Unseen] {
            for i in instructions_for(&objs, p, 3) {
                assert!(!nothing_to_ground(&i.text, T), "{}", i.text);
            }
        }
    }

    #[test]
    fn the_target_colour_is_a_palette_word_before_a_noun() {
        assert_eq!(target_colour("pick up the white can"), Some("white"));
        assert_eq!(target_colour("give me the Pink cylinder"), Some("pink"));
        assert_eq!(
            target_colour("grasp the cup left of the red box"),
            None,
            "the anchor's colour is not the target's"
        );
        assert_eq!(target_colour("give me the red box"), Some("red"));
        assert_eq!(
            target_colour("grasp a white object"),
            None,
            "the colour alone"
        );
        assert_eq!(target_colour("give me the mug"), None);
        assert_eq!(target_colour("get something to eat"), None);
    }

    #[test]
    fn a_name_phrase_is_a_kind_named_by_no_training_name() {
        assert_eq!(
            name_phrase("hand me the saucer", T).as_deref(),
            Some("saucer")
        );
        assert_eq!(
            name_phrase("could you fetch the Tin Can left of the box", T).as_deref(),
            Some("tin can")
        );
        assert_eq!(
            name_phrase("give me the hammer", T).as_deref(),
            Some("hammer")
        );
        // A reasoner that read the Unknown split's names knows the hammer.
        let all = &Category::ALL_NAMED[..];
        assert_eq!(name_phrase("give me the hammer", all), None);
        assert_eq!(
            name_phrase("hand me the saucer", all).as_deref(),
            Some("saucer")
        );
        for familiar in [
            "give me the plate",
            "grab the cardboard box",
            "grasp a red object",
            "I need a tool",
            "I am looking for a container",
            "get something to eat",
        ] {
            assert_eq!(name_phrase(familiar, T), None, "{familiar}");
        }
    }

    #[test]
    fn every_training_instruction_names_familiarly_and_unknown_categories_do_not() {
        let facts: Vec<ObjectFacts> = Category::ALL_NAMED
            .iter()
            .enumerate()
            .map(|(i, &c)| ObjectFacts {
                id: i as u32,
                category: c,
                colour: "red".into(),
                position: [0.0, 0.3 * i as f64, 0.0],
            })
            .collect();
        let unknown: Vec<u32> = facts
            .iter()
            .filter(|f| Category::UNKNOWN.contains(&f.category))
            .map(|f| f.id)
            .collect();
        let mut flagged = BTreeSet::new();
        for ins in instructions_for(&facts, Phrasing::Seen, 3) {
            let name = unfamiliar_name(&ins.text, T);
            assert_eq!(unfamiliar_name(&ins.text, &Category::ALL_NAMED), None);
            let by_name = matches!(
                ins.kind,
                super::super::InstructionKind::Name | super::super::InstructionKind::Spatial
            );
            if unknown.contains(&ins.target)
                && by_name
                && facts[ins.target as usize].category != Category::SprayBottle
            {
                assert!(name.is_some(), "{:?} names an Unknown category", ins.text);
                flagged.extend(name);
            } else if !unknown.contains(&ins.target) {
                assert_eq!(name, None, "{:?} is a training name", ins.text);
            }
        }
        assert_eq!(
            flagged,
            ["banana", "donut", "drill", "hammer"]
                .map(str::to_owned)
                .into(),
        );
        // A word before a training label does not make it unfamiliar; a held-out synonym does.
        assert_eq!(unfamiliar_name("hand me the coffee mug", T), None);
        assert_eq!(unfamiliar_name("give me the spray bottle", T), None);
        assert_eq!(
            unfamiliar_name("could you fetch the saucer", T).as_deref(),
            Some("saucer")
        );
    }
}
