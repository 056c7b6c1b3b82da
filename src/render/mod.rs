//! Rendering: cameras, materials, lights and sky, integrators, film.
//!
//! [`render_world`] matches the integrator once and runs the
//! monomorphised tile loop of [`film::render`].

pub mod atmosphere;
pub mod camera;
pub mod film;
pub mod filter;
pub mod integrator;
pub mod light;
pub mod material;
pub mod microfacet;
pub mod path;
pub mod record;
pub mod sampler;
pub mod sky;
pub mod spawn;
pub mod warp;
pub mod whitted;
pub mod world;

pub use film::{Film, FilmSettings};
pub use integrator::IntegratorKind;
pub use world::World;

/// Renders `world` with the integrator `kind`.
pub fn render_world(
    world: &World,
    kind: IntegratorKind,
    max_depth: u32,
    settings: &FilmSettings,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Film {
    match kind {
        IntegratorKind::Path => {
            film::render(world, &path::PathTracer::new(max_depth), settings, progress)
        }
        IntegratorKind::Whitted => {
            film::render(world, &whitted::Whitted::new(max_depth), settings, progress)
        }
    }
}
