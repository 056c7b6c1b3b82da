//! Rendering: cameras, materials, lights and sky, integrators, film.

pub mod sampling;
