//! # mmgrasp-eval: the GraspNet-1Billion AP protocol
//!
//! A faithful, fast re-implementation of graspnetAPI 1.2.11's evaluator: per frame, width clipping,
//! NMS, object assignment, top-K pooling, the gripper collision / emptiness check, dex-net force closure
//! and precision@k; per dataset, AP / AP0.8 / AP0.4 per split. Its numbers are checked bit for bit
//! against the official tool's outputs (`tests/oracle.rs`).
//!
//! Where the official code is nondeterministic, the default reproduces its behaviour with a seed, and
//! [`EvalOptions::deterministic`] switches to exact, documented alternatives (see `docs` on each field).

pub mod aggregate;
pub mod boxes;
pub mod dataset;
pub mod frame;
pub mod judged;
pub mod precision;
pub mod protocol;
pub use mmgrasp_geometry::table;

pub use aggregate::{ApSummary, Split};
pub use dataset::{
    evaluate_dataset, frame_scene, scene_objects, DatasetEval, EvalError, EvalRequest, FrameReport,
    ModelCache, SceneReport,
};
pub use frame::{
    evaluate_frame, grasp_quality, judge_each_grasp, EvalObject, EvaluatedGrasp, FrameEval,
    FrameScene,
};
pub use judged::{read_grasp_log, GraspLog, Judged, JudgedGrasp};
pub use precision::PrecisionMatrix;
pub use protocol::EvalOptions;
