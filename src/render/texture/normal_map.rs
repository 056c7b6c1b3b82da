//! Tangent-space normal maps (MikkTSpace convention): a texel's RGB holds
//! `(x, y, z) / 2 + 1/2` in the frame `(T, B, N)` of the interpolated
//! tangent, bitangent `B = sign * cross(N, T)` and shading normal `N`.
//! The decoding lives with the tangent frames (`geometry::tangent`), so
//! the maps baked for coarse levels of detail (`lod::bake`) encode with
//! its exact inverse.

pub use crate::geometry::tangent::{bend, encode, tangent_frame};
