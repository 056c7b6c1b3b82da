//! The film: linear HDR radiance plus AOVs, rendered in square blocks in
//! parallel. Each pixel is computed from its own samples only (see
//! [`super::filter`]), so the result is bit-identical whatever the thread
//! count or block order.
//!
//! A pixel's samples are summed exactly: each sample's channels become
//! 128-bit fixed-point numbers with 64 fractional bits ([`fixed`]), and
//! integers add associatively, so the sum of samples `0..a` plus the sum
//! of `a..b` is the sum of `0..b` bit for bit ([`PixelSum`]). That is what
//! lets sample ranges rendered apart merge into the single render. A value
//! is exact from 2^-41 up; below 2^-64 it counts as zero, and a pixel's sum
//! saturates at 2^63 (9.2e18).

use super::filter::Filter;
use super::integrator::{Integrator, SampleResult};
use super::region::{Region, SampleRange};
use super::sampler::{Sampler, stratified};
use super::world::World;
use crate::accel::{Hit, PACKET, Ray};
pub use crate::output::partial::{Finished, PixelSum, Pixels};
use glam::{Vec2, Vec3, Vec3A};
use rayon::prelude::*;
use std::collections::HashSet;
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

/// Which pixels and samples to render.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PartSpec {
    pub region: Region,
    pub samples: SampleRange,
}

impl PartSpec {
    /// Every pixel, every sample.
    pub fn whole(settings: &FilmSettings) -> PartSpec {
        PartSpec {
            region: Region::full(settings.width, settings.height),
            samples: SampleRange::all(settings.spp.max(1)),
        }
    }

    /// Whether each pixel gets all its samples (so it is finished).
    pub fn complete(&self, spp: u32) -> bool {
        self.samples == SampleRange::all(spp.max(1))
    }
}

/// One rendered block of a part: its rectangle and pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct Block {
    pub region: Region,
    pub pixels: Pixels,
    /// Rays traced for it (0 for a block read back from a checkpoint).
    pub rays: u64,
}

/// A rendered part: its rectangle and sample range, and its pixels
/// row-major over the rectangle.
#[derive(Clone, Debug)]
pub struct PartFilm {
    pub spec: PartSpec,
    pub pixels: Pixels,
    pub rays: u64,
}

/// Renders every pixel; `progress(done, total)` is called as blocks finish.
pub fn render<I: Integrator>(
    world: &World,
    integrator: &I,
    settings: &FilmSettings,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Film {
    let spec = PartSpec::whole(settings);
    let part = render_part(
        world,
        integrator,
        settings,
        &spec,
        Vec::new(),
        &|_| {},
        progress,
    );
    let Pixels::Finished(f) = part.pixels else {
        unreachable!("a whole render's pixels are finished")
    };
    Film {
        width: settings.width,
        height: settings.height,
        color: f.color,
        albedo: f.albedo,
        normal: f.normal,
        depth: f.depth,
        rays: part.rays,
    }
}

/// Renders the part `spec`: blocks of [`TILE`] x [`TILE`] pixels in
/// parallel, each handed to `on_block` as it finishes (for checkpoints).
/// Blocks in `done` (from a checkpoint) are kept, not rendered again.
pub fn render_part<I: Integrator>(
    world: &World,
    integrator: &I,
    settings: &FilmSettings,
    spec: &PartSpec,
    done: Vec<Block>,
    on_block: &(dyn Fn(&Block) + Sync),
    progress: &(dyn Fn(u64, u64) + Sync),
) -> PartFilm {
    let blocks = spec.region.blocks(TILE);
    let total = blocks.len() as u64;
    let wanted: HashSet<Region> = blocks.iter().copied().collect();
    let mut kept: Vec<Block> = done
        .into_iter()
        .filter(|b| wanted.contains(&b.region) && b.pixels.len() == b.region.pixels())
        .collect();
    kept.sort_by_key(|b| (b.region.y0, b.region.x0));
    kept.dedup_by_key(|b| b.region);
    let have: HashSet<Region> = kept.iter().map(|b| b.region).collect();
    let counter = AtomicU64::new(kept.len() as u64);
    let todo: Vec<Region> = blocks
        .iter()
        .filter(|r| !have.contains(r))
        .copied()
        .collect();
    let rendered: Vec<Block> = todo
        .par_iter()
        .map(|&region| {
            let block = render_block(world, integrator, settings, spec, region);
            on_block(&block);
            progress(counter.fetch_add(1, Ordering::Relaxed) + 1, total);
            block
        })
        .collect();
    assemble(spec, settings.spp, kept.into_iter().chain(rendered))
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

/// Copies blocks into one part's row-major pixels.
fn assemble(spec: &PartSpec, spp: u32, blocks: impl Iterator<Item = Block>) -> PartFilm {
    let region = spec.region;
    let n = region.pixels();
    let mut pixels = if spec.complete(spp) {
        Pixels::Finished(Finished {
            color: vec![Vec3::ZERO; n],
            albedo: vec![Vec3::ZERO; n],
            normal: vec![Vec3::ZERO; n],
            depth: vec![f32::INFINITY; n],
        })
    } else {
        let depth = if spec.samples.start == 0 {
            vec![f32::INFINITY; n]
        } else {
            Vec::new()
        };
        Pixels::Sums {
            sums: vec![PixelSum::default(); n],
            depth,
        }
    };
    let mut rays = 0;
    for block in blocks {
        rays += block.rays;
        copy_block(&mut pixels, region, &block);
    }
    PartFilm {
        spec: *spec,
        pixels,
        rays,
    }
}

/// Copies `block`'s pixels into `into`, row-major over `region`.
pub fn copy_block(into: &mut Pixels, region: Region, block: &Block) {
    let b = block.region;
    let (bw, w) = (b.width() as usize, region.width() as usize);
    for row in 0..b.height() as usize {
        let from = row * bw..(row + 1) * bw;
        let start = (b.y0 - region.y0) as usize + row;
        let at = start * w + (b.x0 - region.x0) as usize;
        let to = at..at + bw;
        match (&mut *into, &block.pixels) {
            (Pixels::Finished(d), Pixels::Finished(s)) => {
                d.color[to.clone()].copy_from_slice(&s.color[from.clone()]);
                d.albedo[to.clone()].copy_from_slice(&s.albedo[from.clone()]);
                d.normal[to.clone()].copy_from_slice(&s.normal[from.clone()]);
                d.depth[to].copy_from_slice(&s.depth[from]);
            }
            (Pixels::Sums { sums, depth }, Pixels::Sums { sums: s, depth: sd }) => {
                sums[to.clone()].copy_from_slice(&s[from.clone()]);
                if !depth.is_empty() && !sd.is_empty() {
                    depth[to].copy_from_slice(&sd[from]);
                }
            }
            _ => debug_assert!(false, "a block of the other kind"),
        }
    }
}

/// Renders one block of a part.
fn render_block<I: Integrator>(
    world: &World,
    integrator: &I,
    settings: &FilmSettings,
    spec: &PartSpec,
    region: Region,
) -> Block {
    let n = region.pixels();
    let complete = spec.complete(settings.spp);
    let mut sums = Vec::with_capacity(n);
    let mut depth = Vec::with_capacity(n);
    let mut rays = 0u64;
    for y in region.y0..region.y1 {
        for x in region.x0..region.x1 {
            let (s, d, r) = render_pixel(world, integrator, settings, spec.samples, x, y);
            rays += r;
            sums.push(s);
            depth.push(d);
        }
    }
    let pixels = if complete {
        let mut f = Finished {
            color: Vec::with_capacity(n),
            albedo: Vec::with_capacity(n),
            normal: Vec::with_capacity(n),
            depth,
        };
        for s in &sums {
            let (c, a, nrm) = finish(s, settings.spp);
            f.color.push(c);
            f.albedo.push(a);
            f.normal.push(nrm);
        }
        Pixels::Finished(f)
    } else {
        if spec.samples.start != 0 {
            depth.clear();
        }
        Pixels::Sums { sums, depth }
    };
    Block {
        region,
        pixels,
        rays,
    }
}

/// 2^64: the fixed-point scale of [`PixelSum`].
const FIXED_ONE: f64 = 18_446_744_073_709_551_616.0;

/// `v` in 128-bit fixed point with 64 fractional bits, truncated toward
/// zero: exact for |v| >= 2^-41, zero below 2^-64 (and for a NaN or an
/// infinity), saturated at 2^63. The same as `(v as f64 * 2^64) as i128`
/// without the float round trip.
#[inline]
pub fn fixed(v: f32) -> i128 {
    let bits = v.to_bits();
    let exp = ((bits >> 23) & 0xff) as i32;
    if exp == 0 || exp == 0xff {
        return 0;
    }
    let mantissa = ((bits & 0x7f_ffff) | 0x80_0000) as i128;
    // v = mantissa * 2^(exp - 150), so v * 2^64 = mantissa * 2^(exp - 86).
    let shift = exp - 86;
    let magnitude = if shift >= 104 {
        i128::MAX
    } else if shift >= 0 {
        mantissa << shift
    } else if shift > -24 {
        mantissa >> -shift
    } else {
        0
    };
    if bits >> 31 == 0 {
        magnitude
    } else {
        -magnitude
    }
}

#[inline]
fn add_fixed(sum: &mut [i128; 3], v: Vec3) {
    for (s, c) in sum.iter_mut().zip(v.to_array()) {
        *s = s.saturating_add(fixed(c));
    }
}

/// A fixed-point sum as f64 (rounded to nearest).
#[inline]
fn unfixed(sum: [i128; 3]) -> glam::DVec3 {
    glam::DVec3::new(sum[0] as f64, sum[1] as f64, sum[2] as f64) / FIXED_ONE
}

/// A pixel's value from the sums of all its `spp` samples: the mean
/// radiance and albedo, the normalised normal.
pub fn finish(sum: &PixelSum, spp: u32) -> (Vec3, Vec3, Vec3) {
    let inv = 1.0 / spp.max(1) as f64;
    (
        (unfixed(sum.color) * inv).as_vec3(),
        (unfixed(sum.albedo) * inv).as_vec3(),
        unfixed(sum.normal).as_vec3().normalize_or_zero(),
    )
}

/// The samples `range` of one pixel: their exact sums, the first sample's
/// depth (infinity unless the range holds sample 0), and the rays traced.
fn render_pixel<I: Integrator>(
    world: &World,
    integrator: &I,
    settings: &FilmSettings,
    range: SampleRange,
    x: u32,
    y: u32,
) -> (PixelSum, f32, u64) {
    let pixel = y as u64 * settings.width as u64 + x as u64;
    let mut sum = PixelSum::default();
    let mut depth = f32::INFINITY;
    let mut rays = 0u64;
    let mut add = |s: u32, r: SampleResult| {
        // A NaN or infinite sample is dropped rather than poisoning the pixel.
        if r.radiance.is_finite() {
            add_fixed(&mut sum.color, r.radiance);
        }
        add_fixed(&mut sum.albedo, r.albedo);
        add_fixed(&mut sum.normal, r.normal);
        if s == 0 {
            depth = r.depth;
        }
        rays += r.rays as u64;
    };
    let camera_ray = |s: u32, sampler: &mut Sampler| camera_ray(world, settings, x, y, s, sampler);
    if I::TAKES_FIRST_HIT && world.accel.packets() && range.len() > 1 {
        // The pixel's camera rays in packets, then each path on its own:
        // every sample draws the same numbers from its stream either way.
        for s0 in (range.start..range.end).step_by(PACKET) {
            let m = (range.end - s0).min(PACKET as u32) as usize;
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
        for s in range.start..range.end {
            let mut sampler = Sampler::new(settings.seed, pixel, s as u64);
            let ray = camera_ray(s, &mut sampler);
            add(s, integrator.li(world, ray, &mut sampler));
        }
    }
    (sum, depth, rays)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bit-level conversion is the float one, and sums of split ranges
    /// are the whole sum.
    #[test]
    fn fixed_point_is_exact_and_associative() {
        let values = [
            0.0f32,
            -0.0,
            1.0,
            -1.0,
            0.1,
            3.5e-13,
            1e-20,
            1e-30,
            123456.78,
            -9.9e7,
            1.5e7,
            4e18,
            1e19,
            1e30,
            f32::MIN_POSITIVE,
            f32::MAX,
        ];
        for v in values {
            let by_float = (v as f64 * FIXED_ONE) as i128;
            assert_eq!(fixed(v), by_float, "{v}");
        }
        assert_eq!(fixed(f32::NAN), 0);
        assert_eq!(fixed(f32::INFINITY), 0);
        let samples: Vec<f32> = (0..100)
            .map(|i| (i as f32 * 0.37).sin() * 1e3 + 0.001)
            .collect();
        let sum = |s: &[f32]| {
            s.iter()
                .map(|&v| fixed(v))
                .fold(0i128, |a, b| a.saturating_add(b))
        };
        for cut in [1, 7, 50, 99] {
            assert_eq!(sum(&samples), sum(&samples[..cut]) + sum(&samples[cut..]));
        }
    }
}
