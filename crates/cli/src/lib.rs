//! # mmgrasp
//!
//! Instruction-conditioned 6-DoF grasping in Rust. This crate is the application layer (the `mmgrasp`
//! binary) and the one library to embed: it re-exports every layer below it.
//!
//! | layer | crate | what |
//! |---|---|---|
//! | 1 | [`geometry`] | grasps, frames, SDF, gripper collision, force closure |
//! | 2 | [`data`] | the GraspNet on-disk layout, meshes, images |
//! | 2 | [`synth`] | the synthetic GraspNet: objects, scenes, rendering, labels |
//! | 3 | [`eval`] | the GraspNet-1Billion AP protocol |
//! | 3 | [`baseline`] | classical detectors: antipodal sampler, label oracle |
//! | 4 | [`net`] | the seed paper's network (geometric branch, Stage 1) |
//! | 4 | [`semantic`] | its semantic branch and policy (encoders, eq. 1-5 and 8, Stage 2) |
//! | 2 | [`sensor`] | real sensor input: PLY / PCD / NPY clouds, RGB-D with a camera file, workspace, hand-eye |
//! | 5 | [`sim`] | the instruction-driven grasping simulation (UR5, gripper, cameras, trials) |
//!
//! The application layer: [`service`] (one prediction from checked sensor input to a
//! [`report::GraspReport`], models loaded once), [`predict`] (`mmgrasp predict`), [`serve`]
//! (`mmgrasp serve`, HTTP), [`show`] (pictures), [`model`] and [`instructed`] (loading the shipped
//! or a trained model pair), [`detect`] (a detector over a dataset, for `mmgrasp eval`),
//! [`allocator`]. What only the binary's commands need lives in the binary. Frames and units:
//! `docs/frames.md`.

pub use mmgrasp_baseline as baseline;
pub use mmgrasp_data as data;
pub use mmgrasp_eval as eval;
pub use mmgrasp_geometry as geometry;
pub use mmgrasp_net as net;
pub use mmgrasp_semantic as semantic;
pub use mmgrasp_sensor as sensor;
pub use mmgrasp_sim as sim;
pub use mmgrasp_synth as synth;

pub mod allocator;
pub mod detect;
pub mod instructed;
pub mod model;
pub mod predict;
pub mod report;
pub mod serve;
pub mod service;
pub mod show;
pub mod threads;
