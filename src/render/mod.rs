//! Rendering: cameras, materials, lights and sky, integrators, film.

pub mod camera;
pub mod filter;
pub mod material;
pub mod microfacet;
pub mod sampler;
pub mod sampling;
pub mod sky;
