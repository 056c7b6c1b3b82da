//! Unidirectional path tracing with next-event estimation and multiple
//! importance sampling (Veach's power heuristic) over the sun, the sky and
//! area lights; Russian roulette after three bounces; any-hit shadow rays.

use super::atmosphere::{Atmosphere, Flight, MAX_COMPONENTS, MediumPoint};
use super::integrator::{Integrator, SampleResult};
use super::light::Light;
use super::material::Material;
use super::record::{NoRecorder, RayRecorder};
use super::sampler::Sampler;
use super::spawn::{shadow_ray, spawn_ray};
use super::warp::{Frame, power_heuristic};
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
        self.direct_light(
            world,
            rec,
            s.p,
            |wi| material.eval(wo_local, frame.to_local(wi)),
            |wi| material.pdf(wo_local, frame.to_local(wi)),
            |wi, distance| shadow_ray(s, wi, distance),
            sampler,
            rays,
        )
    }

    /// Direct light at a point of the medium, through its phase function.
    #[allow(clippy::too_many_arguments)]
    fn next_event_in_medium<R: RayRecorder>(
        &self,
        world: &World,
        rec: &mut R,
        atmosphere: &Atmosphere,
        m: &MediumPoint,
        p: Vec3,
        dir: Vec3,
        sampler: &mut Sampler,
        rays: &mut u32,
    ) -> Vec3 {
        self.direct_light(
            world,
            rec,
            p,
            |wi| atmosphere.phase(m, dir, wi).0,
            |wi| atmosphere.phase(m, dir, wi).1,
            |wi, distance| Ray::new(p.into(), wi.into(), 0.0, distance * (1.0 - 1e-4)),
            sampler,
            rays,
        )
    }

    /// Direct light at `p` from one light chosen by power: `eval` and
    /// `pdf` give the scattering function's value and sampling density for
    /// a world direction toward the light, `shadow` the ray that must be
    /// unoccluded. Light from a finite distance crosses the medium.
    #[allow(clippy::too_many_arguments)]
    fn direct_light<R: RayRecorder>(
        &self,
        world: &World,
        rec: &mut R,
        p: Vec3,
        eval: impl Fn(Vec3) -> Vec3,
        pdf: impl Fn(Vec3) -> f32,
        shadow: impl Fn(Vec3, f32) -> Ray,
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
        let (wi, distance, mut radiance, light_pdf, delta, f) = match light {
            Light::Sky => {
                let Some(sky) = world.sky.as_ref() else {
                    return Vec3::ZERO;
                };
                // The scattering function first: half the sky's directions
                // are below an opaque surface, and the sky model costs more
                // than `eval`.
                let (wi, pdf) = sky.sample_direction(u);
                if pdf <= 0.0 {
                    return Vec3::ZERO;
                }
                let f = eval(wi);
                if f == Vec3::ZERO {
                    return Vec3::ZERO;
                }
                let radiance = sky.radiance(wi);
                if radiance == Vec3::ZERO {
                    return Vec3::ZERO;
                }
                (wi, f32::INFINITY, radiance, pdf, false, f)
            }
            _ => {
                let Some(ls) = light.sample(p, u) else {
                    return Vec3::ZERO;
                };
                if ls.pdf <= 0.0 || ls.radiance == Vec3::ZERO {
                    return Vec3::ZERO;
                }
                let f = eval(ls.wi);
                if f == Vec3::ZERO {
                    return Vec3::ZERO;
                }
                (ls.wi, ls.distance, ls.radiance, ls.pdf, ls.delta, f)
            }
        };
        *rays += 1;
        let feeler = shadow(wi, distance);
        rec.shadow(&feeler);
        if world.occluded(&feeler) {
            return Vec3::ZERO;
        }
        if let Some(atmosphere) = world.atmosphere.as_ref()
            && distance.is_finite()
        {
            radiance *= atmosphere.transmittance(p, wi, distance);
        }
        let light_pdf = light_pdf * p_choose;
        let weight = if delta {
            1.0
        } else {
            power_heuristic(light_pdf, pdf(wi))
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
        // Path length so far: the ray cone's width at a hit is the
        // camera's pixel footprint at that distance (texture/cone.rs).
        let mut travelled = 0.0f32;
        loop {
            out.rays += 1;
            let hit = first.take().unwrap_or_else(|| {
                rec.closest(&ray, depth);
                world.intersect(&ray)
            });
            let dir = Vec3::from(ray.direction);
            // --- The medium up to the hit: pass, or scatter in the air ---
            if hit.is_hit()
                && let Some(atmosphere) = world.atmosphere.as_ref()
            {
                let origin = Vec3::from(ray.origin);
                match Self::fly(atmosphere, origin, dir, hit.t, sampler) {
                    Flight::Passed { weight } => beta *= weight,
                    Flight::Scattered { t, weight } => {
                        beta *= weight;
                        if depth >= self.max_depth {
                            break;
                        }
                        let p = origin + t * dir;
                        let m = atmosphere.at(p);
                        radiance += beta
                            * self.next_event_in_medium(
                                world,
                                rec,
                                atmosphere,
                                &m,
                                p,
                                dir,
                                sampler,
                                &mut out.rays,
                            );
                        let wi =
                            atmosphere.sample_phase(&m, dir, sampler.next_f32(), sampler.next_2d());
                        let (f, pdf) = atmosphere.phase(&m, dir, wi);
                        if pdf <= 0.0 {
                            break;
                        }
                        beta *= f / pdf;
                        specular = false;
                        prev_pdf = pdf;
                        prev_p = p;
                        ray = Ray::new(p.into(), wi.into(), 0.0, f32::INFINITY);
                        depth += 1;
                        if !self.survives_roulette(depth, &mut beta, sampler) {
                            break;
                        }
                        continue;
                    }
                }
            }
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
            let mut s = world.surface(&ray, &hit);
            travelled += hit.t;
            let cone = world.camera.pixel_footprint(travelled);
            let textured = world.textured_material(&ray, &hit, &mut s, cone);
            let material = textured
                .as_ref()
                .unwrap_or(&world.materials[s.material as usize]);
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
            if !self.survives_roulette(depth, &mut beta, sampler) {
                break;
            }
        }
        out.radiance = radiance;
        out
    }

    /// Russian roulette from `rr_depth` on: false ends the path; a path
    /// that goes on carries the weight of those that did not.
    #[inline]
    fn survives_roulette(&self, depth: u32, beta: &mut Vec3, sampler: &mut Sampler) -> bool {
        if depth >= self.rr_depth {
            let q = (1.0 - beta.max_element()).max(0.05);
            if sampler.next_f32() < q {
                return false;
            }
            *beta /= 1.0 - q;
        }
        true
    }

    /// A free flight through the medium over `[0, t_end]` of a unit ray.
    fn fly(
        atmosphere: &Atmosphere,
        origin: Vec3,
        dir: Vec3,
        t_end: f32,
        sampler: &mut Sampler,
    ) -> Flight {
        let u_channel = sampler.next_f32();
        let mut u = [0.0f32; MAX_COMPONENTS];
        for x in u.iter_mut().take(atmosphere.components.len()) {
            *x = sampler.next_f32();
        }
        atmosphere.sample_flight(origin, dir, t_end, u_channel, &u)
    }
}
