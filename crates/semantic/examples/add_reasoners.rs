//! Adds reasoners trained apart (each a `reasoner.safetensors` of `train --stage 2 --reasoner-only`
//! or `reasoner_variants`) to a saved semantic branch as members of its reasoner ensemble, keeping
//! everything else, its policy included, as it is: the policy's choice within an object does not
//! depend on the box probabilities (their log is one constant per object in eq. 8's logits), so
//! only which object is meant changes.
//!
//! `cargo run --release -p mmgrasp-semantic --example add_reasoners -- SEMANTIC_DIR OUT_DIR [--replace] [--unknown-names] W1 [W2...]`
//! (SEMANTIC_DIR: a folder with `config.json` and `model.safetensors` whose configuration has the
//! reasoner; the members' configuration must be its reasoner's; `--replace`: the given reasoners
//! become the whole ensemble, the branch's own members are dropped; `--unknown-names`: the members
//! also read the Unknown split's category names, `SemanticConfig::unknown_names`)

use std::collections::HashMap;
use std::path::PathBuf;

use anyhow::{bail, Context};
use candle_core::{Device, Tensor};
use mmgrasp_semantic::branch::{reasoner_prefix, REASONER_PATH};
use mmgrasp_semantic::stage2::Stage2Config;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let dir = PathBuf::from(args.next().context("SEMANTIC_DIR")?);
    let out = PathBuf::from(args.next().context("OUT_DIR")?);
    let rest: Vec<String> = args.collect();
    let replace = rest.iter().any(|a| a == "--replace");
    let unknown_names = rest.iter().any(|a| a == "--unknown-names");
    let members: Vec<PathBuf> = rest
        .iter()
        .filter(|a| *a != "--replace" && *a != "--unknown-names")
        .map(PathBuf::from)
        .collect();
    if members.is_empty() {
        bail!("no reasoner to add");
    }
    let mut cfg: Stage2Config = serde_json::from_slice(&std::fs::read(dir.join("config.json"))?)?;
    if cfg.model.reasoner.is_none() {
        bail!("{} has no object reasoner", dir.display());
    }
    let dev = Device::Cpu;
    let mut tensors: HashMap<String, Tensor> =
        candle_core::safetensors::load(dir.join("model.safetensors"), &dev)?;
    let shapes = |prefix: &str, t: &HashMap<String, Tensor>| -> Vec<(String, Vec<usize>)> {
        let mut v: Vec<_> = t
            .iter()
            .filter_map(|(k, x)| Some((k.strip_prefix(prefix)?.to_owned(), x.dims().to_vec())))
            .collect();
        v.sort();
        v
    };
    let first = shapes(&reasoner_prefix(0), &tensors);
    if replace {
        let own: Vec<String> = (0..cfg.model.reasoners).map(reasoner_prefix).collect();
        tensors.retain(|k, _| !own.iter().any(|p| k.starts_with(p.as_str())));
        cfg.model.reasoners = 0;
    }
    for (j, path) in members.iter().enumerate() {
        let i = cfg.model.reasoners + j;
        let member = candle_core::safetensors::load(path, &dev)
            .with_context(|| format!("reading {}", path.display()))?;
        if shapes("", &member) != first {
            bail!(
                "{}: not a reasoner of {}'s configuration (its tensors differ from {REASONER_PATH}'s)",
                path.display(),
                dir.display()
            );
        }
        for (k, t) in member {
            tensors.insert(format!("{}{k}", reasoner_prefix(i)), t);
        }
    }
    cfg.model.reasoners += members.len();
    cfg.model.unknown_names = unknown_names;
    if let Some(t) = cfg.model.not_found_threshold.take() {
        // It was chosen for the old members' probabilities, not the new mean's.
        println!("\"not found\" threshold {t} dropped: choose one for the ensemble");
    }
    std::fs::create_dir_all(&out)?;
    candle_core::safetensors::save(&tensors, out.join("model.safetensors"))?;
    std::fs::write(out.join("config.json"), serde_json::to_vec_pretty(&cfg)?)?;
    println!(
        "{}: {} reasoners ({} added{})",
        out.display(),
        cfg.model.reasoners,
        members.len(),
        if replace {
            ", the branch's own dropped"
        } else {
            ""
        }
    );
    Ok(())
}
