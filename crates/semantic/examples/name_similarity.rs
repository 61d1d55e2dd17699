//! The training names nearest each phrase by the text encoder's sentence embedding, as
//! [`mmgrasp_semantic::nearest_name`] ranks them: which name an unfamiliar word is asked again by.
//!
//! `cargo run --release -p mmgrasp-semantic --example name_similarity -- PHRASE...`
//!
//! `... -- --synonym-margins`: each training synonym against the other training names, as
//! [`mmgrasp_semantic::nearest_name::MIN_SIMILARITY`] and
//! [`mmgrasp_semantic::nearest_name::SECOND_MARGIN`] were derived: its similarity to the nearest
//! name of another category, and, where that name is nearer than every other name of its own
//! category, by how much its own category trails.

use candle_core::Device;
use mmgrasp_semantic::nearest_name::training_names;
use mmgrasp_synth::objects::category::Category;

fn main() -> anyhow::Result<()> {
    let home = mmgrasp_semantic::assets::ModelHome::from_env();
    let text = mmgrasp_semantic::text::TextEncoder::load(&home.text_model(), &Device::Cpu)?;
    let names = training_names(&Category::ALL_NAMED);
    let labels: Vec<&str> = names.iter().map(|(_, n)| *n).collect();
    let vectors = text.encode(&labels)?.sentence.to_vec2::<f32>()?;
    if std::env::args().nth(1).as_deref() == Some("--synonym-margins") {
        return synonym_margins(&names, &vectors);
    }
    for phrase in std::env::args().skip(1) {
        let v = text
            .encode(&[phrase.as_str()])?
            .sentence
            .squeeze(0)?
            .to_vec1::<f32>()?;
        let mut sims: Vec<(f32, &str, Category)> = vectors
            .iter()
            .zip(&names)
            .map(|(n, (c, name))| (v.iter().zip(n).map(|(a, b)| a * b).sum(), *name, *c))
            .collect();
        sims.sort_by(|a, b| b.0.total_cmp(&a.0));
        let top: Vec<String> = sims
            .iter()
            .take(6)
            .map(|(s, n, c)| format!("{n} ({}) {s:.2}", c.label()))
            .collect();
        println!("{phrase}: {}", top.join(", "));
    }
    Ok(())
}

/// The cosine of two unit vectors.
fn cosine(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// See the file's doc: one line per training synonym, then the two statistics.
fn synonym_margins(names: &[(Category, &str)], vectors: &[Vec<f32>]) -> anyhow::Result<()> {
    let mut wrong_category = Vec::new();
    let mut trailing = Vec::new();
    for (i, (c, name)) in names.iter().enumerate() {
        if !mmgrasp_synth::instructions::training_synonyms(*c).contains(name) {
            continue;
        }
        // The best similarity to the other names of `c` (leaving itself out) and of the others.
        let best = |own: bool| {
            names
                .iter()
                .zip(vectors)
                .enumerate()
                .filter(|(j, ((k, _), _))| *j != i && (*k == *c) == own)
                .map(|(j, (_, v))| (cosine(&vectors[i], v), names[j].1))
                .max_by(|a, b| a.0.total_cmp(&b.0))
                .expect("names")
        };
        let ((own, own_name), (other, other_name)) = (best(true), best(false));
        // MIN_SIMILARITY's statistic: the most similar label (not synonym) of another category.
        let label = names
            .iter()
            .zip(vectors)
            .filter(|((k, n), _)| *k != *c && *n == k.label())
            .map(|(_, v)| cosine(&vectors[i], v))
            .fold(f32::MIN, f32::max);
        wrong_category.push(label);
        let note = if other > own {
            trailing.push(other - own);
            format!(", its own category {:.2} behind", other - own)
        } else {
            String::new()
        };
        println!(
            "{name} ({}): own {own_name} {own:.2}, other {other_name} {other:.2}{note}",
            c.label()
        );
    }
    let median = |v: &mut Vec<f32>| {
        v.sort_by(f32::total_cmp);
        v[v.len() / 2]
    };
    println!(
        "median similarity to another category's nearest label: {:.2} ({} synonyms)",
        median(&mut wrong_category),
        wrong_category.len()
    );
    trailing.sort_by(f32::total_cmp);
    let row: Vec<String> = trailing.iter().map(|d| format!("{d:.2}")).collect();
    println!(
        "nearest name of another category: {} synonyms, their own category behind by {}",
        trailing.len(),
        row.join(", ")
    );
    Ok(())
}
