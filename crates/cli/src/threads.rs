//! Thread counts fixed once per process.
//!
//! candle 0.11 decides how many threads a CPU matrix product gets on every call: without
//! `RAYON_NUM_THREADS` it counts the physical cores through `num_cpus::get_physical`, which reads
//! and parses `/proc/cpuinfo` each time. In the object reasoner's training (many small products)
//! that was about 18 % of the process's time (perf, 2026-12-17: `show_cpuinfo`, `vsnprintf` and
//! their kin). Setting the variable to the count candle would find makes the call a lookup; rayon's
//! own pool is built first with its default (all logical cores), so nothing else changes.

/// Pins candle's per-product thread count as above (the `mmgrasp` binary does this first; a
/// library user may call it at start-up). Does nothing when `RAYON_NUM_THREADS` is already set.
pub fn pin_thread_counts() {
    if std::env::var_os("RAYON_NUM_THREADS").is_some() {
        return;
    }
    let per_product = candle_core::utils::get_num_threads();
    // rayon's global pool with its default size, before the variable exists (an error only means
    // it was already built).
    let _ = rayon::ThreadPoolBuilder::new().build_global();
    // SAFETY: called at start-up, before any other thread reads the environment.
    unsafe { std::env::set_var("RAYON_NUM_THREADS", per_product.to_string()) };
}
