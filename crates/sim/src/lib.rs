//! Layer 5 of mmgrasp: the instruction-driven grasping simulation of the seed paper's Table III, on
//! rapier3d. So far: the UR5's kinematics ([`ur5`]), the parallel-jaw gripper in a world set up to
//! hold a grip ([`gripper`]) and the three fixed cameras of the reference environment
//! ([`cameras`]); rendering, episodes and the `mmgrasp sim` command build on them (issue 6).

pub mod cameras;
pub mod episode;
pub mod execute;
pub mod gripper;
pub mod observe;
pub mod policy;
pub mod scene;
pub mod shapes;
pub mod ur5;
