//! # mmgrasp-sensor: inputs from real sensors
//!
//! Layer 2 of mmgrasp. Reads what a robot's camera gives and checks it before the network sees it:
//! point clouds ([`cloud`]: PLY, PCD, `.npy`), RGB-D frames ([`rgbd`]: 16-bit depth PNG, registered
//! RGB, mask) with a camera file ([`camera`]: intrinsics, depth unit, hand-eye transform; or a ROS
//! [`camera_info`] YAML), the
//! workspace box ([`workspace`]). Every reader takes bytes (files and HTTP bodies alike), bounds
//! what a header may make it allocate ([`limits`]) and answers bad input with a [`SensorError`]
//! that names the input and the problem.
//!
//! Frames: clouds are in the camera's optical frame (OpenCV: x right, y down, z forward), metres;
//! [`transform::BaseFromCamera`] maps them into the robot base frame.
//!
//! ```
//! use mmgrasp_sensor::cloud::{parse_cloud, NonFinite};
//! // PCL writes a missing reading of an organised cloud as nan.
//! let pcd = b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n0 0 0.5\nnan nan nan\n";
//! let cloud = parse_cloud("scan.pcd", pcd)?;
//! assert!(cloud.clone().validated("scan.pcd", NonFinite::Reject).is_err());
//! let (kept, report) = cloud.validated("scan.pcd", NonFinite::Drop)?;
//! assert_eq!((kept.points.len(), report.dropped_non_finite), (1, 1));
//! # Ok::<(), mmgrasp_sensor::SensorError>(())
//! ```

pub mod camera;
pub mod camera_info;
pub mod cloud;
pub mod config;
pub mod depth_float;
pub mod depth_npy;
pub mod error;
pub mod limits;
mod lzf;
pub mod pcd;
pub mod plausible;
pub mod rgbd;
pub mod rgbd_folder;
pub mod segmentation;
pub mod transform;
pub mod workspace;

pub use camera::{Camera, CameraFile};
pub use cloud::{NonFinite, PointCloud};
pub use error::{ErrorKind, SensorError};
pub use transform::BaseFromCamera;
pub use workspace::{Frame, Workspace};
