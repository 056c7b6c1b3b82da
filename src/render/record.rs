//! The rays the renderer traces, recorded (`sylva rays`): camera rays, and
//! the path tracer's bounce and shadow rays from a render at low samples
//! per pixel.
//!
//! The integrator tells a [`RayRecorder`] each ray before tracing it. The
//! recorder is a type parameter chosen once per call: renders pass
//! [`NoRecorder`], whose empty inlined methods compile to nothing, so
//! rendering pays nothing for recording.
//!
//! [`record`] renders pass by pass: pass `s` is sample `s` of every pixel
//! in scanline order (the sample's own random stream, stratified over the
//! film's `spp` samples as in a render), each sample's rays in the order
//! traced, until `count` rays of the kind are collected. Rays are given in
//! the scene file's coordinates ([`World::origin`] added back in f64).

use super::film::{FilmSettings, camera_ray};
use super::path::PathTracer;
use super::sampler::Sampler;
use super::world::World;
use crate::accel::Ray;
use glam::DVec3;
use rayon::prelude::*;

/// Told every ray an integrator traces, before it is traced.
pub trait RayRecorder {
    /// A closest-hit ray at path depth `depth` (0: the camera ray).
    fn closest(&mut self, ray: &Ray, depth: u32);
    /// A shadow (any-hit) ray toward a light.
    fn shadow(&mut self, ray: &Ray);
}

/// Records nothing (renders).
pub struct NoRecorder;

impl RayRecorder for NoRecorder {
    #[inline(always)]
    fn closest(&mut self, _: &Ray, _: u32) {}
    #[inline(always)]
    fn shadow(&mut self, _: &Ray) {}
}

/// Which rays a ray set holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RayKind {
    /// Primary rays from the camera (through the film's filter and lens).
    Camera,
    /// The path tracer's next-event (shadow) rays toward lights.
    Shadow,
    /// The path tracer's bounce rays (every closest-hit ray after the
    /// camera ray: BSDF-sampled, mostly diffuse on vegetation).
    Diffuse,
    /// Every ray the path tracer traces, in its order: camera, shadow and
    /// bounce rays interleaved.
    Path,
}

impl RayKind {
    pub fn by_name(name: &str) -> Option<RayKind> {
        Some(match name {
            "camera" => RayKind::Camera,
            "shadow" => RayKind::Shadow,
            "diffuse" => RayKind::Diffuse,
            "path" => RayKind::Path,
            _ => return None,
        })
    }
}

/// Recorded rays: origin and direction in the scene file's coordinates,
/// and the pixel (`y * width + x`) each was traced for.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RaySet {
    pub rays: Vec<[f32; 6]>,
    pub pixels: Vec<u32>,
    /// Render passes (samples per pixel) it took.
    pub passes: u32,
}

/// Collects one sample's rays of one kind.
struct KindRecorder<'a> {
    kind: RayKind,
    origin: DVec3,
    pixel: u32,
    out: &'a mut RaySet,
}

impl KindRecorder<'_> {
    fn push(&mut self, ray: &Ray) {
        let o = (ray.origin.as_dvec3() + self.origin).as_vec3();
        let d = ray.direction;
        self.out.rays.push([o.x, o.y, o.z, d.x, d.y, d.z]);
        self.out.pixels.push(self.pixel);
    }
}

impl RayRecorder for KindRecorder<'_> {
    fn closest(&mut self, ray: &Ray, depth: u32) {
        let wanted = match self.kind {
            RayKind::Camera => depth == 0,
            RayKind::Diffuse => depth > 0,
            RayKind::Path => true,
            RayKind::Shadow => false,
        };
        if wanted {
            self.push(ray);
        }
    }

    fn shadow(&mut self, ray: &Ray) {
        if matches!(self.kind, RayKind::Shadow | RayKind::Path) {
            self.push(ray);
        }
    }
}

/// Rows rendered between checks of the count (and progress reports).
const ROWS_PER_BATCH: u32 = 16;

/// Most passes [`record`] renders before giving up on a kind the scene
/// yields too few of (a scene without lights has no shadow rays).
pub const MAX_PASSES: u32 = 1 << 16;

/// The first `count` rays of `kind` that the path tracer (depth
/// `max_depth`) traces rendering `world` pass by pass (see the module
/// docs); `progress(rays so far)` after each batch of rows. Fewer than
/// `count` only when a whole pass yields none, or after [`MAX_PASSES`].
pub fn record(
    world: &World,
    settings: &FilmSettings,
    max_depth: u32,
    kind: RayKind,
    count: usize,
    progress: &(dyn Fn(usize) + Sync),
) -> RaySet {
    let integrator = PathTracer::new(max_depth);
    let mut set = RaySet {
        rays: Vec::with_capacity(count),
        pixels: Vec::with_capacity(count),
        passes: 0,
    };
    let (w, h) = (settings.width, settings.height);
    while set.rays.len() < count && set.passes < MAX_PASSES {
        let pass = set.passes;
        let before = set.rays.len();
        for y0 in (0..h).step_by(ROWS_PER_BATCH as usize) {
            let rows: Vec<RaySet> = (y0..(y0 + ROWS_PER_BATCH).min(h))
                .into_par_iter()
                .map(|y| {
                    let mut row = RaySet::default();
                    for x in 0..w {
                        let pixel = y * w + x;
                        let mut sampler = Sampler::new(settings.seed, pixel as u64, pass as u64);
                        let ray = camera_ray(world, settings, x, y, pass, &mut sampler);
                        let mut rec = KindRecorder {
                            kind,
                            origin: world.origin,
                            pixel,
                            out: &mut row,
                        };
                        if kind == RayKind::Camera {
                            rec.closest(&ray, 0);
                        } else {
                            integrator.li_recorded(world, ray, &mut sampler, &mut rec);
                        }
                    }
                    row
                })
                .collect();
            for row in rows {
                let take = row.rays.len().min(count - set.rays.len());
                set.rays.extend_from_slice(&row.rays[..take]);
                set.pixels.extend_from_slice(&row.pixels[..take]);
            }
            progress(set.rays.len());
            if set.rays.len() >= count {
                break;
            }
        }
        set.passes += 1;
        if set.rays.len() == before {
            break;
        }
    }
    set
}
