//! The close-up comparison behind the baked normal maps' figures: each
//! level of a chain rendered from one close view with and without its
//! baked map (`lod::bake`), its image error against the full level at the
//! same view, and the render's samples per second with and without the
//! map, in the same run.
//!
//! ```no_run
//! use sylva::bench::lod_maps::{CloseUp, compare_levels};
//! use sylva::lod::LodChain;
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let lsys = sylva::lsystem::LSystem::parse_file("ecosystems/plants/conifer.lsys")?;
//! let chain = LodChain::from_lsystem(&lsys, &lsys.derive(None, 1)?, 6)?;
//! let maps = chain.bake_normal_maps();
//! let meshes: Vec<_> = chain.levels.iter().map(|l| l.mesh.clone()).collect();
//! for row in compare_levels(&meshes, &maps, &CloseUp::default()) {
//!     println!("{row:?}");
//! }
//! # Ok(()) }
//! ```

use crate::accel::{Blas, Instance, TwoLevelBvh};
use crate::geometry::Mesh;
use crate::lod::NormalAtlas;
use crate::render::camera::Camera;
use crate::render::filter::Filter;
use crate::render::light::Light;
use crate::render::sky::Sky;
use crate::render::warp::Distribution1D;
use crate::render::world::{ShadingMesh, SurfaceTextures, World};
use crate::render::{Film, FilmSettings, IntegratorKind, render_world};
use glam::{Affine3A, Vec3};
use std::sync::Arc;
use std::time::Instant;

/// The view and the render settings of the comparison.
#[derive(Clone, Copy, Debug)]
pub struct CloseUp {
    pub width: u32,
    pub height: u32,
    pub spp: u32,
    pub integrator: IntegratorKind,
    pub max_depth: u32,
    /// Vertical field of view, degrees; the full level's bounding sphere
    /// fills the frame's height.
    pub fov: f32,
    /// Looks at the point this far up the full level's bounds (0 the
    /// base, 0.5 the centre), from `zoom` times the framing distance.
    pub aim: f32,
    pub zoom: f32,
}

impl Default for CloseUp {
    fn default() -> Self {
        CloseUp {
            width: 240,
            height: 320,
            spp: 16,
            integrator: IntegratorKind::Whitted,
            max_depth: 3,
            fov: 40.0,
            aim: 0.5,
            zoom: 1.0,
        }
    }
}

/// Mean absolute difference and root mean square difference of linear
/// radiance, over every pixel and channel.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ImageError {
    pub mean_abs: f64,
    pub rmse: f64,
}

/// One level's row of the comparison.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LevelRow {
    pub level: usize,
    pub triangles: usize,
    /// Bytes of the level's baked map (0 without one).
    pub map_bytes: usize,
    /// Against the full level, rendered without the map.
    pub without: ImageError,
    /// The same with the map (equal to `without` when there is none).
    pub with: ImageError,
    pub samples_per_s_without: f64,
    pub samples_per_s_with: f64,
}

/// The image error of `a` against `reference`.
pub fn image_error(a: &Film, reference: &Film) -> ImageError {
    let (mut abs, mut sq, mut n) = (0.0f64, 0.0f64, 0usize);
    for (x, y) in a.color.iter().zip(&reference.color) {
        for d in (*x - *y).to_array() {
            abs += (d as f64).abs();
            sq += (d as f64) * (d as f64);
            n += 1;
        }
    }
    let n = n.max(1) as f64;
    ImageError {
        mean_abs: abs / n,
        rmse: (sq / n).sqrt(),
    }
}

/// Renders every level of `levels` (the finest first) at the same close
/// view of the finest, with and without `maps[level]`.
pub fn compare_levels(
    levels: &[Mesh],
    maps: &[Option<NormalAtlas>],
    view: &CloseUp,
) -> Vec<LevelRow> {
    let Some(full) = levels.first() else {
        return Vec::new();
    };
    let camera = close_camera(full, view);
    let (reference, _) = timed_render(full, None, camera, view);
    levels
        .iter()
        .enumerate()
        .map(|(level, mesh)| {
            let map = maps.get(level).cloned().flatten().map(Arc::new);
            let (plain, rate_plain) = timed_render(mesh, None, camera, view);
            let without = image_error(&plain, &reference);
            let (with, rate_with, map_bytes) = match &map {
                Some(m) => {
                    let (film, rate) = timed_render(mesh, Some(m.clone()), camera, view);
                    (image_error(&film, &reference), rate, m.memory_bytes())
                }
                None => (without, rate_plain, 0),
            };
            LevelRow {
                level,
                triangles: mesh.triangles.len(),
                map_bytes,
                without,
                with,
                samples_per_s_without: rate_plain,
                samples_per_s_with: rate_with,
            }
        })
        .collect()
}

/// The camera of the comparison: from the front-right and a little above,
/// at the distance where the full level's bounding sphere fills the
/// frame's height (times `zoom`).
pub fn close_camera(full: &Mesh, view: &CloseUp) -> Camera {
    let (lo, hi) = full.bounds().unwrap_or((Vec3::ZERO, Vec3::ONE));
    let radius = (0.5 * (hi - lo).length()).max(1e-3);
    let mut target = 0.5 * (lo + hi);
    target.y = lo.y + view.aim * (hi.y - lo.y);
    let distance = radius / (0.5 * view.fov).to_radians().tan() * view.zoom;
    let eye = target + Vec3::new(0.8, 0.25, 0.55).normalize() * distance;
    Camera::new(
        eye,
        target,
        Vec3::Y,
        view.fov,
        view.width,
        view.height,
        0.0,
        1.0,
    )
}

/// The film of `mesh` (materials by the turtle's slots: bark, leaf,
/// flower) seen by `camera`, and its camera samples per second.
fn timed_render(
    mesh: &Mesh,
    map: Option<Arc<NormalAtlas>>,
    camera: Camera,
    view: &CloseUp,
) -> (Film, f64) {
    let world = close_up_world(mesh, map, camera);
    let settings = FilmSettings {
        width: view.width,
        height: view.height,
        spp: view.spp,
        seed: 1,
        filter: Filter::gaussian(1.5, 0.5),
    };
    let start = Instant::now();
    let film = render_world(
        &world,
        view.integrator,
        view.max_depth,
        &settings,
        &|_, _| {},
    );
    let seconds = start.elapsed().as_secs_f64().max(1e-9);
    let samples = view.width as f64 * view.height as f64 * view.spp as f64;
    (film, samples / seconds)
}

/// A world of one instance of `mesh`, with `map` as its level's baked
/// normals, under the bench's sun and a constant sky.
pub fn close_up_world(mesh: &Mesh, map: Option<Arc<NormalAtlas>>, camera: Camera) -> World {
    let blas = Blas::build(&mesh.positions, &mesh.triangles);
    let inst = Instance::new(&Affine3A::IDENTITY, 0).expect("identity is invertible");
    let textures = SurfaceTextures {
        baked_normals: if map.is_some() { vec![map] } else { Vec::new() },
        ..Default::default()
    };
    let mut w = World {
        accel: TwoLevelBvh::build(vec![blas], vec![inst], vec![]),
        shading: vec![ShadingMesh {
            mesh: mesh.clone(),
            slot_materials: vec![0, 1, 1],
        }],
        analytic_materials: vec![],
        materials: super::materials(),
        lights: vec![
            Light::sun(super::to_sun(), Vec3::splat(3.0), 0.53),
            Light::Sky,
        ],
        light_distribution: Distribution1D::new(&[]),
        emitters: Default::default(),
        sky: Some(Sky::constant(Vec3::splat(0.3))),
        sun: None,
        sky_light: None,
        camera,
        origin: glam::DVec3::ZERO,
        ray_offset_scale: 1.0,
        textures,
        atmosphere: None,
        terrain_rules: None,
    };
    w.finish_lights();
    w
}
