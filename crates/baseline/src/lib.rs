//! # mmgrasp-baseline: the floor and the ceiling
//!
//! - [`antipodal`]: a classical detector on the observed point cloud alone (normals, friction cone,
//!   collision against the cloud), the kind GPD and PointNetGPD start from.
//! - [`oracle`]: the ground-truth label grasps of a frame (what a perfect detector would output).

pub mod antipodal;
pub mod cloud;
pub mod oracle;
