//! # mmgrasp-net: the seed paper's network in candle
//!
//! The geometric branch (Stage 1): the shared-attention encoder (eq. 9, [`encoder`], [`attention`]),
//! scene-aware generation (eq. 10-13, [`generation`], [`view_head`]), cylinder groups and the grasp
//! heads (eq. 6, [`grasp_head`]), the multi-manifold regulariser (eq. 14-19, [`manifold`]), the losses
//! (eq. 7, 16, 17, [`loss`]) and training ([`train`]); [`model::GeometricBranch`] ties them together.

pub mod adam;
pub mod attention;
mod attention_inference;
pub mod checkpoint;
pub mod collision;
mod cpu_kernel;
pub mod cylinder_pointnet;
pub mod ema;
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
pub mod train_log;
pub mod validation;
pub mod view_head;
