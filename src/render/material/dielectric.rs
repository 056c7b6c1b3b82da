//! Smooth dielectric interface: Fresnel-weighted mirror reflection and
//! refraction, both delta lobes.

use super::{BsdfSample, WhittedCoeffs};
use crate::render::microfacet::{fresnel_dielectric, reflect_z, refract_z};
use glam::Vec3;

/// Smooth dielectric interface; `ior` = inside / outside.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dielectric {
    pub ior: f32,
    pub tint: Vec3,
}

impl Dielectric {
    pub(super) fn sample(&self, wo: Vec3, u_lobe: f32) -> Option<BsdfSample> {
        let f = fresnel_dielectric(wo.z, self.ior);
        if u_lobe < f {
            return Some(BsdfSample {
                wi: reflect_z(wo),
                weight: Vec3::ONE,
                pdf: f,
                delta: true,
            });
        }
        // Fresnel < 1 here, so refraction exists; fall back anyway.
        let Some(wi) = refract_z(wo, self.ior) else {
            return Some(BsdfSample {
                wi: reflect_z(wo),
                weight: Vec3::ONE,
                pdf: 1.0,
                delta: true,
            });
        };
        Some(BsdfSample {
            wi,
            weight: self.tint,
            pdf: 1.0 - f,
            delta: true,
        })
    }

    pub(super) fn whitted(&self) -> WhittedCoeffs {
        let f0 = fresnel_dielectric(1.0, self.ior);
        WhittedCoeffs {
            ks: Vec3::splat(f0),
            exponent: 1000.0,
            kr: Vec3::splat(f0),
            kt: self.tint * (1.0 - f0),
            ior: self.ior,
            ..WhittedCoeffs::BLACK
        }
    }
}
