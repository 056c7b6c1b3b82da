//! Lambertian reflector, two-sided.

use super::common::{cosine_on, same_side};
use super::{BsdfSample, WhittedCoeffs};
use glam::{Vec2, Vec3};
use std::f32::consts::PI;

/// Lambertian reflector.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Diffuse {
    pub reflectance: Vec3,
}

impl Diffuse {
    pub fn new(reflectance: Vec3) -> Self {
        Diffuse { reflectance }
    }

    pub(super) fn eval(&self, wo: Vec3, wi: Vec3) -> Vec3 {
        if same_side(wo, wi) {
            self.reflectance * (wi.z.abs() / PI)
        } else {
            Vec3::ZERO
        }
    }

    pub(super) fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        if same_side(wo, wi) {
            wi.z.abs() / PI
        } else {
            0.0
        }
    }

    pub(super) fn sample(&self, wo: Vec3, u: Vec2) -> Option<BsdfSample> {
        let wi = cosine_on(u, wo.z > 0.0);
        if wi.z == 0.0 {
            return None;
        }
        Some(BsdfSample {
            wi,
            weight: self.reflectance,
            pdf: wi.z.abs() / PI,
            delta: false,
        })
    }

    pub(super) fn whitted(&self) -> WhittedCoeffs {
        WhittedCoeffs {
            ka: self.reflectance,
            kd: self.reflectance,
            ..WhittedCoeffs::BLACK
        }
    }
}
