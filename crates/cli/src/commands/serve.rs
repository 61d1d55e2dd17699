//! `mmgrasp serve`: grasps over HTTP.

use std::path::PathBuf;

use anyhow::{bail, Result};
use clap::Args;

/// The arguments of `mmgrasp serve`.
#[derive(Args)]
pub struct ServeArgs {
    /// Address to listen on (0.0.0.0:8080 to accept other machines).
    #[arg(long, default_value = "127.0.0.1:8080")]
    addr: std::net::SocketAddr,
    /// Largest request body, MiB.
    #[arg(long, default_value_t = 64)]
    max_body_mib: usize,
    /// Inferences at once.
    #[arg(long, default_value_t = 2)]
    max_concurrent: usize,
    /// Longest wait for a free inference slot before 503, s.
    #[arg(long, default_value_t = 30.0)]
    queue_timeout_s: f64,
    /// A training output folder (default: the built-in model).
    #[arg(long)]
    model: Option<PathBuf>,
    /// A `mmgrasp train --stage 2` output folder for instructions (default: the built-in one).
    #[arg(long, alias = "policy")]
    semantic: Option<PathBuf>,
}

/// Runs `mmgrasp serve`.
pub fn run(args: ServeArgs) -> Result<()> {
    let ServeArgs {
        addr,
        max_body_mib,
        max_concurrent,
        queue_timeout_s,
        model,
        semantic,
    } = args;
    if !(queue_timeout_s.is_finite() && queue_timeout_s > 0.0) {
        bail!("--queue-timeout-s must be a positive number of seconds");
    }
    let predictor = mmgrasp::service::Predictor::load(model, semantic)?;
    mmgrasp::serve::serve(
        predictor,
        mmgrasp::serve::ServerConfig {
            addr,
            max_body_bytes: max_body_mib << 20,
            max_concurrent,
            queue_timeout: std::time::Duration::from_secs_f64(queue_timeout_s),
        },
    )
}
