//! The film: linear HDR radiance plus AOVs, rendered in square tiles in
//! parallel. Each pixel is computed from its own samples only (see
//! [`super::filter`]), so the result is bit-identical whatever the thread
//! count or tile order.

use super::filter::Filter;
use super::integrator::{Integrator, SampleResult};
use super::sampler::{Sampler, stratified};
use super::world::World;
use crate::accel::{Hit, PACKET, Ray};
use glam::{Vec2, Vec3, Vec3A};
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

pub const TILE: u32 = 16;

/// A rendered image and its AOVs, row-major.
#[derive(Clone, Debug, Default)]
pub struct Film {
    pub width: u32,
    pub height: u32,
    pub color: Vec<Vec3>,
    pub albedo: Vec<Vec3>,
    pub normal: Vec<Vec3>,
    pub depth: Vec<f32>,
    /// Rays traced in all.
    pub rays: u64,
}

/// What the render loop needs besides the world and the integrator.
#[derive(Clone, Debug)]
pub struct FilmSettings {
    pub width: u32,
    pub height: u32,
    pub spp: u32,
    pub seed: u64,
    pub filter: Filter,
}

/// Renders every pixel; `progress(done, total)` is called as tiles finish.
pub fn render<I: Integrator>(
    world: &World,
    integrator: &I,
    settings: &FilmSettings,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Film {
    let (w, h) = (settings.width, settings.height);
    let tiles_x = w.div_ceil(TILE);
    let tiles_y = h.div_ceil(TILE);
    let total = (tiles_x * tiles_y) as u64;
    let done = AtomicU64::new(0);
    let tiles: Vec<(u32, u32)> = (0..tiles_y)
        .flat_map(|ty| (0..tiles_x).map(move |tx| (tx, ty)))
        .collect();
    let rendered: Vec<(u32, u32, Vec<PixelValue>, u64)> = tiles
        .par_iter()
        .map(|&(tx, ty)| {
            let (x0, y0) = (tx * TILE, ty * TILE);
            let (x1, y1) = ((x0 + TILE).min(w), (y0 + TILE).min(h));
            let mut px = Vec::with_capacity(((x1 - x0) * (y1 - y0)) as usize);
            let mut rays = 0u64;
            for y in y0..y1 {
                for x in x0..x1 {
                    let (p, r) = render_pixel(world, integrator, settings, x, y);
                    rays += r;
                    px.push(p);
                }
            }
            let d = done.fetch_add(1, Ordering::Relaxed) + 1;
            progress(d, total);
            (tx, ty, px, rays)
        })
        .collect();
    let n = (w * h) as usize;
    let mut film = Film {
        width: w,
        height: h,
        color: vec![Vec3::ZERO; n],
        albedo: vec![Vec3::ZERO; n],
        normal: vec![Vec3::ZERO; n],
        depth: vec![f32::INFINITY; n],
        rays: 0,
    };
    for (tx, ty, px, rays) in rendered {
        film.rays += rays;
        let (x0, y0) = (tx * TILE, ty * TILE);
        let x1 = (x0 + TILE).min(w);
        let tw = (x1 - x0) as usize;
        for (k, (c, a, nrm, d)) in px.into_iter().enumerate() {
            let (x, y) = (x0 as usize + k % tw, y0 as usize + k / tw);
            let i = y * w as usize + x;
            film.color[i] = c;
            film.albedo[i] = a;
            film.normal[i] = nrm;
            film.depth[i] = d;
        }
    }
    film
}

/// The camera ray of sample `s` of pixel (`x`, `y`), from the first draws
/// of the sample's own stream `sampler` (stratified over the pixel's
/// `settings.spp` samples, through the filter).
pub fn camera_ray(
    world: &World,
    settings: &FilmSettings,
    x: u32,
    y: u32,
    s: u32,
    sampler: &mut Sampler,
) -> Ray {
    let u_pixel = stratified(s, settings.spp.max(1), sampler.next_2d());
    let u_lens = sampler.next_2d();
    let film = Vec2::new(x as f32 + 0.5, y as f32 + 0.5) + settings.filter.sample(u_pixel);
    let (o, d) = world.camera.generate_ray(film, u_lens);
    Ray::new(Vec3A::from(o), Vec3A::from(d), 0.0, f32::INFINITY)
}

/// One finished pixel: radiance, albedo, normal, depth.
type PixelValue = (Vec3, Vec3, Vec3, f32);

/// All samples of one pixel, and the rays they traced.
fn render_pixel<I: Integrator>(
    world: &World,
    integrator: &I,
    settings: &FilmSettings,
    x: u32,
    y: u32,
) -> (PixelValue, u64) {
    let pixel = y as u64 * settings.width as u64 + x as u64;
    let spp = settings.spp.max(1);
    let (mut c, mut a, mut n) = (Vec3::ZERO, Vec3::ZERO, Vec3::ZERO);
    let mut depth = f32::INFINITY;
    let mut rays = 0u64;
    let mut add = |s: u32, r: SampleResult| {
        // A NaN or infinite sample is dropped rather than poisoning the pixel.
        if r.radiance.is_finite() {
            c += r.radiance;
        }
        a += r.albedo;
        n += r.normal;
        if s == 0 {
            depth = r.depth;
        }
        rays += r.rays as u64;
    };
    let camera_ray = |s: u32, sampler: &mut Sampler| camera_ray(world, settings, x, y, s, sampler);
    if I::TAKES_FIRST_HIT && world.accel.packets() && spp > 1 {
        // The pixel's camera rays in packets, then each path on its own:
        // every sample draws the same numbers from its stream either way.
        for s0 in (0..spp).step_by(PACKET) {
            let m = (spp - s0).min(PACKET as u32) as usize;
            let mut samplers: [Sampler; PACKET] =
                std::array::from_fn(|k| Sampler::new(settings.seed, pixel, s0 as u64 + k as u64));
            let mut camera = [Ray::new(Vec3A::ZERO, Vec3A::Z, 0.0, 0.0); PACKET];
            for k in 0..m {
                camera[k] = camera_ray(s0 + k as u32, &mut samplers[k]);
            }
            let mut hits = [Hit::none(0.0); PACKET];
            world.intersect_packet(&camera[..m], &mut hits[..m]);
            for k in 0..m {
                add(
                    s0 + k as u32,
                    integrator.li_from(world, camera[k], hits[k], &mut samplers[k]),
                );
            }
        }
    } else {
        for s in 0..spp {
            let mut sampler = Sampler::new(settings.seed, pixel, s as u64);
            let ray = camera_ray(s, &mut sampler);
            add(s, integrator.li(world, ray, &mut sampler));
        }
    }
    let inv = 1.0 / spp as f32;
    ((c * inv, a * inv, n.normalize_or_zero(), depth), rays)
}
