//! Sylva: a ray tracer for very large plant ecosystems.
//!
//! The pipeline, one module per stage (see `docs/DESIGN.md`):
//! `scene` (file format) -> `lsystem` (plants) -> `ecosystem` (placement)
//! -> `lod` -> `accel` (BVH) -> `render` (integrators) -> `output` (images).

pub mod accel;
pub mod bench;
pub mod ecosystem;
pub mod export;
pub mod farm;
pub mod geometry;
pub mod input;
pub mod lod;
pub mod lsystem;
pub mod output;
pub mod plants;
pub mod render;
pub mod scene;
pub mod sys;
pub mod texgen;
