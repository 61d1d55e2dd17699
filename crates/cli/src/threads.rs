//! Thread counts fixed once per process.
//!
//! candle 0.11 decides how many threads a CPU matrix product gets on every call: without
//! `RAYON_NUM_THREADS` it counts the physical cores through `num_cpus::get_physical`, which reads
//! and parses `/proc/cpuinfo` each time. In the object reasoner's training (many small products)
//! that was about 18 % of the process's time (perf, 2026-12-17: `show_cpuinfo`, `vsnprintf` and
//! their kin). Setting the variable to the count candle would find makes the call a lookup; rayon's
//! own pool is built first (its default size, all logical cores, or `--threads`), so nothing else
//! changes.
//!
//! Several learners training side by side (Stage 2's three) are better off with single-threaded
//! tensor ops: candle's parallel element-wise ops meet at a spinning barrier, and with three
//! learners on two cores 26 % of the time went to spinning in `BarrierGuard::drop`; an epoch of the
//! learner took 367 s, and 56-67 s with `CANDLE_NUM_THREADS=1 RAYON_NUM_THREADS=1`
//! (2026-12-17, the same samples).

/// How the process's tensor work is threaded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TensorThreads {
    /// Each op may use the cores (one model at a time).
    PerOp,
    /// One thread per op (several learners train side by side, one thread each).
    OnePerOp,
}

/// Builds rayon's global pool (`pool` threads, default all logical cores) and pins candle's
/// per-op thread counts as above (the `mmgrasp` binary does this first; a library user may call it
/// at start-up). Variables already set are left alone.
pub fn pin_thread_counts(
    pool: Option<usize>,
    ops: TensorThreads,
) -> Result<(), rayon::ThreadPoolBuildError> {
    let per_product = match ops {
        TensorThreads::PerOp => candle_core::utils::get_num_threads(),
        TensorThreads::OnePerOp => 1,
    };
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(n) = pool {
        builder = builder.num_threads(n);
    }
    // Before the variables exist, so rayon keeps its own default.
    builder.build_global()?;
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        // SAFETY: called at start-up, before any other thread reads the environment (rayon's
        // workers never do).
        unsafe { std::env::set_var("RAYON_NUM_THREADS", per_product.to_string()) };
    }
    if ops == TensorThreads::OnePerOp && std::env::var_os("CANDLE_NUM_THREADS").is_none() {
        // SAFETY: as above.
        unsafe { std::env::set_var("CANDLE_NUM_THREADS", "1") };
    }
    Ok(())
}
