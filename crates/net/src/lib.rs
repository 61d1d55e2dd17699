//! # mmgrasp-net: the seed paper's network in candle
//!
//! Work in progress (issue 4): the multi-manifold operations of Sec. III-D (eq. 14-19) and the
//! shared-attention layer of Sec. III-B (eq. 9) come first, with their gradients checked.

pub mod attention;
pub mod collision;
pub mod encoder;
pub mod fused;
pub mod generation;
pub mod grad_check;
pub mod grasp_head;
pub mod hierarchy;
pub mod input;
pub mod loss;
pub mod manifold;
pub mod model;
pub mod norm;
pub mod ops;
pub mod seeded;
pub mod targets;
pub mod train;
