//! Materials: the closed set of surface scattering models.
//!
//! Every method works in the **local shading frame**: `z` is the shading
//! normal exactly as the mesh defines it (never flipped toward `wo`), and
//! `wo`, `wi` are unit vectors pointing *away* from the surface. `wo.z < 0`
//! means the ray hit the back side:
//!
//! * opaque two-sided materials (diffuse, phong, conductor) mirror the
//!   configuration to the `wo` side internally, so both sides look alike;
//! * the dielectric uses the sign to know whether the ray is inside;
//! * the leaf uses it to pick its front or back colours.
//!
//! `eval` returns `f(wo, wi) |cos theta_i|`; `sample` returns a
//! [`BsdfSample`] whose `weight` is `f |cos theta_i| / pdf`, so a path
//! tracer multiplies its throughput by `weight` alone. Delta lobes (mirror,
//! smooth glass, Phong's `kr`/`kt`) are never returned by `eval`/`pdf`; their
//! samples carry `delta = true` and `pdf` = the discrete probability of
//! choosing that lobe (useful for MIS bookkeeping: such a bounce must not be
//! MIS-weighted against light sampling).
//!
//! **Radiance transport convention.** Refraction does *not* scale radiance
//! by `eta^2`: we transport basic radiance `L / n^2`, which is invariant
//! across interfaces. This is exact for every path whose camera and lights
//! sit in the same medium (air), which is all Sylva renders, and keeps every
//! sampled weight at most 1.
//!
//! Each material lives in its own file (`diffuse.rs`, `phong.rs`,
//! `conductor.rs`, `dielectric.rs`, `leaf.rs`, `emissive.rs`) with its
//! own `eval`, `pdf`, `sample`, ...; the methods below dispatch to them
//! with one match each. The scene file's `[[material]]` table is read in
//! `desc.rs` (see [`MaterialDesc`] for its fields).

mod common;
mod conductor;
mod desc;
mod dielectric;
mod diffuse;
mod emissive;
mod leaf;
mod phong;

pub(crate) use common::luminance;
pub use conductor::{Conductor, ConductorFresnel, METALS, MIRROR_ALPHA};
pub use desc::{MaterialDesc, MaterialError};
pub use dielectric::Dielectric;
pub use diffuse::Diffuse;
pub use emissive::Emissive;
pub use leaf::Leaf;
pub use phong::Phong;

use glam::{Vec2, Vec3};

/// The closed set of materials, matched in the integrators.
#[derive(Clone, Debug, PartialEq)]
pub enum Material {
    Diffuse(Diffuse),
    Phong(Phong),
    Conductor(Conductor),
    Dielectric(Dielectric),
    Leaf(Leaf),
    Emissive(Emissive),
}

/// One sampled scattering direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BsdfSample {
    /// Incident direction (local frame, away from the surface).
    pub wi: Vec3,
    /// `f(wo, wi) |cos theta_i| / pdf`.
    pub weight: Vec3,
    /// Solid-angle pdf for non-delta samples (the full mixture pdf, equal to
    /// `Material::pdf(wo, wi)`); for delta samples the discrete probability
    /// of the chosen lobe.
    pub pdf: f32,
    /// The sample came from a delta lobe (mirror or smooth refraction).
    pub delta: bool,
}

/// Coefficients for the classic Whitted shading model
/// `I = ka Ia + sum_lights (kd (N.L) + ks (R.V)^exponent) I_light
///      + kr I(reflected) + kt I(transmitted)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WhittedCoeffs {
    pub ka: Vec3,
    pub kd: Vec3,
    pub ks: Vec3,
    pub exponent: f32,
    pub kr: Vec3,
    pub kt: Vec3,
    pub ior: f32,
}

impl WhittedCoeffs {
    pub const BLACK: WhittedCoeffs = WhittedCoeffs {
        ka: Vec3::ZERO,
        kd: Vec3::ZERO,
        ks: Vec3::ZERO,
        exponent: 1.0,
        kr: Vec3::ZERO,
        kt: Vec3::ZERO,
        ior: 1.0,
    };
}

impl Material {
    pub fn diffuse(reflectance: Vec3) -> Self {
        Material::Diffuse(Diffuse::new(reflectance))
    }

    pub fn dielectric(ior: f32) -> Self {
        Material::Dielectric(Dielectric {
            ior,
            tint: Vec3::ONE,
        })
    }

    pub fn emissive(radiance: Vec3, two_sided: bool) -> Self {
        Material::Emissive(Emissive {
            radiance,
            two_sided,
        })
    }

    /// `f(wo, wi) |cos theta_i|`; zero for delta lobes.
    pub fn eval(&self, wo: Vec3, wi: Vec3) -> Vec3 {
        if wo.z == 0.0 {
            return Vec3::ZERO;
        }
        match self {
            Material::Diffuse(d) => d.eval(wo, wi),
            Material::Phong(p) => p.eval(wo, wi),
            Material::Conductor(c) => c.eval(wo, wi),
            Material::Dielectric(_) | Material::Emissive(_) => Vec3::ZERO,
            Material::Leaf(l) => l.eval(wo, wi),
        }
    }

    /// Solid-angle pdf with which `sample` returns `wi` (non-delta part).
    pub fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        if wo.z == 0.0 {
            return 0.0;
        }
        match self {
            Material::Diffuse(d) => d.pdf(wo, wi),
            Material::Phong(p) => p.pdf(wo, wi),
            Material::Conductor(c) => c.pdf(wo, wi),
            Material::Dielectric(_) | Material::Emissive(_) => 0.0,
            Material::Leaf(l) => l.pdf(wo, wi),
        }
    }

    /// Samples an incident direction. `u_lobe` picks a lobe, `u` the
    /// direction within it. `None` when the sample carries no energy
    /// (e.g. a glossy direction under the surface, or an emitter).
    pub fn sample(&self, wo: Vec3, u_lobe: f32, u: Vec2) -> Option<BsdfSample> {
        if wo.z == 0.0 || !wo.is_finite() {
            return None;
        }
        match self {
            Material::Diffuse(d) => d.sample(wo, u),
            Material::Phong(p) => p.sample(wo, u_lobe, u),
            Material::Conductor(c) => c.sample(wo, u),
            Material::Dielectric(d) => d.sample(wo, u_lobe),
            Material::Leaf(l) => l.sample(wo, u_lobe, u),
            Material::Emissive(_) => None,
        }
    }

    /// Radiance emitted toward `wo` (local frame).
    pub fn emitted(&self, wo: Vec3) -> Vec3 {
        match self {
            Material::Emissive(e) => e.emitted(wo),
            _ => Vec3::ZERO,
        }
    }

    /// Surface colour for the albedo AOV.
    pub fn albedo(&self) -> Vec3 {
        match self {
            Material::Diffuse(d) => d.reflectance,
            Material::Phong(p) => p.albedo(),
            Material::Conductor(c) => c.fresnel.eval(1.0),
            Material::Dielectric(d) => d.tint,
            Material::Leaf(l) => l.albedo(),
            Material::Emissive(e) => e.albedo(),
        }
    }

    pub fn is_emissive(&self) -> bool {
        matches!(self, Material::Emissive(e) if e.radiance.max_element() > 0.0)
    }

    /// Only delta lobes: next-event estimation is pointless here.
    pub fn is_specular(&self) -> bool {
        match self {
            Material::Diffuse(_) | Material::Leaf(_) | Material::Emissive(_) => false,
            Material::Phong(p) => p.is_specular(),
            Material::Conductor(c) => c.ggx.is_none(),
            Material::Dielectric(_) => true,
        }
    }

    /// Coefficients for the Whitted tracer. Phong is used verbatim; the
    /// others map to the closest classic equivalent.
    pub fn whitted(&self) -> WhittedCoeffs {
        match self {
            Material::Diffuse(d) => d.whitted(),
            Material::Phong(p) => p.whitted(),
            Material::Conductor(c) => c.whitted(),
            Material::Dielectric(d) => d.whitted(),
            Material::Leaf(l) => l.whitted(),
            Material::Emissive(_) => WhittedCoeffs::BLACK,
        }
    }
}
