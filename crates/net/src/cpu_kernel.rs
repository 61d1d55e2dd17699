//! Building blocks of the CPU inference kernels ([`crate::cylinder_pointnet`],
//! [`crate::attention_inference`]): fixed-width loops over a row's channels that the compiler keeps
//! in vector registers, compiled twice — for AVX2 with FMA, chosen at run time when the CPU has
//! them, and for the x86-64 baseline (SSE2) or any other target. gemm (candle's matrix products)
//! dispatches the same way; a hand loop is needed here because the products are per neighbour
//! pair or per cylinder point, 16-128 channels wide, chained with ReLUs and gathers that would
//! otherwise each be a pass over memory. The two builds round differently in the last bits (one FMA
//! against a multiply and an add), as gemm's do: on one machine the same input gives the same
//! bytes; across CPUs with and without FMA, outputs agree to ~1e-6.

use rayon::prelude::*;

/// `a · b + c`, fused (one rounding) or not. `f32::mul_add` is a library call on CPUs without FMA,
/// so the baseline build multiplies and adds.
pub(crate) trait MulAdd {
    fn madd(a: f32, b: f32, c: f32) -> f32;
}

/// With the FMA instruction.
pub(crate) struct Fma;

impl MulAdd for Fma {
    #[inline(always)]
    fn madd(a: f32, b: f32, c: f32) -> f32 {
        a.mul_add(b, c)
    }
}

/// Multiply, then add.
pub(crate) struct Plain;

impl MulAdd for Plain {
    #[inline(always)]
    fn madd(a: f32, b: f32, c: f32) -> f32 {
        a * b + c
    }
}

/// A kernel that fills a block of consecutive output rows.
pub(crate) trait RowBlock: Sync {
    /// Channels per output row.
    fn width(&self) -> usize;
    /// Fills `out` (whole rows) starting at row `first`. Must be `#[inline(always)]` so that the
    /// AVX2 build below compiles its body.
    fn run<M: MulAdd>(&self, first: usize, out: &mut [f32]);
}

/// # Safety
/// The CPU must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn run_fma<K: RowBlock>(kernel: &K, first: usize, out: &mut [f32]) {
    kernel.run::<Fma>(first, out)
}

fn run_best<K: RowBlock>(kernel: &K, first: usize, out: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: both features were detected at run time.
        return unsafe { run_fma(kernel, first, out) };
    }
    kernel.run::<Plain>(first, out)
}

/// `rows` output rows of `kernel`, blocks of `rows_per_task` in parallel. Every row is computed
/// on its own, so the result does not depend on the number of threads.
pub(crate) fn par_rows<K: RowBlock>(kernel: &K, rows: usize, rows_per_task: usize) -> Vec<f32> {
    let width = kernel.width();
    let mut out = vec![0f32; rows * width];
    out.par_chunks_mut(rows_per_task * width)
        .enumerate()
        .for_each(|(t, block)| run_best(kernel, t * rows_per_task, block));
    out
}

/// A `[C_in, C]` matrix as `C_in` rows of C: input channel j's weights to every output.
pub(crate) fn transposed<const C: usize>(w: &[f32], c_in: usize) -> Vec<[f32; C]> {
    // candle's Linear weights are row-major [out, in].
    let mut t = vec![[0f32; C]; c_in];
    for (o, row) in w.chunks_exact(c_in).enumerate() {
        for (j, v) in row.iter().enumerate() {
            t[j][o] = *v;
        }
    }
    t
}

/// Output channels one pass of [`vecmat2`] accumulates: 2 rows × 32 lanes are 8 AVX registers,
/// which leaves room for the broadcasts; 2 × 64 or more would spill to the stack.
const OUTPUT_BLOCK: usize = 32;

/// Two rows times a matrix, `(init0 + a · W, init1 + b · W)` with `w` from [`transposed`]: both
/// rows at once, for twice the independent accumulators, in blocks of [`OUTPUT_BLOCK`] outputs
/// (C ≤ 32 or a multiple of 32).
#[inline(always)]
pub(crate) fn vecmat2<M: MulAdd, const C: usize>(
    a: &[f32],
    b: &[f32],
    w: &[[f32; C]],
    init0: &[f32; C],
    init1: &[f32; C],
) -> ([f32; C], [f32; C]) {
    if C <= OUTPUT_BLOCK {
        let (mut y0, mut y1) = (*init0, *init1);
        accumulate::<M, C>(a, b, w.iter().map(|r| &r[..]), &mut y0, &mut y1);
        return (y0, y1);
    }
    debug_assert_eq!(C % OUTPUT_BLOCK, 0);
    let (mut y0, mut y1) = ([0f32; C], [0f32; C]);
    for ob in (0..C).step_by(OUTPUT_BLOCK) {
        let block = ob..ob + OUTPUT_BLOCK;
        let mut o0: [f32; OUTPUT_BLOCK] = init0[block.clone()].try_into().expect("block");
        let mut o1: [f32; OUTPUT_BLOCK] = init1[block.clone()].try_into().expect("block");
        accumulate::<M, OUTPUT_BLOCK>(a, b, w.iter().map(|r| &r[block.clone()]), &mut o0, &mut o1);
        y0[block.clone()].copy_from_slice(&o0);
        y1[block].copy_from_slice(&o1);
    }
    (y0, y1)
}

#[inline(always)]
fn accumulate<'w, M: MulAdd, const B: usize>(
    a: &[f32],
    b: &[f32],
    w: impl Iterator<Item = &'w [f32]>,
    y0: &mut [f32; B],
    y1: &mut [f32; B],
) {
    for ((&a, &b), w) in a.iter().zip(b).zip(w) {
        let w: &[f32; B] = w.try_into().expect("B weights");
        for ((o0, o1), w) in y0.iter_mut().zip(y1.iter_mut()).zip(w) {
            *o0 = M::madd(a, *w, *o0);
            *o1 = M::madd(b, *w, *o1);
        }
    }
}

/// `e^x` for x ≤ 0 (a softmax's shifted logits), in arithmetic the compiler vectorizes (`f32::exp`
/// is a library call per element: a third of the attention pass). Cephes' `expf`: x = n ln 2 + r
/// with |r| ≤ ln 2 / 2, a degree-5 polynomial for e^r, 2^n from the exponent bits; relative error
/// under 2e-7 (tested). Below −87.3 (e^x < 1.22e-38, near the smallest normal f32) the result is that bound's; NaN stays NaN.
#[inline(always)]
pub(crate) fn exp_nonpositive(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    // ln 2 split in two so that n · LN2_HI is exact.
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    const MIN: f32 = -87.3;
    let c = if x < MIN { MIN } else { x.min(0.0) };
    // n = round(c / ln 2) = floor(c / ln 2 + 1/2); floor from truncation toward zero.
    let t = c * LOG2E + 0.5;
    let n = t as i32 as f32;
    let n = if n > t { n - 1.0 } else { n };
    let r = c - n * LN2_HI - n * LN2_LO;
    let mut p = 1.987_569_1e-4;
    for k in [
        1.398_199_9e-3,
        8.333_452e-3,
        4.166_579_6e-2,
        0.166_666_65,
        0.5,
    ] {
        p = p * r + k;
    }
    let e = (p * r * r + r + 1.0) * f32::from_bits(((n as i32 + 127) as u32) << 23);
    if x.is_nan() {
        x
    } else {
        e
    }
}

/// In place `max(x, 0)`.
#[inline(always)]
pub(crate) fn relu<const C: usize>(x: &mut [f32; C]) {
    for v in x.iter_mut() {
        *v = v.max(0.0);
    }
}

/// A slice of exactly C as a fixed-size array.
#[inline(always)]
pub(crate) fn row<const C: usize>(x: &[f32], i: usize) -> &[f32; C] {
    x[i * C..(i + 1) * C].try_into().expect("C channels")
}

/// Dispatches a width known at run time to a kernel compiled for that fixed width (8, 16, 24, 32,
/// 64 or 128 channels):
/// `with_width!(c, C => expr, fallback)` evaluates `expr` with the const `C` bound to `c` when
/// `c` is one of the compiled widths, else `fallback`.
macro_rules! with_width {
    ($c:expr, $C:ident => $body:expr, $fallback:expr) => {
        $crate::cpu_kernel::with_width!(@ $c, $C, $body, $fallback, [8, 16, 24, 32, 64, 128])
    };
    (@ $c:expr, $C:ident, $body:expr, $fallback:expr, [$($w:literal),*]) => {
        match $c {
            $($w => {
                const $C: usize = $w;
                $body
            })*
            _ => $fallback,
        }
    };
}
pub(crate) use with_width;

#[cfg(test)]
mod tests {
    use super::*;

    struct Squares;
    impl RowBlock for Squares {
        fn width(&self) -> usize {
            2
        }
        #[inline(always)]
        fn run<M: MulAdd>(&self, first: usize, out: &mut [f32]) {
            for (r, o) in out.chunks_exact_mut(2).enumerate() {
                let x = (first + r) as f32;
                o[0] = M::madd(x, x, 0.0);
                o[1] = x;
            }
        }
    }

    #[test]
    fn the_vectorized_exponential_matches_the_library_one() {
        let mut worst = 0f64;
        for i in 0..=200_000 {
            let x = -87.0 * i as f32 / 200_000.0;
            let (got, want) = (exp_nonpositive(x) as f64, (x as f64).exp());
            worst = worst.max((got - want).abs() / want);
        }
        assert!(worst < 2e-7, "relative error {worst:e}");
        assert_eq!(exp_nonpositive(0.0), 1.0);
        assert!(exp_nonpositive(-1000.0) < 1.22e-38 && exp_nonpositive(-1000.0) > 0.0);
        assert!(exp_nonpositive(f32::NAN).is_nan());
        assert_eq!(exp_nonpositive(f32::NEG_INFINITY), exp_nonpositive(-87.3));
    }

    #[test]
    fn rows_fill_in_order_whatever_the_block_size() {
        for per_task in [1, 3, 64] {
            let out = par_rows(&Squares, 7, per_task);
            let want: Vec<f32> = (0..7).flat_map(|x| [(x * x) as f32, x as f32]).collect();
            assert_eq!(out, want);
        }
    }

    #[test]
    fn both_builds_of_a_product_agree_and_the_width_dispatch_falls_back() {
        let (c_in, w) = (
            5,
            (0..5 * 8).map(|v| v as f32 * 0.1 - 1.0).collect::<Vec<_>>(),
        );
        let wt = transposed::<8>(&w, c_in);
        let (a, b) = ([1.0, -2.0, 0.5, 3.0, 0.0], [0.0, 1.0, 1.0, -1.0, 2.0]);
        let zero = [0f32; 8];
        let (fa, fb) = vecmat2::<Fma, 8>(&a, &b, &wt, &zero, &zero);
        let (pa, pb) = vecmat2::<Plain, 8>(&a, &b, &wt, &zero, &zero);
        for o in 0..8 {
            let want: f32 = (0..c_in).map(|j| a[j] * w[o * c_in + j]).sum();
            assert!((fa[o] - want).abs() < 1e-5 && (pa[o] - want).abs() < 1e-5);
            let want: f32 = (0..c_in).map(|j| b[j] * w[o * c_in + j]).sum();
            assert!((fb[o] - want).abs() < 1e-5 && (pb[o] - want).abs() < 1e-5);
        }
        assert_eq!(with_width!(32usize, C => C, 0), 32);
        assert_eq!(with_width!(20usize, C => C, 0), 0);
    }
}
