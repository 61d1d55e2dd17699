//! The training names nearest each phrase by the text encoder's sentence embedding, as
//! [`mmgrasp_semantic::nearest_name`] ranks them: which name an unfamiliar word is asked again by.
//!
//! `cargo run --release -p mmgrasp-semantic --example name_similarity -- PHRASE...`

use candle_core::Device;
use mmgrasp_semantic::nearest_name::training_names;
use mmgrasp_synth::objects::category::Category;

fn main() -> anyhow::Result<()> {
    let home = mmgrasp_semantic::assets::ModelHome::from_env();
    let text = mmgrasp_semantic::text::TextEncoder::load(&home.text_model(), &Device::Cpu)?;
    let names = training_names(&Category::ALL_NAMED);
    let labels: Vec<&str> = names.iter().map(|(_, n)| *n).collect();
    let vectors = text.encode(&labels)?.sentence.to_vec2::<f32>()?;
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
