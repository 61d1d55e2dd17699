//! The process's memory allocator, tuned for tensor work.
//!
//! glibc's malloc gives every freed block over 128 KiB back to the kernel and maps fresh zeroed
//! pages for the next one. A forward pass of the geometric branch allocates and frees thousands of
//! such tensors, so the kernel zeroes pages over and over: on a 20k-point `mmgrasp predict` 61 000
//! page faults, and page faulting was about half of the main thread's time (perf, 2026-12-17).
//! Keeping freed memory in the heap for reuse cut the faults to 16 600 and the whole process from
//! 349 to 313 ms (`perf stat -r 5`, dev profile). The resident size grows only by what is touched.

/// Blocks up to this size come from the heap (glibc's ceiling for the setting on 64-bit), bytes.
pub const MMAP_THRESHOLD_BYTES: i32 = 32 << 20;
/// Free memory at the top of the heap kept before giving it back, bytes.
pub const TRIM_THRESHOLD_BYTES: i32 = 1 << 30;
/// Extra heap asked for on each growth, so that a burst of allocations grows it once, bytes.
pub const TOP_PAD_BYTES: i32 = 256 << 20;

/// Tunes glibc's malloc as above (the `mmgrasp` binary does this first). A library user whose
/// process does tensor work may call it too; it is process-wide, so it is never done implicitly.
/// Does nothing on other C libraries.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes malloc's tuning parameters; it is called before other threads
    // allocate, and every value is within glibc's documented ranges.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES);
        libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES);
        libc::mallopt(libc::M_TOP_PAD, TOP_PAD_BYTES);
    }
}
