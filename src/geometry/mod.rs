//! Geometry: indexed triangle meshes, PLY, OBJ and glTF files, analytic primitives.

pub mod gltf;
pub mod instance_file;
pub mod mesh;
pub mod obj;
pub mod ply;
pub mod primitives;
pub mod tangent;

pub use mesh::{Mesh, MeshStats};
pub use primitives::Analytic;
