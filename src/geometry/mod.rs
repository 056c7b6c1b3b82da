//! Geometry: indexed triangle meshes, PLY and OBJ files, analytic primitives.

pub mod instance_file;
pub mod mesh;
pub mod obj;
pub mod ply;
pub mod primitives;
pub mod tangent;

pub use mesh::{Mesh, MeshStats};
pub use primitives::Analytic;
