//! # mmgrasp-synth: a synthetic GraspNet
//!
//! Procedural objects with semantic attributes, cluttered scenes settled with rapier, ray-cast
//! RGB-D and segmentation, and dense GraspNet-style labels computed with the evaluator's own gripper,
//! collision and force-closure code, all written in the GraspNet on-disk layout.

pub use mmgrasp_data::atomic;
pub mod generate;
pub mod instructions;
pub mod labels;
pub mod objects;
pub mod render;
pub mod scene;
