//! Instructions for a scene's objects, from the templates of the reference environment
//! (../shared/specs/sim-benchmark.md: by label, by class, by attribute, by affordance) plus spatial
//! relations. Each template has training phrasings and held-out ones (other verbs, synonyms of the
//! labels) that only test instructions use, so that "unseen instructions" can be measured.
//!
//! Spatial words are in the table frame: "left of" means larger y (the table frame's +y points to the
//! left of a person standing at −x, looking along +x, as the robot does).

use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::objects::{Affordance, Category, ObjectLibrary, ShapeWord, PALETTE};
use crate::scene::SettledScene;

mod novel_words;
mod unfamiliar;
pub use novel_words::{held_categories, with_novel_words, NOVEL_WORDS};
pub use unfamiliar::{
    name_phrase, nothing_to_ground, target_colour, target_head, training_name_heads,
    unfamiliar_name,
};

/// How an instruction names its target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InstructionKind {
    /// "give me the banana"
    Name,
    /// "I need a container"
    Class,
    /// "grasp a yellow object", "a round object"
    Attribute,
    /// "get something to drink"
    Affordance,
    /// "the cup left of the red box"
    Spatial,
}

/// Which phrasings an instruction may use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phrasing {
    /// Training phrasings only.
    Seen,
    /// Held-out phrasings only (verbs and label synonyms never used in training).
    Unseen,
}

/// One instruction and the objects that satisfy it.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Instruction {
    /// The text.
    pub text: String,
    /// The object it was written for.
    pub target: u32,
    /// Every object in the scene it fits (several when it is ambiguous, e.g. two yellow objects).
    pub satisfied_by: Vec<u32>,
    /// How it names the target.
    #[serde(default = "default_kind")]
    pub kind: InstructionKind,
    /// Whether it uses held-out phrasings.
    #[serde(default = "default_phrasing")]
    pub phrasing: Phrasing,
}

fn default_kind() -> InstructionKind {
    InstructionKind::Name
}

fn default_phrasing() -> Phrasing {
    Phrasing::Seen
}

/// What the generator needs to know of one object in the scene.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectFacts {
    /// Library id.
    pub id: u32,
    /// Category.
    pub category: Category,
    /// Colour word.
    pub colour: String,
    /// Centre in the table frame, m.
    pub position: [f64; 3],
}

/// Minimum lateral separation, m, for "left of" / "right of" to be said.
pub const SPATIAL_MARGIN_M: f64 = 0.05;

fn pick<'a, R: Rng>(rng: &mut R, words: &[&'a str]) -> &'a str {
    words[rng.random_range(0..words.len())]
}

/// The label of a category, or a held-out synonym.
fn label(c: Category, p: Phrasing) -> &'static str {
    match (p, c) {
        (Phrasing::Seen, _) => c.label(),
        (Phrasing::Unseen, Category::Mug) => "coffee mug",
        (Phrasing::Unseen, Category::Cup) => "paper cup",
        (Phrasing::Unseen, Category::Can) => "tin can",
        (Phrasing::Unseen, Category::Bottle) => "water bottle",
        (Phrasing::Unseen, Category::Ball) => "toy ball",
        (Phrasing::Unseen, Category::Block) => "toy block",
        (Phrasing::Unseen, Category::Marker) => "pen",
        (Phrasing::Unseen, Category::Box) => "carton",
        (Phrasing::Unseen, Category::Bowl) => "dish",
        (Phrasing::Unseen, Category::Plate) => "saucer",
        (Phrasing::Unseen, Category::Donut) => "doughnut",
        (Phrasing::Unseen, _) => c.label(),
    }
}

/// The class word of a category, as in "I need a {fruit|container|toy|cup}".
fn class_word(c: Category) -> Option<&'static str> {
    use Category as C;
    match c {
        C::Apple | C::Lemon | C::Banana => Some("fruit"),
        C::Bowl | C::Box | C::Plate => Some("container"),
        C::Ball | C::Block => Some("toy"),
        C::Mug | C::Cup => Some("cup"),
        C::Marker | C::Hammer | C::Drill | C::SprayBottle => Some("tool"),
        _ => None,
    }
}

fn affordance_words(a: Affordance) -> &'static str {
    match a {
        Affordance::Eat => "eat",
        Affordance::Drink => "drink",
        Affordance::Play => "play",
        Affordance::HoldOtherThings => "hold other things",
        Affordance::Tool => "work with",
    }
}

/// Verbs of each template, training and held out.
fn verbs(kind: InstructionKind, p: Phrasing) -> &'static [&'static str] {
    use InstructionKind as K;
    match (kind, p) {
        (K::Name | K::Spatial, Phrasing::Seen) => &["give me the", "pick up the", "grasp the"],
        (K::Name | K::Spatial, Phrasing::Unseen) => &["hand me the", "could you fetch the"],
        (K::Class, Phrasing::Seen) => &["I need a"],
        (K::Class, Phrasing::Unseen) => &["I am looking for a"],
        (K::Attribute, Phrasing::Seen) => &["grasp a", "I want a"],
        (K::Attribute, Phrasing::Unseen) => &["please take a"],
        (K::Affordance, Phrasing::Seen) => &["get something to"],
        (K::Affordance, Phrasing::Unseen) => &["I would like something to"],
    }
}

/// More training verbs per template, for rephrasing training instructions
/// ([`rephrased`]): none shares a word with the held-out verbs beyond "me", "the", "a" and
/// "something to" and "I" (a test checks it), so the held-out phrasings stay unseen.
fn extra_training_verbs(kind: InstructionKind) -> &'static [&'static str] {
    use InstructionKind as K;
    match kind {
        K::Name | K::Spatial => &[
            "bring me the",
            "grab the",
            "get the",
            "pass me the",
            "lift the",
        ],
        K::Class => &["find me a", "bring me a", "I want a", "get me a"],
        K::Attribute => &["grab a", "pick up a", "bring me a", "get a", "find a"],
        K::Affordance => &[
            "give me something to",
            "find something to",
            "I need something to",
            "bring me something to",
        ],
    }
}

/// Every verb a training instruction may start with: each template's training verbs and
/// [`extra_training_verbs`] (the held-out phrasings' verbs are none of them, a test checks it).
pub fn training_verbs() -> Vec<&'static str> {
    use InstructionKind as K;
    let mut all: Vec<&'static str> = [K::Name, K::Class, K::Attribute, K::Affordance]
        .into_iter()
        .flat_map(|k| {
            verbs(k, Phrasing::Seen)
                .iter()
                .chain(extra_training_verbs(k))
                .copied()
        })
        .collect();
    all.sort_unstable();
    all.dedup();
    all
}

/// A training instruction with its verb drawn again from the training verbs and
/// [`extra_training_verbs`] of its template (the same instruction when its text does not start
/// with a training verb, e.g. a held-out one). Training on many verbs keeps the object reasoner
/// from learning the few template verbs as part of the object's name: a held-out verb alone
/// ("please take a" for "grasp a") cost attribute instructions 17 points on the test.
pub fn rephrased<R: Rng>(ins: &Instruction, rng: &mut R) -> Instruction {
    let seen = verbs(ins.kind, Phrasing::Seen);
    let Some(rest) = seen
        .iter()
        .filter_map(|v| ins.text.strip_prefix(v).filter(|r| r.starts_with(' ')))
        .next()
    else {
        return ins.clone();
    };
    let extra = extra_training_verbs(ins.kind);
    let i = rng.random_range(0..seen.len() + extra.len());
    let verb = if i < seen.len() {
        seen[i]
    } else {
        extra[i - seen.len()]
    };
    Instruction {
        text: format!("{verb}{rest}"),
        ..ins.clone()
    }
}

/// Words a training instruction may put before its target's label ("grab the old mug"): none is
/// a held-out word (a test checks it), a colour, a shape or a size, so none changes which objects
/// fit.
pub const TRAINING_MODIFIERS: &[&str] = &[
    "plastic", "old", "new", "clean", "empty", "kitchen", "nice", "dirty",
];

/// How often a training instruction by name or relation gets a modifier ([`with_modifier`]).
pub const MODIFIER_PROBABILITY: f64 = 0.5;

/// A training instruction by name or spatial relation with a [`TRAINING_MODIFIERS`] word before
/// its target's label, with probability `p` (else, and for other kinds or held-out instructions,
/// the same). Held-out labels are often a training label with a word before it ("coffee mug",
/// "paper cup", "toy ball"): training with such words teaches the reasoner that a word before the
/// label does not change the object (held-out names grounded 33 % against 50 % for training
/// ones, 2026-12-20).
pub fn with_modifier<R: Rng>(ins: &Instruction, p: f64, rng: &mut R) -> Instruction {
    use InstructionKind as K;
    if ins.phrasing != Phrasing::Seen || !matches!(ins.kind, K::Name | K::Spatial) {
        return ins.clone();
    }
    let mut training: Vec<&str> = verbs(ins.kind, Phrasing::Seen).to_vec();
    training.extend(extra_training_verbs(ins.kind));
    // The longest verb that starts the text ("give me the" before a shorter one).
    let Some(verb) = training
        .iter()
        .filter(|v| ins.text.starts_with(**v) && ins.text[v.len()..].starts_with(' '))
        .max_by_key(|v| v.len())
    else {
        return ins.clone();
    };
    if !rng.random_bool(p) {
        return ins.clone();
    }
    let word = pick(rng, TRAINING_MODIFIERS);
    Instruction {
        text: format!("{verb} {word}{}", &ins.text[verb.len()..]),
        ..ins.clone()
    }
}

/// Training-only synonyms of the training categories' labels ([`with_synonyms`]): none is or
/// holds a held-out word, another category's label, a class word, a colour or a shape word (a test
/// checks it), so that the held-out synonyms ("pen", "carton", "saucer", ...) stay unseen. Training
/// on several names of one category teaches the reasoner to read a name by its meaning in the text
/// encoder's space rather than as one exact token (held-out names grounded 58 % on the Similar
/// split against 89 % for training names, 2026-12-22).
pub fn training_synonyms(c: Category) -> &'static [&'static str] {
    use Category as C;
    match c {
        C::Box => &["package", "parcel", "cardboard box"],
        C::Can => &["soda can", "beer can", "aluminium can"],
        C::Bottle => &["flask", "soda bottle", "plastic bottle"],
        C::Mug => &["tea mug", "tankard", "beer mug"],
        C::Cup => &["tumbler", "beaker", "plastic cup"],
        C::Bowl => &["basin", "soup bowl", "salad bowl"],
        C::Ball => &["sphere", "rubber ball", "tennis ball"],
        C::Lemon => &["citrus"],
        C::Marker => &["felt-tip", "highlighter", "sharpie"],
        C::Block => &["cube", "brick", "wooden block"],
        C::Plate => &["platter", "dinner plate", "tray"],
        _ => &[],
    }
}

/// How often [`with_synonyms`] swaps each training label it finds.
pub const SYNONYM_PROBABILITY: f64 = 0.3;

/// The training category whose label `text` ends with (the longest: "spray bottle" before
/// "bottle", so an Unknown category is never taken for a training one), and its label's length.
fn trailing_training_label(text: &str) -> Option<(Category, usize)> {
    Category::ALL_NAMED
        .iter()
        .map(|c| (*c, c.label()))
        .filter(|(_, l)| text.strip_suffix(l).is_some_and(|r| r.ends_with(' ')))
        .max_by_key(|(_, l)| l.len())
        .filter(|(c, _)| Category::TRAINING.contains(c))
        .map(|(c, l)| (c, l.len()))
}

/// `part` with its trailing training label swapped for a [`training_synonyms`] one with
/// probability `p`.
fn swap_label<R: Rng>(part: &str, p: f64, rng: &mut R) -> String {
    match trailing_training_label(part) {
        Some((c, n)) if !training_synonyms(c).is_empty() && rng.random_bool(p) => {
            let word = pick(rng, training_synonyms(c));
            format!("{}{word}", &part[..part.len() - n])
        }
        _ => part.to_owned(),
    }
}

/// The two sides a spatial relation names ([`spatial`] writes "{target} {side} the {anchor}").
pub const SIDES: [&str; 2] = ["left of", "right of"];

/// A relation's text split as (verb and target, side, anchor's colour and label): "grasp the cup
/// left of the red box" → ("grasp the cup", "left of", "red box").
pub fn split_relation(text: &str) -> Option<(&str, &'static str, &str)> {
    SIDES.iter().find_map(|side| {
        let (target, anchor) = text.split_once(&format!(" {side} the "))?;
        Some((target, *side, anchor))
    })
}

/// A training instruction by name or spatial relation with each training label in it (the
/// target's and, in a relation, the anchor's) swapped for one of its [`training_synonyms`] with
/// probability `p`, independently (else, and for other kinds or held-out instructions, the same).
pub fn with_synonyms<R: Rng>(ins: &Instruction, p: f64, rng: &mut R) -> Instruction {
    use InstructionKind as K;
    if ins.phrasing != Phrasing::Seen {
        return ins.clone();
    }
    let text = match ins.kind {
        K::Name => swap_label(&ins.text, p, rng),
        K::Spatial => {
            let Some((target, side, anchor)) = split_relation(&ins.text) else {
                return ins.clone();
            };
            let target = swap_label(target, p, rng);
            let anchor = swap_label(anchor, p, rng);
            format!("{target} {side} the {anchor}")
        }
        _ => return ins.clone(),
    };
    Instruction {
        text,
        ..ins.clone()
    }
}

/// How a training instruction is rephrased (`train --stage 2`): its verb always
/// ([`rephrased`]), then a word before its label ([`with_modifier`]) and its labels' synonyms
/// ([`with_synonyms`]) when asked.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Rephrasing {
    pub modifiers: bool,
    pub synonyms: bool,
}

impl Rephrasing {
    /// `ins` rephrased so.
    pub fn apply<R: Rng>(self, ins: &Instruction, rng: &mut R) -> Instruction {
        let mut out = rephrased(ins, rng);
        if self.modifiers {
            out = with_modifier(&out, MODIFIER_PROBABILITY, rng);
        }
        if self.synonyms {
            out = with_synonyms(&out, SYNONYM_PROBABILITY, rng);
        }
        out
    }
}

fn ids<'a>(objs: &'a [ObjectFacts], f: impl Fn(&ObjectFacts) -> bool + 'a) -> Vec<u32> {
    objs.iter().filter(|o| f(o)).map(|o| o.id).collect()
}

/// Instructions for every object of a scene: by name, by attribute (colour or round shape), by
/// affordance and, where the scene allows, by class and by a spatial relation to a uniquely named
/// anchor. Deterministic in `seed`.
pub fn instructions_for(objs: &[ObjectFacts], phrasing: Phrasing, seed: u64) -> Vec<Instruction> {
    use InstructionKind as K;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::new();
    let mut push = |text: String, target: u32, satisfied_by: Vec<u32>, kind| {
        out.push(Instruction {
            text,
            target,
            satisfied_by,
            kind,
            phrasing,
        })
    };
    for o in objs {
        let c = o.category;
        let name = label(c, phrasing);
        let verb = pick(&mut rng, verbs(K::Name, phrasing));
        push(
            format!("{verb} {name}"),
            o.id,
            ids(objs, |x| x.category == c),
            K::Name,
        );
        if let Some(w) = class_word(c) {
            let verb = pick(&mut rng, verbs(K::Class, phrasing));
            push(
                format!("{verb} {w}"),
                o.id,
                ids(objs, |x| class_word(x.category) == Some(w)),
                K::Class,
            );
        }
        let verb = pick(&mut rng, verbs(K::Attribute, phrasing));
        if c.shape_word() == ShapeWord::Round && rng.random_bool(0.3) {
            let fits = ids(objs, |x| x.category.shape_word() == ShapeWord::Round);
            push(format!("{verb} round object"), o.id, fits, K::Attribute);
        } else {
            let fits = ids(objs, |x| x.colour == o.colour);
            push(
                format!("{verb} {} object", o.colour),
                o.id,
                fits,
                K::Attribute,
            );
        }
        if let Some(&a) = c.affordances().first() {
            let verb = pick(&mut rng, verbs(K::Affordance, phrasing));
            let fits = ids(objs, |x| x.category.affordances().contains(&a));
            push(
                format!("{verb} {}", affordance_words(a)),
                o.id,
                fits,
                K::Affordance,
            );
        }
        if let Some(text) = spatial(objs, o, phrasing, &mut rng) {
            push(text.0, o.id, text.1, K::Spatial);
        }
    }
    out
}

/// "{verb} {label} left of the {colour} {label}" when an anchor is unique by colour and label and
/// the target is the only object of its category on that side of it.
fn spatial<R: Rng>(
    objs: &[ObjectFacts],
    o: &ObjectFacts,
    phrasing: Phrasing,
    rng: &mut R,
) -> Option<(String, Vec<u32>)> {
    let unique_anchor = |a: &&ObjectFacts| {
        a.id != o.id
            && objs
                .iter()
                .filter(|x| x.category == a.category && x.colour == a.colour)
                .count()
                == 1
    };
    let anchors: Vec<&ObjectFacts> = objs.iter().filter(unique_anchor).collect();
    if anchors.is_empty() {
        return None;
    }
    let a = anchors[rng.random_range(0..anchors.len())];
    let dy = o.position[1] - a.position[1];
    if dy.abs() < SPATIAL_MARGIN_M {
        return None;
    }
    // +1: "left of" (larger y), −1: "right of".
    let sign = dy.signum();
    let side = if sign > 0.0 { SIDES[0] } else { SIDES[1] };
    let on_side = |x: &ObjectFacts| sign * (x.position[1] - a.position[1]) >= SPATIAL_MARGIN_M;
    let fits = ids(objs, |x| x.category == o.category && on_side(x));
    let verb = pick(rng, verbs(InstructionKind::Spatial, phrasing));
    let text = format!(
        "{verb} {} {side} the {} {}",
        label(o.category, phrasing),
        a.colour,
        label(a.category, phrasing)
    );
    Some((text, fits))
}

/// The `target` of an instruction that names nothing in the scene.
pub const NO_TARGET: u32 = u32::MAX;

/// Instructions that fit no object of the scene, for the "not found" answer: a category none of
/// the objects has ("give me the banana"), a colour none has ("grasp a purple object"), a class
/// none fits ("I need a tool"), each with the template's verbs of `phrasing`. Their `satisfied_by` is
/// empty and `target` [`NO_TARGET`]; at most `per_kind` of each kind, deterministic in `seed`.
/// Categories and classes come from `vocabulary`: training sets pass [`Category::TRAINING`], so
/// that a word is never taught only as "none" ("give me the banana" on every training scene taught
/// the reasoner that "banana" means nothing, and it grounded 3 % of the bananas it later saw).
pub fn absent_instructions(
    objs: &[ObjectFacts],
    phrasing: Phrasing,
    per_kind: usize,
    seed: u64,
    vocabulary: &[Category],
) -> Vec<Instruction> {
    use InstructionKind as K;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let absent_categories: Vec<Category> = vocabulary
        .iter()
        .copied()
        .filter(|c| objs.iter().all(|o| o.category != *c))
        .collect();
    let absent_colours: Vec<&str> = PALETTE
        .iter()
        .map(|(name, _)| *name)
        .filter(|c| objs.iter().all(|o| o.colour != *c))
        .collect();
    let mut classes: Vec<&str> = Vec::new();
    for c in vocabulary {
        if let Some(w) = class_word(*c) {
            if !classes.contains(&w) && objs.iter().all(|o| class_word(o.category) != Some(w)) {
                classes.push(w);
            }
        }
    }
    let mut out = Vec::new();
    let mut push = |text: String, kind| {
        out.push(Instruction {
            text,
            target: NO_TARGET,
            satisfied_by: Vec::new(),
            kind,
            phrasing,
        })
    };
    for c in sample(&mut rng, &absent_categories, per_kind) {
        let verb = pick(&mut rng, verbs(K::Name, phrasing));
        push(format!("{verb} {}", label(c, phrasing)), K::Name);
    }
    for colour in sample(&mut rng, &absent_colours, per_kind) {
        let verb = pick(&mut rng, verbs(K::Attribute, phrasing));
        push(format!("{verb} {colour} object"), K::Attribute);
    }
    for w in sample(&mut rng, &classes, per_kind) {
        let verb = pick(&mut rng, verbs(K::Class, phrasing));
        push(format!("{verb} {w}"), K::Class);
    }
    out
}

/// Up to `n` distinct items of `items`, in a seeded order.
fn sample<T: Copy, R: Rng>(rng: &mut R, items: &[T], n: usize) -> Vec<T> {
    let mut idx: Vec<usize> = (0..items.len()).collect();
    for i in 0..idx.len().min(n) {
        let j = rng.random_range(i..idx.len());
        idx.swap(i, j);
    }
    idx.into_iter().take(n).map(|i| items[i]).collect()
}

/// Whether an instruction has exactly one correct target.
pub fn is_unambiguous(i: &Instruction) -> bool {
    i.satisfied_by.len() == 1
}

/// The facts of a settled scene's objects (positions in the table frame).
pub fn scene_facts(library: &ObjectLibrary, scene: &SettledScene) -> Vec<ObjectFacts> {
    scene
        .placements
        .iter()
        .map(|p| {
            let o = &library.objects[p.object_id as usize];
            let t = p.pose.translation.vector;
            ObjectFacts {
                id: o.id,
                category: o.category,
                colour: o.colour.clone(),
                position: [t.x, t.y, t.z],
            }
        })
        .collect()
}

/// The training-phrasing instructions of a settled scene (written into the dataset's sidecar).
pub fn scene_instructions(
    library: &ObjectLibrary,
    scene: &SettledScene,
    seed: u64,
) -> Vec<Instruction> {
    instructions_for(&scene_facts(library, scene), Phrasing::Seen, seed)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An object for a test scene (also [`novel_words`]'s tests).
    pub(super) fn fact(id: u32, category: Category, colour: &str, y: f64) -> ObjectFacts {
        ObjectFacts {
            id,
            category,
            colour: colour.into(),
            position: [0.0, y, 0.02],
        }
    }

    fn scene() -> Vec<ObjectFacts> {
        vec![
            fact(1, Category::Cup, "white", 0.15),
            fact(2, Category::Box, "red", 0.0),
            fact(3, Category::Cup, "blue", -0.15),
            fact(4, Category::Lemon, "yellow", 0.05),
            fact(5, Category::Banana, "yellow", -0.05),
        ]
    }

    const KINDS: [InstructionKind; 5] = [
        InstructionKind::Name,
        InstructionKind::Class,
        InstructionKind::Attribute,
        InstructionKind::Affordance,
        InstructionKind::Spatial,
    ];

    #[test]
    fn modifiers_go_before_the_target_label_and_are_never_held_out_words() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let ins = instructions_for(&scene(), Phrasing::Seen, 3);
        let mut changed = 0;
        for i in &ins {
            let r = with_modifier(&rephrased(i, &mut rng), 1.0, &mut rng);
            assert_eq!((r.target, &r.satisfied_by), (i.target, &i.satisfied_by));
            if matches!(i.kind, InstructionKind::Name | InstructionKind::Spatial) {
                let word = TRAINING_MODIFIERS
                    .iter()
                    .find(|w| r.text.contains(&format!(" the {w} ")))
                    .unwrap_or_else(|| panic!("no modifier in {}", r.text));
                // The rest is the instruction's own after its verb.
                let rest = r.text.split_once(&format!(" {word} ")).unwrap().1;
                assert!(
                    i.text.ends_with(&format!(" {rest}")),
                    "{} -> {}",
                    i.text,
                    r.text
                );
                changed += 1;
            } else {
                assert_eq!(with_modifier(i, 1.0, &mut rng), *i);
            }
        }
        assert!(changed > 0);
        for i in instructions_for(&scene(), Phrasing::Unseen, 3) {
            assert_eq!(with_modifier(&i, 1.0, &mut rng), i, "held out: unchanged");
        }
        // No modifier is a word of a held-out phrasing, a colour, a shape or a category.
        let held_out: Vec<String> = instructions_for(&scene(), Phrasing::Unseen, 3)
            .iter()
            .flat_map(|i| i.text.split(' ').map(str::to_owned).collect::<Vec<_>>())
            .chain(PALETTE.iter().map(|(c, _)| c.to_string()))
            .chain(
                Category::ALL_NAMED
                    .iter()
                    .flat_map(|c| c.label().split(' ').map(str::to_owned)),
            )
            .collect();
        for w in TRAINING_MODIFIERS {
            assert!(!held_out.iter().any(|h| h == w), "{w} is held out");
        }
        assert_eq!(
            with_modifier(&ins[0], 0.0, &mut rng),
            ins[0],
            "p = 0 changes nothing"
        );
    }

    #[test]
    fn rephrasing_swaps_only_the_verb_and_never_uses_a_held_out_word() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let ins = instructions_for(&scene(), Phrasing::Seen, 3);
        let mut changed = 0;
        for _ in 0..20 {
            for i in &ins {
                let r = rephrased(i, &mut rng);
                let verb = verbs(i.kind, Phrasing::Seen)
                    .iter()
                    .find(|v| i.text.starts_with(*v))
                    .expect("a training verb");
                assert!(
                    r.text.ends_with(&i.text[verb.len()..]),
                    "{} -> {}",
                    i.text,
                    r.text
                );
                assert_eq!(
                    (r.target, &r.satisfied_by, r.kind),
                    (i.target, &i.satisfied_by, i.kind)
                );
                changed += usize::from(r.text != i.text);
            }
        }
        assert!(
            changed > ins.len() * 20 / 2,
            "{changed} of {}",
            ins.len() * 20
        );
        // Held-out instructions are left as they are.
        for i in instructions_for(&scene(), Phrasing::Unseen, 3) {
            assert_eq!(rephrased(&i, &mut rng), i);
        }
        let shared = ["I", "me", "the", "a", "something", "to"];
        let held_out: Vec<&str> = KINDS
            .iter()
            .flat_map(|&k| verbs(k, Phrasing::Unseen))
            .flat_map(|v| v.split(' '))
            .filter(|w| !shared.contains(w))
            .collect();
        for extra in KINDS.iter().flat_map(|&k| extra_training_verbs(k)) {
            for word in extra.split(' ') {
                assert!(
                    !held_out.contains(&word),
                    "{extra:?} uses the held-out {word:?}"
                );
            }
        }
    }

    #[test]
    fn synonyms_swap_only_training_labels_and_are_never_held_out_words() {
        use crate::objects::PALETTE;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let ins = instructions_for(&scene(), Phrasing::Seen, 3);
        let mut swapped = 0;
        for i in &ins {
            let once = with_synonyms(i, 1.0, &mut rng);
            assert_eq!(
                (once.target, &once.satisfied_by, once.kind, once.phrasing),
                (i.target, &i.satisfied_by, i.kind, i.phrasing)
            );
            match i.kind {
                InstructionKind::Name | InstructionKind::Spatial => {
                    // The banana is not a training category: at most one label per part.
                    let parts = 1 + usize::from(i.kind == InstructionKind::Spatial);
                    assert!(ins_labels(&i.text).len() <= parts, "{}", i.text);
                    // At p = 1 every training label with synonyms is gone, and the side stays.
                    for c in ins_labels(&i.text) {
                        if !training_synonyms(c).is_empty() {
                            swapped += 1;
                            assert!(
                                training_synonyms(c).iter().any(|w| once.text.contains(w)),
                                "{} -> {}",
                                i.text,
                                once.text
                            );
                        }
                    }
                    let side = |t: &str| split_relation(t).map(|r| r.1);
                    assert_eq!(side(&i.text), side(&once.text));
                }
                _ => assert_eq!(once, *i, "other kinds unchanged"),
            }
            assert_eq!(with_synonyms(i, 0.0, &mut rng), *i, "p = 0 changes nothing");
        }
        assert!(swapped > 3, "{swapped}");
        for i in instructions_for(&scene(), Phrasing::Unseen, 3) {
            assert_eq!(with_synonyms(&i, 1.0, &mut rng), i, "held out: unchanged");
        }
        // An Unknown category that ends in a training label is not one ("spray bottle").
        assert_eq!(trailing_training_label("grasp the spray bottle"), None);
        // Held-out words: those of the held-out labels and verbs that no training one has.
        let words = |p: Phrasing| -> Vec<&str> {
            let labels = Category::ALL_NAMED.iter().map(move |c| label(*c, p));
            let verbs = KINDS.iter().flat_map(move |k| verbs(*k, p).iter().copied());
            labels.chain(verbs).flat_map(|t| t.split(' ')).collect()
        };
        let seen = words(Phrasing::Seen);
        let held_out: Vec<&str> = words(Phrasing::Unseen)
            .into_iter()
            .filter(|w| !seen.contains(w))
            .collect();
        assert!(held_out.contains(&"saucer") && held_out.contains(&"fetch"));
        // No synonym holds a held-out word, another category's label, a class word, a colour or
        // a shape word.
        for c in Category::ALL_NAMED {
            for syn in training_synonyms(c) {
                for w in syn.split([' ', '-']) {
                    assert!(!held_out.contains(&w), "{syn} uses the held-out {w:?}");
                    let own = c.label().split(' ').any(|l| l == w);
                    let other = !own
                        && Category::ALL_NAMED
                            .iter()
                            .any(|o| o.label().split(' ').any(|l| l == w));
                    assert!(!other, "{syn} names another category");
                    assert!(own || class_word_of_any(w).is_none(), "{syn}: a class word");
                    assert!(PALETTE.iter().all(|(p, _)| *p != w), "{syn}: a colour");
                    assert!(!["round", "long", "flat", "boxy"].contains(&w), "{syn}");
                }
            }
        }
    }

    fn ins_labels(text: &str) -> Vec<Category> {
        let parts = match split_relation(text) {
            Some((target, _, anchor)) => vec![target, anchor],
            None => vec![text],
        };
        parts
            .into_iter()
            .filter_map(|part| trailing_training_label(part).map(|(c, _)| c))
            .collect()
    }

    fn class_word_of_any(w: &str) -> Option<&'static str> {
        Category::ALL_NAMED
            .iter()
            .filter_map(|c| class_word(*c))
            .find(|cw| *cw == w)
    }

    #[test]
    fn every_kind_appears_and_targets_satisfy_their_instruction() {
        let ins = instructions_for(&scene(), Phrasing::Seen, 3);
        for kind in [
            InstructionKind::Name,
            InstructionKind::Class,
            InstructionKind::Attribute,
            InstructionKind::Affordance,
            InstructionKind::Spatial,
        ] {
            assert!(ins.iter().any(|i| i.kind == kind), "{kind:?} missing");
        }
        for i in &ins {
            assert!(i.satisfied_by.contains(&i.target), "{i:?}");
        }
        // Two yellow objects: "a yellow object" is marked with both targets.
        let yellow = ins
            .iter()
            .find(|i| i.text.ends_with("yellow object"))
            .unwrap();
        assert_eq!(yellow.satisfied_by.len(), 2);
        assert!(!is_unambiguous(yellow));
    }

    #[test]
    fn spatial_relations_follow_the_table_frame() {
        let ins = instructions_for(&scene(), Phrasing::Seen, 3);
        for i in ins.iter().filter(|i| i.kind == InstructionKind::Spatial) {
            let objs = scene();
            let t = objs.iter().find(|o| o.id == i.target).unwrap();
            let anchor = objs
                .iter()
                .find(|o| {
                    o.id != t.id
                        && i.text
                            .ends_with(&format!("the {} {}", o.colour, o.category.label()))
                })
                .unwrap_or_else(|| panic!("no anchor in {:?}", i.text));
            if i.text.contains("left of") {
                assert!(t.position[1] > anchor.position[1], "{i:?}");
            } else {
                assert!(t.position[1] < anchor.position[1], "{i:?}");
            }
        }
    }

    #[test]
    fn absent_instructions_fit_no_object() {
        let objs = scene();
        let absent = instructions_for_absent(&objs);
        assert!(absent.len() >= 6, "{absent:?}");
        for i in &absent {
            assert!(i.satisfied_by.is_empty() && i.target == NO_TARGET);
            for o in &objs {
                assert!(
                    !i.text.ends_with(o.category.label()),
                    "{} names {o:?}",
                    i.text
                );
                assert!(!i.text.contains(&format!(" {} ", o.colour)), "{}", i.text);
            }
            // Cups, containers and fruit are in the scene: only the other classes are absent.
            assert!(
                !i.text.ends_with(" cup") && !i.text.ends_with("fruit"),
                "{}",
                i.text
            );
        }
        assert!(absent.iter().any(|i| i.kind == InstructionKind::Class));
        assert_eq!(absent, instructions_for_absent(&objs), "deterministic");
    }

    fn instructions_for_absent(objs: &[ObjectFacts]) -> Vec<Instruction> {
        absent_instructions(objs, Phrasing::Seen, 2, 7, &Category::ALL_NAMED)
    }

    #[test]
    fn absent_instructions_name_only_words_of_their_vocabulary() {
        let objs = scene();
        for seed in 0..20 {
            for i in absent_instructions(&objs, Phrasing::Seen, 3, seed, &Category::TRAINING) {
                for c in Category::UNKNOWN {
                    assert!(!i.text.contains(c.label()), "{} names {c:?}", i.text);
                }
            }
        }
        let joined: Vec<Category> = Category::TRAINING
            .iter()
            .chain(&Category::UNKNOWN)
            .copied()
            .collect();
        assert_eq!(Category::ALL_NAMED.to_vec(), joined);
        // With every category, unknown ones are named too.
        let all: Vec<Instruction> = (0..20)
            .flat_map(|seed| {
                absent_instructions(&objs, Phrasing::Seen, 3, seed, &Category::ALL_NAMED)
            })
            .collect();
        assert!(all.iter().any(|i| i.text.ends_with("hammer")));
    }

    #[test]
    fn the_training_verbs_hold_every_templates_and_no_held_out_one() {
        let training = training_verbs();
        for k in KINDS {
            for v in verbs(k, Phrasing::Seen)
                .iter()
                .chain(extra_training_verbs(k))
            {
                assert!(training.contains(v), "{v}");
            }
            for v in verbs(k, Phrasing::Unseen) {
                assert!(!training.contains(v), "{v}");
            }
        }
    }

    #[test]
    fn held_out_phrasings_share_no_verb_or_synonym_with_training_ones() {
        let seen = instructions_for(&scene(), Phrasing::Seen, 1);
        let unseen = instructions_for(&scene(), Phrasing::Unseen, 1);
        assert!(unseen.iter().all(|i| i.phrasing == Phrasing::Unseen));
        for u in &unseen {
            assert!(
                !seen.iter().any(|s| s.text == u.text),
                "{} also seen",
                u.text
            );
        }
        assert!(unseen.iter().any(|i| i.text.contains("paper cup")));
        assert_eq!(
            instructions_for(&scene(), Phrasing::Seen, 1),
            seen,
            "deterministic"
        );
    }
}
