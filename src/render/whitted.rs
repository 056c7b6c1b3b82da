//! The recursive ray tracer of Whitted (1980).
//!
//! A primary ray finds the closest hit (the background, here the sky's
//! radiance, on a miss). At the hit the local Phong term is summed over the
//! lights, each tested with one shadow feeler; a reflected and a
//! transmitted ray add `kr * I(reflected) + kt * I(transmitted)`:
//!
//! ```text
//! I = ka Ia + sum_l vis_l I_l (kd max(N.L, 0) + ks max(R.V, 0)^n) + kr I_r + kt I_t
//! ```
//!
//! `I_l` is the light's irradiance at normal incidence divided by pi, so a
//! white `kd = 1` surface facing the sun matches a white Lambertian one in
//! the path tracer; `Ia` is the sky's average radiance. Area lights and the
//! sun's disc are sampled at one random point per feeler, so many samples
//! per pixel give soft shadows. Recursion stops at the depth limit or when
//! the ray's contribution to the pixel falls below `threshold`.

use super::atmosphere::Atmosphere;
use super::integrator::{Integrator, SampleResult};
use super::light::Light;
use super::sampler::Sampler;
use super::spawn::{shadow_ray, spawn_ray};
use super::world::World;
use crate::accel::{Hit, Ray};
use glam::Vec3;
use std::f32::consts::FRAC_1_PI;

#[derive(Clone, Copy, Debug)]
pub struct Whitted {
    pub max_depth: u32,
    /// Rays whose weight (product of kr / kt along the way) falls below
    /// this are not traced.
    pub threshold: f32,
}

impl Whitted {
    pub fn new(max_depth: u32) -> Self {
        Whitted {
            max_depth,
            threshold: 1e-3,
        }
    }

    /// Radiance along `ray`, whose closest hit may be known already.
    #[allow(clippy::too_many_arguments)]
    fn trace(
        &self,
        world: &World,
        ray: &Ray,
        first: Option<Hit>,
        depth: u32,
        weight: f32,
        sampler: &mut Sampler,
        out: &mut SampleResult,
    ) -> Vec3 {
        out.rays += 1;
        let hit = first.unwrap_or_else(|| world.intersect(ray));
        if !hit.is_hit() {
            return world.environment(Vec3::from(ray.direction), false);
        }
        let color = self.shade(world, ray, &hit, depth, weight, sampler, out);
        match world.atmosphere.as_ref() {
            Some(atmosphere) => through_air(world, atmosphere, ray, hit.t, color),
            None => color,
        }
    }

    /// Radiance leaving the hit `hit` of `ray` toward the ray's origin.
    #[allow(clippy::too_many_arguments)]
    fn shade(
        &self,
        world: &World,
        ray: &Ray,
        hit: &Hit,
        depth: u32,
        weight: f32,
        sampler: &mut Sampler,
        out: &mut SampleResult,
    ) -> Vec3 {
        let dir = Vec3::from(ray.direction);
        let s = world.surface(ray, hit);
        let material = &world.materials[s.material as usize];
        if depth == 0 {
            out.albedo = material.albedo();
            out.normal = s.ns;
            out.depth = hit.t;
        }
        let c = material.whitted();
        let v = -dir;
        // Shade the side the ray arrived on.
        let entering = v.dot(s.ng) >= 0.0;
        let n = if entering { s.ns } else { -s.ns };
        let frame = super::warp::Frame::from_z(s.ns);
        let mut color = material.emitted(frame.to_local(v));
        let ambient = world
            .sky
            .as_ref()
            .map(|sky| sky.average())
            .unwrap_or(Vec3::ZERO);
        color += c.ka * ambient;
        // --- Local illumination, one shadow feeler per light ---
        if c.kd != Vec3::ZERO || c.ks != Vec3::ZERO {
            for light in &world.lights {
                if matches!(light, Light::Sky) {
                    continue;
                }
                let Some(ls) = light.sample(s.p, sampler.next_2d()) else {
                    continue;
                };
                let n_dot_l = n.dot(ls.wi);
                if n_dot_l <= 0.0 {
                    continue;
                }
                // Irradiance-at-normal-incidence of the light over pi.
                let il = if ls.delta {
                    ls.radiance
                } else {
                    ls.radiance * light_solid_angle(light, s.p)
                } * FRAC_1_PI;
                out.rays += 1;
                if world.occluded(&shadow_ray(&s, ls.wi, ls.distance)) {
                    continue;
                }
                let r = reflect(-ls.wi, n);
                let spec = r.dot(v).max(0.0).powf(c.exponent);
                color += il * (c.kd * n_dot_l + c.ks * spec);
            }
        }
        // The tree of reflections and refractions doubles with each level
        // where both are strong (kr = kt = 1 keeps every weight at 1):
        // a camera sample's rays are capped so no accepted scene runs
        // exponentially long. The cap is met in the same order for any
        // thread count, so images stay deterministic.
        if depth >= self.max_depth || out.rays >= RAYS_PER_SAMPLE {
            return color;
        }
        // --- Reflection and refraction ---
        let mut kr = c.kr;
        if c.kt != Vec3::ZERO {
            let eta = if entering { 1.0 / c.ior } else { c.ior };
            match refract(dir, n, eta) {
                Some(t) => {
                    let w = weight * c.kt.max_element();
                    if w >= self.threshold {
                        let tr = spawn_ray(&s, t, f32::INFINITY);
                        color += c.kt * self.trace(world, &tr, None, depth + 1, w, sampler, out);
                    }
                }
                // Total internal reflection sends the transmitted part back.
                None => kr += c.kt,
            }
        }
        if kr != Vec3::ZERO {
            let w = weight * kr.max_element();
            if w >= self.threshold {
                let rr = spawn_ray(&s, reflect(dir, n), f32::INFINITY);
                color += kr * self.trace(world, &rr, None, depth + 1, w, sampler, out);
            }
        }
        color
    }
}

/// `color` seen through the air over the first `t` of `ray`: attenuated,
/// plus the single scattering of the sun and the sky's average radiance.
fn through_air(world: &World, atmosphere: &Atmosphere, ray: &Ray, t: f32, color: Vec3) -> Vec3 {
    let (o, d) = (Vec3::from(ray.origin), Vec3::from(ray.direction));
    let sun = world.sun.and_then(|i| match world.lights[i] {
        Light::Sun {
            to_sun,
            cos_max,
            radiance,
            ..
        } if cos_max >= 1.0 => Some((to_sun, radiance)),
        Light::Sun {
            to_sun,
            cos_max,
            radiance,
            ..
        } => Some((
            to_sun,
            radiance * 2.0 * std::f32::consts::PI * (1.0 - cos_max),
        )),
        _ => None,
    });
    let ambient = world
        .sky
        .as_ref()
        .map(|s| s.average())
        .unwrap_or(Vec3::ZERO);
    atmosphere.transmittance(o, d, t) * color
        + atmosphere.single_scattering(o, d, t, sun.as_slice(), ambient)
}

/// Most rays one camera sample may trace (the tree's branches past it are
/// cut): a full tree of reflection and refraction 13 levels deep.
const RAYS_PER_SAMPLE: u32 = 1 << 14;

/// Solid angle a non-delta light's sample stands for, so that radiance
/// times it is the irradiance the light delivers at normal incidence.
fn light_solid_angle(light: &Light, p: Vec3) -> f32 {
    match *light {
        Light::Sun { cos_max, .. } => 2.0 * std::f32::consts::PI * (1.0 - cos_max),
        Light::Sphere { center, radius, .. } => {
            let d2 = (center - p).length_squared();
            let cos_max = (1.0 - radius * radius / d2).max(0.0).sqrt();
            2.0 * std::f32::consts::PI * (1.0 - cos_max)
        }
        Light::Triangle {
            p0, e1, e2, area, ..
        } => area / (p0 + (e1 + e2) / 3.0 - p).length_squared().max(1e-12),
        Light::Quad {
            origin,
            edge_u,
            edge_v,
            area,
            ..
        } => {
            area / (origin + 0.5 * (edge_u + edge_v) - p)
                .length_squared()
                .max(1e-12)
        }
        Light::Point { .. } | Light::Sky => 1.0,
    }
}

/// Mirror direction of `d` (pointing toward the surface) about `n`.
#[inline]
pub fn reflect(d: Vec3, n: Vec3) -> Vec3 {
    d - 2.0 * d.dot(n) * n
}

/// Snell refraction of `d` (toward the surface) through a surface with
/// normal `n` facing `-d`'s side, relative index `eta = n_from / n_to`;
/// `None` on total internal reflection.
#[inline]
pub fn refract(d: Vec3, n: Vec3, eta: f32) -> Option<Vec3> {
    let cos_i = -d.dot(n);
    let k = 1.0 - eta * eta * (1.0 - cos_i * cos_i);
    if k < 0.0 {
        None
    } else {
        Some((eta * d + (eta * cos_i - k.sqrt()) * n).normalize())
    }
}

impl Integrator for Whitted {
    const TAKES_FIRST_HIT: bool = true;

    fn li(&self, world: &World, ray: Ray, sampler: &mut Sampler) -> SampleResult {
        self.li_with(world, ray, None, sampler)
    }

    fn li_from(&self, world: &World, ray: Ray, hit: Hit, sampler: &mut Sampler) -> SampleResult {
        self.li_with(world, ray, Some(hit), sampler)
    }
}

impl Whitted {
    fn li_with(
        &self,
        world: &World,
        ray: Ray,
        first: Option<Hit>,
        sampler: &mut Sampler,
    ) -> SampleResult {
        let mut out = SampleResult {
            depth: f32::INFINITY,
            ..Default::default()
        };
        out.radiance = self.trace(world, &ray, first, 0, 1.0, sampler, &mut out);
        out
    }
}
