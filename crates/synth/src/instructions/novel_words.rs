//! Mutual exclusivity for names the reasoner never read: a word it does not know names an object
//! it cannot name. In the simulation most wrong first choices were instructions naming a category
//! never trained on ("give me the hammer", 11 of seeds 0-99's 21, 2026-12-23): the reasoner had
//! never read an unfamiliar word, so it had no rule for one. Here some training categories are
//! held out of one reasoner's names ([`held_categories`]): their labels never reach it, and their
//! objects are instead named by nouns drawn afresh each time from [`NOVEL_WORDS`], so that no
//! noun can be learned as a name and only the rule "an unfamiliar word means an object I cannot
//! name" fits (or "none" where every object has a name it knows). The Unknown split's categories
//! and words stay out of training: the held-out categories are training ones, and no pool word is
//! a label, synonym, class word, colour or shape word of any category (a test checks it).

use rand::Rng;

use super::{
    pick, split_relation, trailing_training_label, verbs, Instruction, InstructionKind, Phrasing,
    NO_TARGET,
};
use crate::objects::Category;

/// Nouns that name nothing the benchmark holds: figures, instruments, stationery, wearables and
/// odds and ends, far in meaning from every category (no container, dish, fruit, food, tool, ball
/// or toy word), so that the held-out synonyms of the labels ("carton", "saucer") are not made to
/// look unfamiliar by a near neighbour in the pool.
pub const NOVEL_WORDS: [&str; 96] = [
    "giraffe",
    "penguin",
    "dinosaur",
    "octopus",
    "turtle",
    "rabbit",
    "elephant",
    "hedgehog",
    "owl",
    "frog",
    "dolphin",
    "lobster",
    "snail",
    "butterfly",
    "squirrel",
    "zebra",
    "harmonica",
    "ocarina",
    "kazoo",
    "tambourine",
    "flute",
    "violin",
    "trumpet",
    "maraca",
    "stapler",
    "eraser",
    "envelope",
    "notebook",
    "calculator",
    "candle",
    "sponge",
    "thimble",
    "lantern",
    "compass",
    "trophy",
    "spool",
    "pinecone",
    "seashell",
    "pebble",
    "acorn",
    "locket",
    "padlock",
    "doorknob",
    "lightbulb",
    "figurine",
    "hourglass",
    "metronome",
    "puppet",
    "slipper",
    "sock",
    "glove",
    "scarf",
    "wallet",
    "key",
    "remote",
    "headphones",
    "joystick",
    "microphone",
    "camera",
    "battery",
    "charger",
    "magnet",
    "coin",
    "medal",
    "ribbon",
    "feather",
    "crystal",
    "statue",
    "robot",
    "rocket",
    "helmet",
    "umbrella",
    "sunglasses",
    "watch",
    "bracelet",
    "necklace",
    "soap",
    "toothbrush",
    "comb",
    "hairbrush",
    "mirror",
    "clock",
    "telescope",
    "cactus",
    "shoe",
    "hat",
    "mitten",
    "kite",
    "domino",
    "button",
    "lamp",
    "cable",
    "keyboard",
    "phone",
    "bell",
    "crown",
];

/// The training categories reasoner `member` of an ensemble never reads the names of: the
/// `member`-th run of `per_member` in a seeded order of [`Category::TRAINING`], so members hold
/// out different ones and every category keeps its name in the others. None when `per_member`
/// is 0; an error when the members would need more categories than there are.
pub fn held_categories(
    member: usize,
    members: usize,
    per_member: usize,
    seed: u64,
) -> Result<Vec<Category>, String> {
    use rand::SeedableRng;
    let all = Category::TRAINING;
    if per_member * members > all.len() {
        return Err(format!(
            "{members} reasoners holding out {per_member} categories each need {} training \
             categories; there are {}",
            per_member * members,
            all.len()
        ));
    }
    let mut order = all.to_vec();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    for i in (1..order.len()).rev() {
        order.swap(i, rng.random_range(0..=i));
    }
    Ok(order[member * per_member..(member + 1) * per_member].to_vec())
}

/// Whether an instruction's name or relation uses a `held` category: a name's target (or its
/// label when it names nothing in the scene), a relation's target or anchor.
fn names_held(
    ins: &Instruction,
    category_of: &impl Fn(u32) -> Option<Category>,
    held: &[Category],
) -> bool {
    let held_label =
        |part: &str| trailing_training_label(part).is_some_and(|(c, _)| held.contains(&c));
    let held_target = || category_of(ins.target).is_some_and(|c| held.contains(&c));
    match ins.kind {
        InstructionKind::Name => held_target() || held_label(&ins.text),
        InstructionKind::Spatial => {
            held_target()
                || split_relation(&ins.text)
                    .is_some_and(|(target, _, anchor)| held_label(target) || held_label(anchor))
        }
        _ => false,
    }
}

/// A frame's training-phrasing instructions with the `held` categories' names taken away: each
/// name of a held object becomes "{its verb} {a pool word}", fitting every held object of the
/// frame; relations and absent-object names that use a held label are dropped; a frame with no
/// held object gets one pool word that fits nothing ("none"). `objects` are the frame's objects
/// (library id, category). Held-out phrasings pass unchanged. Deterministic in `rng`.
pub fn with_novel_words<R: Rng>(
    instructions: &[Instruction],
    objects: &[(u32, Category)],
    held: &[Category],
    rng: &mut R,
) -> Vec<Instruction> {
    let category_of = |id: u32| objects.iter().find(|(o, _)| *o == id).map(|(_, c)| *c);
    let held_objects: Vec<u32> = objects
        .iter()
        .filter(|(_, c)| held.contains(c))
        .map(|(o, _)| *o)
        .collect();
    let mut out = Vec::with_capacity(instructions.len() + 1);
    let mut seen_phrasing = false;
    for ins in instructions {
        if ins.phrasing != Phrasing::Seen || held.is_empty() {
            out.push(ins.clone());
            continue;
        }
        seen_phrasing = true;
        if !names_held(ins, &category_of, held) {
            out.push(ins.clone());
            continue;
        }
        let named = ins.kind == InstructionKind::Name && ins.target != NO_TARGET;
        if let (true, Some((_, n))) = (named, trailing_training_label(&ins.text)) {
            let verb = &ins.text[..ins.text.len() - n];
            out.push(Instruction {
                text: format!("{verb}{}", pick(rng, &NOVEL_WORDS)),
                satisfied_by: held_objects.clone(),
                ..ins.clone()
            });
        }
    }
    if seen_phrasing && held_objects.is_empty() {
        let verb = pick(rng, verbs(InstructionKind::Name, Phrasing::Seen));
        out.push(Instruction {
            text: format!("{verb} {}", pick(rng, &NOVEL_WORDS)),
            target: NO_TARGET,
            satisfied_by: Vec::new(),
            kind: InstructionKind::Name,
            phrasing: Phrasing::Seen,
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    use super::super::tests::fact;
    use super::super::{absent_instructions, class_word, instructions_for, label, ObjectFacts};
    use super::*;
    use crate::objects::PALETTE;

    fn frame(facts: &[ObjectFacts]) -> Vec<Instruction> {
        let mut ins = instructions_for(facts, Phrasing::Seen, 3);
        ins.extend(absent_instructions(
            facts,
            Phrasing::Seen,
            2,
            3,
            &Category::TRAINING,
        ));
        ins
    }

    #[test]
    fn held_names_become_pool_words_fitting_every_held_object() {
        let facts = [
            fact(1, Category::Mug, "red", 0.15),
            fact(2, Category::Box, "blue", 0.0),
            fact(3, Category::Mug, "green", -0.15),
            fact(4, Category::Lemon, "yellow", 0.08),
        ];
        let objects: Vec<(u32, Category)> = facts.iter().map(|f| (f.id, f.category)).collect();
        let ins = frame(&facts);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let out = with_novel_words(&ins, &objects, &[Category::Mug], &mut rng);
        // No name or relation left uses the held label; every other instruction is kept as is.
        for o in &out {
            if matches!(o.kind, InstructionKind::Name | InstructionKind::Spatial) {
                assert!(!o.text.split(' ').any(|w| w == "mug"), "{}", o.text);
            }
        }
        for i in ins
            .iter()
            .filter(|i| !matches!(i.kind, InstructionKind::Name | InstructionKind::Spatial))
        {
            assert!(out.contains(i), "{} dropped", i.text);
        }
        let pooled: Vec<&Instruction> = out
            .iter()
            .filter(|o| {
                NOVEL_WORDS
                    .iter()
                    .any(|w| o.text.ends_with(&format!(" {w}")))
            })
            .collect();
        assert_eq!(pooled.len(), 2, "one per mug: {pooled:?}");
        for p in &pooled {
            assert_eq!(p.satisfied_by, vec![1, 3]);
            assert!(
                p.text.starts_with("give me the ")
                    || p.text.starts_with("pick up the ")
                    || p.text.starts_with("grasp the ")
            );
        }
        // The box and lemon keep their names.
        assert!(out
            .iter()
            .any(|o| o.kind == InstructionKind::Name && o.text.ends_with(" box")));
        // Deterministic.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        assert_eq!(
            with_novel_words(&ins, &objects, &[Category::Mug], &mut rng),
            out
        );
        // Nothing held: nothing changes.
        assert_eq!(with_novel_words(&ins, &objects, &[], &mut rng), ins);
    }

    #[test]
    fn a_frame_without_held_objects_gets_a_pool_word_meaning_none() {
        let facts = [
            fact(2, Category::Box, "blue", 0.0),
            fact(4, Category::Lemon, "yellow", 0.1),
        ];
        let objects: Vec<(u32, Category)> = facts.iter().map(|f| (f.id, f.category)).collect();
        let ins = frame(&facts);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let out = with_novel_words(&ins, &objects, &[Category::Plate, Category::Mug], &mut rng);
        let extra: Vec<&Instruction> = out.iter().filter(|o| !ins.contains(o)).collect();
        assert_eq!(extra.len(), 1, "{extra:?}");
        assert!(extra[0].satisfied_by.is_empty() && extra[0].target == NO_TARGET);
        // Absent-object names of a held category are gone.
        for o in &out {
            assert!(
                !o.text.ends_with(" plate") && !o.text.ends_with(" mug"),
                "{}",
                o.text
            );
        }
        // Held-out phrasings pass unchanged, and get no pool word.
        let unseen = instructions_for(&facts, Phrasing::Unseen, 3);
        assert_eq!(
            with_novel_words(&unseen, &objects, &[Category::Box], &mut rng),
            unseen
        );
    }

    #[test]
    fn members_hold_out_different_training_categories() {
        let sets: Vec<Vec<Category>> = (0..3)
            .map(|m| held_categories(m, 3, 2, 7).unwrap())
            .collect();
        let mut all: Vec<Category> = sets.concat();
        assert_eq!(all.len(), 6);
        all.sort_by_key(|c| c.label());
        all.dedup();
        assert_eq!(all.len(), 6, "{sets:?}");
        assert!(all.iter().all(|c| Category::TRAINING.contains(c)));
        assert_eq!(held_categories(1, 3, 2, 7).unwrap(), sets[1]);
        assert!(held_categories(0, 3, 5, 7).is_err());
        assert!(held_categories(0, 3, 0, 7).unwrap().is_empty());
    }

    #[test]
    fn no_pool_word_is_a_word_of_any_category_or_phrasing() {
        let mut words: Vec<&str> = Vec::new();
        for c in Category::ALL_NAMED {
            for p in [Phrasing::Seen, Phrasing::Unseen] {
                words.extend(label(c, p).split(' '));
            }
            for s in super::super::training_synonyms(c) {
                words.extend(s.split([' ', '-']));
            }
        }
        words.extend([
            "doughnut", "round", "long", "flat", "boxy", "toy", "tool", "fruit",
        ]);
        words.extend(PALETTE.iter().map(|(c, _)| *c));
        let mut pool = NOVEL_WORDS.to_vec();
        pool.sort_unstable();
        pool.dedup();
        assert_eq!(pool.len(), NOVEL_WORDS.len(), "a word twice");
        for w in NOVEL_WORDS {
            for part in w.split(' ') {
                assert!(!words.contains(&part), "{w} uses {part:?}");
                assert!(
                    Category::ALL_NAMED
                        .iter()
                        .all(|c| class_word(*c) != Some(part)),
                    "{w}: a class word"
                );
                assert!(
                    trailing_training_label(&format!("give me the {w}")).is_none(),
                    "{w}"
                );
            }
        }
    }
}
