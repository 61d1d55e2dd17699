//! The object library: procedural categories, their splits, and meshes loaded from files.

pub mod category;
pub mod library;
pub mod mesh_solid;
pub mod object;
pub mod shape;

pub use category::{Affordance, Category, ObjectSplit, ShapeWord, PALETTE};
pub use library::{LibraryConfig, ObjectInfo, ObjectLibrary};
pub use object::{Object, Part};
pub use shape::Shape;
