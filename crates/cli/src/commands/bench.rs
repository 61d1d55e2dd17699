//! `mmgrasp bench`: the evaluator against the official tool's figures.

use anyhow::Result;
use clap::Args;

/// The arguments of `mmgrasp bench`.
#[derive(Args)]
pub struct BenchArgs {
    /// Fewer repetitions (for a smoke run).
    #[arg(long)]
    quick: bool,
}

/// Runs `mmgrasp bench`.
pub fn run(args: BenchArgs) -> Result<()> {
    let BenchArgs { quick } = args;
    println!("benchmarking the evaluator (peer figures: graspnetAPI 1.2.11 on a 2-core machine)");
    print!(
        "{}",
        crate::app::eval_bench::table(&crate::app::eval_bench::run_eval_bench(quick)?)
    );
    Ok(())
}
