//! Geometry: indexed triangle meshes, PLY and OBJ files, analytic primitives.

pub mod instance_file;
pub mod mesh;

pub use mesh::{Mesh, MeshStats};
