//! Layer 5 of mmgrasp: the instruction-driven grasping simulation of the seed paper's Table III, on
//! rapier3d. This first part holds the UR5's kinematics ([`ur5`]); the world, the gripper, the
//! cameras and the episodes build on it (issue 6).

pub mod gripper;
pub mod ur5;
