//! # mmgrasp-data: the GraspNet-1Billion on-disk layout
//!
//! One reader and writer for real GraspNet-1Billion data and for mmgrasp's synthetic benchmark:
//! scene folders, per-frame annotation XML (object poses in that frame's camera), camera matrices as
//! `.npy`, object models (PLY points, OBJ meshes, the text SDF), and depth / RGB / label PNGs.
//!
//! Units: metres, except depth PNGs (uint16 millimetres, divided by `factor_depth` = 1000).

pub mod annotation;
pub mod atomic;
pub mod camera;
pub mod error;
pub mod image;
pub mod labels;
pub mod layout;
pub mod mesh;
pub mod npy;
pub mod writer;

pub use annotation::ObjectPose;
pub use camera::Intrinsics;
pub use error::{DataError, DecodeError};
pub use layout::{Camera, GraspNetRoot};
pub use mesh::TriMesh;
