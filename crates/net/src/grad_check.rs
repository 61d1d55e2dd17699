//! The check the candle traps call for: after one backward pass, every trainable parameter has a
//! finite, non-zero gradient (candle 0.11's `LayerNorm`, `softmax_last_dim` and `rms_norm` silently
//! give none). Used by the unit tests of every module and by the Stage-1 test of every configuration.

use candle_core::backprop::GradStore;
use candle_nn::VarMap;

/// Panics naming the first parameter of `map` whose gradient is missing, non-finite or all zero.
/// Parameters for which `skip(name)` is true are not checked.
pub fn assert_every_parameter_learns(map: &VarMap, grads: &GradStore, skip: impl Fn(&str) -> bool) {
    let data = map.data().lock().expect("var map lock");
    assert!(!data.is_empty(), "no parameters");
    for (name, var) in data.iter() {
        if skip(name) {
            continue;
        }
        let g: Vec<f32> = grads
            .get(var)
            .unwrap_or_else(|| panic!("{name}: no gradient"))
            .flatten_all()
            .and_then(|t| t.to_dtype(candle_core::DType::F32))
            .and_then(|t| t.to_vec1())
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(
            g.iter().all(|v| v.is_finite()),
            "{name}: non-finite gradient"
        );
        assert!(g.iter().any(|v| *v != 0.0), "{name}: zero gradient");
    }
}

/// `max |a − b|` over two tensors of one shape (for the tests' comparisons). Panics on a shape or
/// dtype mismatch.
pub fn max_abs_diff(a: &candle_core::Tensor, b: &candle_core::Tensor) -> f32 {
    (a - b)
        .and_then(|d| d.abs())
        .and_then(|d| d.flatten_all())
        .and_then(|d| d.max(0))
        .and_then(|d| d.to_dtype(candle_core::DType::F32))
        .and_then(|d| d.to_scalar::<f32>())
        .unwrap_or_else(|e| panic!("max_abs_diff: {e}"))
}
