//! Layer 5 of mmgrasp: the instruction-driven grasping simulation of the seed paper's Table III, on
//! rapier3d: the UR5's kinematics ([`ur5`]), the parallel-jaw gripper in a world set up to hold a
//! grip ([`gripper`]), the objects' physics pieces ([`shapes`]), the settled clutter ([`scene`]),
//! the three fixed cameras ([`cameras`], [`observe`]), one grasp attempt ([`execute`]) and what its contacts reach ([`reach`]), a trial
//! ([`episode`]), the policies that need no network ([`policy`]) and the ground-truth ceiling
//! ([`oracle`]). The `mmgrasp sim` command
//! (crate `mmgrasp`) adds the network's policies, recording and demonstrations.

pub mod arm;
pub mod cameras;
pub mod episode;
pub mod execute;
pub mod gripper;
pub mod metrics;
pub mod observe;
pub mod oracle;
pub mod policy;
pub mod reach;
pub mod scene;
pub mod shapes;
pub mod speed;
pub mod ur5;
