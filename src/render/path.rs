//! Unidirectional path tracing with next-event estimation and multiple
//! importance sampling (Veach's power heuristic) over the sun, the sky and
//! area lights; Russian roulette after three bounces; any-hit shadow rays.

use super::integrator::{Integrator, SampleResult};
use super::light::Light;
use super::material::Material;
use super::record::{NoRecorder, RayRecorder};
use super::sampler::Sampler;
use super::sampling::{Frame, power_heuristic};
use super::spawn::{shadow_ray, spawn_ray};
use super::world::World;
use crate::accel::{Hit, Ray};
use glam::Vec3;

/// The path tracer.
#[derive(Clone, Copy, Debug)]
pub struct PathTracer {
    /// Maximum number of path vertices (bounces) after the camera.
    pub max_depth: u32,
    /// Depth from which Russian roulette may end paths: 2, as in pbrt-v4
    /// (the camera vertex and the first bounce always continue). On the
    /// issue-5 forest (`cargo bench --bench render`) it traces 3.29 rays per
    /// sample instead of 4.05 at 3, for 7% more relative MSE at equal
    /// samples: 20-45% more efficient (1 / (MSE x time)); 1 halves the time
    /// again but doubles the MSE.
    pub rr_depth: u32,
}

impl PathTracer {
    pub fn new(max_depth: u32) -> Self {
        PathTracer {
            max_depth,
            rr_depth: 2,
        }
    }

    /// Direct light at a surface from one light chosen by power.
    #[allow(clippy::too_many_arguments)]
    fn next_event<R: RayRecorder>(
        &self,
        world: &World,
        rec: &mut R,
        s: &super::world::Surface,
        frame: &Frame,
        wo_local: Vec3,
        material: &super::material::Material,
        sampler: &mut Sampler,
        rays: &mut u32,
    ) -> Vec3 {
        if world.lights.is_empty() {
            return Vec3::ZERO;
        }
        let (li, p_choose) = world.light_distribution.sample_discrete(sampler.next_f32());
        let u = sampler.next_2d();
        if p_choose == 0.0 {
            return Vec3::ZERO;
        }
        let light = &world.lights[li];
        let (wi, distance, radiance, pdf, delta, wi_local, f) = match light {
            Light::Sky => {
                let Some(sky) = world.sky.as_ref() else {
                    return Vec3::ZERO;
                };
                // The BSDF first: half the sky's directions are below an
                // opaque surface, and the sky model costs more than `eval`.
                let (wi, pdf) = sky.sample_direction(u);
                if pdf <= 0.0 {
                    return Vec3::ZERO;
                }
                let wi_local = frame.to_local(wi);
                let f = material.eval(wo_local, wi_local);
                if f == Vec3::ZERO {
                    return Vec3::ZERO;
                }
                let radiance = sky.radiance(wi);
                if radiance == Vec3::ZERO {
                    return Vec3::ZERO;
                }
                (wi, f32::INFINITY, radiance, pdf, false, wi_local, f)
            }
            _ => {
                let Some(ls) = light.sample(s.p, u) else {
                    return Vec3::ZERO;
                };
                if ls.pdf <= 0.0 || ls.radiance == Vec3::ZERO {
                    return Vec3::ZERO;
                }
                let wi_local = frame.to_local(ls.wi);
                let f = material.eval(wo_local, wi_local);
                if f == Vec3::ZERO {
                    return Vec3::ZERO;
                }
                (
                    ls.wi,
                    ls.distance,
                    ls.radiance,
                    ls.pdf,
                    ls.delta,
                    wi_local,
                    f,
                )
            }
        };
        *rays += 1;
        let feeler = shadow_ray(s, wi, distance);
        rec.shadow(&feeler);
        if world.occluded(&feeler) {
            return Vec3::ZERO;
        }
        let light_pdf = pdf * p_choose;
        let weight = if delta {
            1.0
        } else {
            power_heuristic(light_pdf, material.pdf(wo_local, wi_local))
        };
        f * radiance * (weight / light_pdf)
    }

    /// Probability (solid angle, including the choice of light) that next
    /// event estimation at `p` samples the direction `wi` that escaped.
    fn environment_pdf(world: &World, p: Vec3, wi: Vec3) -> f32 {
        let mut pdf = 0.0;
        if let (Some(i), Some(sky)) = (world.sky_light, world.sky.as_ref()) {
            pdf += world.light_distribution.discrete_pdf(i) * sky.pdf(wi);
        }
        if let Some(i) = world.sun {
            pdf += world.light_distribution.discrete_pdf(i)
                * world.lights[i].pdf(p, wi, f32::INFINITY);
        }
        pdf
    }
}

impl Integrator for PathTracer {
    const TAKES_FIRST_HIT: bool = true;

    fn li(&self, world: &World, ray: Ray, sampler: &mut Sampler) -> SampleResult {
        self.trace(world, ray, None, sampler, &mut NoRecorder)
    }

    fn li_from(&self, world: &World, ray: Ray, hit: Hit, sampler: &mut Sampler) -> SampleResult {
        self.trace(world, ray, Some(hit), sampler, &mut NoRecorder)
    }
}

impl PathTracer {
    /// [`Integrator::li`], telling `rec` every ray it traces, in order:
    /// the camera ray, then each bounce and shadow ray.
    pub fn li_recorded<R: RayRecorder>(
        &self,
        world: &World,
        ray: Ray,
        sampler: &mut Sampler,
        rec: &mut R,
    ) -> SampleResult {
        self.trace(world, ray, None, sampler, rec)
    }

    /// The path from a camera ray, whose closest hit may be known already.
    /// `rec` is [`NoRecorder`] in renders: its calls compile to nothing.
    fn trace<R: RayRecorder>(
        &self,
        world: &World,
        mut ray: Ray,
        mut first: Option<Hit>,
        sampler: &mut Sampler,
        rec: &mut R,
    ) -> SampleResult {
        let mut out = SampleResult {
            depth: f32::INFINITY,
            ..Default::default()
        };
        let mut radiance = Vec3::ZERO;
        let mut beta = Vec3::ONE;
        let mut specular = true; // the camera ray counts as specular: no MIS
        let mut prev_pdf = 0.0f32;
        let mut prev_p = Vec3::from(ray.origin);
        let mut depth = 0;
        loop {
            out.rays += 1;
            let hit = first.take().unwrap_or_else(|| {
                rec.closest(&ray, depth);
                world.intersect(&ray)
            });
            let dir = Vec3::from(ray.direction);
            // --- Escaped: sky and sun ---
            if !hit.is_hit() {
                let le = world.environment(dir, true);
                if le != Vec3::ZERO {
                    let w = if specular {
                        1.0
                    } else {
                        power_heuristic(prev_pdf, Self::environment_pdf(world, prev_p, dir))
                    };
                    radiance += beta * le * w;
                }
                break;
            }
            let s = world.surface(&ray, &hit);
            let material = &world.materials[s.material as usize];
            let frame = Frame::from_z(s.ns);
            let wo_local = frame.to_local(-dir);
            if depth == 0 {
                out.albedo = material.albedo();
                out.normal = s.ns;
                out.depth = hit.t;
            }
            // --- Emission, weighted against light sampling ---
            if material.is_emissive() {
                let le = material.emitted(wo_local);
                if le != Vec3::ZERO {
                    let w = if specular {
                        1.0
                    } else {
                        match world.emitters.get(&(hit.instance, hit.prim)) {
                            Some(&li) => {
                                let light_pdf = world.light_distribution.discrete_pdf(li as usize)
                                    * world.lights[li as usize].pdf(prev_p, dir, hit.t);
                                power_heuristic(prev_pdf, light_pdf)
                            }
                            None => 1.0,
                        }
                    };
                    radiance += beta * le * w;
                }
            }
            if depth >= self.max_depth {
                break;
            }
            // An emitter has no BSDF: `sample` would end the path anyway.
            if matches!(material, Material::Emissive(_)) {
                break;
            }
            // --- Next-event estimation ---
            if !material.is_specular() {
                radiance += beta
                    * self.next_event(
                        world,
                        rec,
                        &s,
                        &frame,
                        wo_local,
                        material,
                        sampler,
                        &mut out.rays,
                    );
            }
            // --- Continue the path ---
            let u_lobe = sampler.next_f32();
            let u = sampler.next_2d();
            let Some(bs) = material.sample(wo_local, u_lobe, u) else {
                break;
            };
            if bs.weight == Vec3::ZERO || !bs.weight.is_finite() {
                break;
            }
            beta *= bs.weight;
            specular = bs.delta;
            prev_pdf = bs.pdf;
            prev_p = s.p;
            let wi = frame.to_world(bs.wi).normalize();
            ray = spawn_ray(&s, wi, f32::INFINITY);
            depth += 1;
            // --- Russian roulette ---
            if depth >= self.rr_depth {
                let q = (1.0 - beta.max_element()).max(0.05);
                if sampler.next_f32() < q {
                    break;
                }
                beta /= 1.0 - q;
            }
        }
        out.radiance = radiance;
        out
    }
}
