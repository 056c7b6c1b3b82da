//! Rendering: cameras, materials, lights and sky, integrators, film.

pub mod material;
pub mod microfacet;
pub mod sampling;
