//! # mmgrasp-net: the seed paper's network in candle
//!
//! Work in progress (issue 4): the multi-manifold operations of Sec. III-D come first, with their
//! gradients checked against float64 references.

pub mod manifold;
pub mod ops;
