//! The integrators: a closed set chosen once per render, then run as a
//! monomorphised loop (`render::<PathTracer>` or `render::<Whitted>`).
//!
//! Both return the radiance of one camera ray plus the first hit's AOVs
//! (albedo, shading normal, distance) and count the rays they trace.

use super::sampler::Sampler;
use super::world::World;
use crate::accel::Hit;
use crate::accel::Ray;
use glam::Vec3;

/// What one camera sample yields.
#[derive(Clone, Copy, Debug, Default)]
pub struct SampleResult {
    pub radiance: Vec3,
    pub albedo: Vec3,
    pub normal: Vec3,
    /// Distance to the first hit along the unit camera ray (infinity on a miss).
    pub depth: f32,
    /// Rays traced: camera, bounce and shadow rays.
    pub rays: u32,
}

/// An integrator: a function from a camera ray to radiance.
pub trait Integrator: Sync {
    /// Whether [`Integrator::li_from`] uses the camera ray's hit it is
    /// given (so the film traces a pixel's camera rays as packets).
    const TAKES_FIRST_HIT: bool = false;

    fn li(&self, world: &World, ray: Ray, sampler: &mut Sampler) -> SampleResult;

    /// [`Integrator::li`] for a camera ray whose closest hit is known.
    fn li_from(&self, world: &World, ray: Ray, _hit: Hit, sampler: &mut Sampler) -> SampleResult {
        self.li(world, ray, sampler)
    }
}

/// Which integrator the scene file asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum IntegratorKind {
    Path,
    Whitted,
}

/// Luminance of linear sRGB.
#[inline]
pub fn luminance(c: Vec3) -> f32 {
    c.dot(Vec3::new(0.2126, 0.7152, 0.0722))
}
