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
pub mod merge;
pub mod microfacet;
pub mod path;
pub mod record;
pub mod region;
pub mod sampler;
pub mod sky;
pub mod spawn;
pub mod terrain_rules;
pub mod texture;
pub mod warp;
pub mod whitted;
pub mod world;

pub use film::{Block, Film, FilmSettings, PartFilm, PartSpec};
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

/// Renders the part `spec` of the image with the integrator `kind`,
/// keeping the blocks in `done` and handing each new one to `on_block`
/// (see [`film::render_part`]).
#[allow(clippy::too_many_arguments)]
pub fn render_part_world(
    world: &World,
    kind: IntegratorKind,
    max_depth: u32,
    settings: &FilmSettings,
    spec: &PartSpec,
    done: Vec<Block>,
    on_block: &(dyn Fn(&Block) + Sync),
    progress: &(dyn Fn(u64, u64) + Sync),
) -> PartFilm {
    match kind {
        IntegratorKind::Path => film::render_part(
            world,
            &path::PathTracer::new(max_depth),
            settings,
            spec,
            done,
            on_block,
            progress,
        ),
        IntegratorKind::Whitted => film::render_part(
            world,
            &whitted::Whitted::new(max_depth),
            settings,
            spec,
            done,
            on_block,
            progress,
        ),
    }
}
