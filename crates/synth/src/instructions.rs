//! Instructions for a scene's objects, from the templates of the reference environment.

use rand::{Rng, SeedableRng};
use serde::Serialize;

use crate::objects::{Affordance, ObjectLibrary, ShapeWord};
use crate::scene::SettledScene;

/// One instruction and the objects that satisfy it.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Instruction {
    /// The text.
    pub text: String,
    /// The object it was written for.
    pub target: u32,
    /// Every object in the scene it fits.
    pub satisfied_by: Vec<u32>,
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

/// Three instructions per object: by label, by colour (or round shape), by affordance.
pub fn scene_instructions(
    library: &ObjectLibrary,
    scene: &SettledScene,
    seed: u64,
) -> Vec<Instruction> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let objs: Vec<_> = scene
        .placements
        .iter()
        .map(|p| &library.objects[p.object_id as usize])
        .collect();
    let mut out = Vec::new();
    for o in &objs {
        let by_label: Vec<u32> = objs
            .iter()
            .filter(|x| x.category == o.category)
            .map(|x| x.id)
            .collect();
        let verb = ["give me the", "pick up the", "grasp the"][rng.random_range(0..3)];
        out.push(Instruction {
            text: format!("{verb} {}", o.category.label()),
            target: o.id,
            satisfied_by: by_label,
        });
        let (text, fits): (String, Vec<u32>) =
            if o.category.shape_word() == ShapeWord::Round && rng.random_bool(0.3) {
                (
                    "grasp a round object".into(),
                    objs.iter()
                        .filter(|x| x.category.shape_word() == ShapeWord::Round)
                        .map(|x| x.id)
                        .collect(),
                )
            } else {
                (
                    format!("I want a {} object", o.colour),
                    objs.iter()
                        .filter(|x| x.colour == o.colour)
                        .map(|x| x.id)
                        .collect(),
                )
            };
        out.push(Instruction {
            text,
            target: o.id,
            satisfied_by: fits,
        });
        // Objects loaded from mesh files have no known use.
        let Some(&a) = o.category.affordances().first() else {
            continue;
        };
        let fits = objs
            .iter()
            .filter(|x| x.category.affordances().contains(&a))
            .map(|x| x.id)
            .collect();
        out.push(Instruction {
            text: format!("get something to {}", affordance_words(a)),
            target: o.id,
            satisfied_by: fits,
        });
    }
    out
}
