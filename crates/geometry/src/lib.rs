//! # mmgrasp-geometry: grasps, frames and the physics of a parallel-jaw grasp
//!
//! The lowest layer of mmgrasp. Everything here is plain `f64` geometry with no learning and no I/O
//! beyond the two file formats that grasps and signed distance fields travel in.
//!
//! ## Units and frames
//! All lengths are metres, all angles radians unless a name says `_deg`.
//!
//! | frame | convention |
//! |---|---|
//! | **camera** | OpenCV: x right, y down, z forward (out of the lens). Predictions and GraspNet annotations live here. |
//! | **object** | the model's own coordinates (`models/%03d/*`). A pose `T_cam_obj` maps object → camera. |
//! | **table** | z up, the table top at z = 0. `cam0_wrt_table` maps camera 0 → table. |
//! | **gripper** | origin at the grasp point `t`; x = approach (pointing into the object), y = closing axis (jaw to jaw), z = x × y (the finger "height" axis). |
//! | **SDF grid** | voxel indices `ijk`; object = `origin + resolution · ijk` (no rotation). |
//!
//! A [`Grasp`] stores `R = [x y z]` (columns are the gripper axes in the camera frame) and the translation
//! `t`. The jaws close around the point `t + depth · x`; the fingers reach from `x = -0.02` (the palm face)
//! to `x = depth` (the finger tips); see [`gripper`].

pub mod approach_cone;
pub mod clusters;
pub mod contact;
pub mod error;
pub mod force_closure;
pub mod grasp;
pub mod grip;
pub mod gripper;
pub mod gripper_mesh;
pub mod gripper_spec;
pub mod group;
pub mod local_geometry;
pub mod manifold;
pub mod neighbour_clearance;
pub mod npy_guard;
pub mod reference_sort;
pub mod refine;
pub mod sampling;
pub mod sdf;
pub mod table;
pub mod table_clearance;
pub mod views;
pub mod voxel;
pub mod workspace;

pub use error::GeometryError;
pub use grasp::{Grasp, GRASP_COLUMNS};
pub use group::GraspGroup;
pub use nalgebra::{Isometry3, Matrix3, Matrix4, Point3, Rotation3, UnitQuaternion, Vector3};
pub use sdf::{OutOfGrid, Sdf};
