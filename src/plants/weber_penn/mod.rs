//! Weber and Penn's parametric trees (*Creation and rendering of realistic
//! trees*, SIGGRAPH 1995): a trunk, recursive levels of branches whose
//! counts, lengths, angles and curvature follow per-level parameters, the
//! crown's silhouette set by a shape ratio function or pruned to an
//! envelope, and leaves as textured cards on the last level.
//!
//! `params.rs` holds the parameters and the presets, `shape.rs` the shape
//! ratio functions, `stem.rs` the growth. The result is a
//! [`Skeleton`], meshed at any level of detail.
//!
//! ```text
//! sylva grow --preset quaking_aspen --seed 3 -o aspen.ply
//! ```

pub mod params;
pub mod shape;
pub mod stem;

pub use params::{Overrides, PRESETS, Params};
pub use shape::Shape;

use crate::plants::{GrowError, Skeleton};

/// Grows one tree: a pure function of the parameters and the seed.
pub fn grow(p: &Params, seed: u64) -> Result<Skeleton, GrowError> {
    p.validate()?;
    stem::Grower::new(p, seed).run()
}
