//! # mmgrasp
//!
//! Instruction-conditioned 6-DoF grasping in Rust. This crate is the application layer (the `mmgrasp`
//! binary) and the one library to embed: it re-exports every layer below it.
//!
//! | layer | crate | what |
//! |---|---|---|
//! | 1 | [`geometry`] | grasps, frames, SDF, gripper collision, force closure |
//! | 2 | [`data`] | the GraspNet on-disk layout, meshes, images |
//! | 3 | [`eval`] | the GraspNet-1Billion AP protocol |

pub use mmgrasp_data as data;
pub use mmgrasp_eval as eval;
pub use mmgrasp_geometry as geometry;

pub mod bench;
pub mod scene_list;
