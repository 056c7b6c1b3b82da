//! Two-sided thin leaf: Lambertian reflection and Lambertian
//! transmission, with front and back colours chosen by the side `wo` lies
//! on (the viewer's side).

use super::common::{cosine_on, luminance, same_side};
use super::{BsdfSample, WhittedCoeffs};
use glam::{Vec2, Vec3};
use std::f32::consts::PI;

/// Two-sided thin leaf: Lambertian reflection and Lambertian transmission.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Leaf {
    /// Index 0 = front (+z), 1 = back.
    pub reflectance: [Vec3; 2],
    pub transmittance: [Vec3; 2],
}

impl Leaf {
    fn side_index(wo: Vec3) -> usize {
        if wo.z >= 0.0 { 0 } else { 1 }
    }

    /// Probability of choosing reflection for the given side.
    fn reflect_probability(&self, s: usize) -> f32 {
        let r = luminance(self.reflectance[s]);
        let t = luminance(self.transmittance[s]);
        if r + t > 0.0 { r / (r + t) } else { 0.0 }
    }

    pub(super) fn eval(&self, wo: Vec3, wi: Vec3) -> Vec3 {
        let s = Leaf::side_index(wo);
        let c = if same_side(wo, wi) {
            self.reflectance[s]
        } else {
            self.transmittance[s]
        };
        c * (wi.z.abs() / PI)
    }

    pub(super) fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        let s = Leaf::side_index(wo);
        let pr = self.reflect_probability(s);
        let has_any = luminance(self.reflectance[s] + self.transmittance[s]) > 0.0;
        if !has_any || wi.z == 0.0 {
            return 0.0;
        }
        let p = if same_side(wo, wi) { pr } else { 1.0 - pr };
        p * wi.z.abs() / PI
    }

    pub(super) fn sample(&self, wo: Vec3, u_lobe: f32, u: Vec2) -> Option<BsdfSample> {
        let s = Leaf::side_index(wo);
        if luminance(self.reflectance[s] + self.transmittance[s]) <= 0.0 {
            return None;
        }
        let pr = self.reflect_probability(s);
        let reflect = u_lobe < pr;
        let up = (wo.z > 0.0) == reflect;
        let wi = cosine_on(u, up);
        if wi.z == 0.0 {
            return None;
        }
        let (c, p) = if reflect {
            (self.reflectance[s], pr)
        } else {
            (self.transmittance[s], 1.0 - pr)
        };
        Some(BsdfSample {
            wi,
            weight: c / p,
            pdf: p * wi.z.abs() / PI,
            delta: false,
        })
    }

    pub(super) fn albedo(&self) -> Vec3 {
        self.reflectance[0] + self.transmittance[0]
    }

    pub(super) fn whitted(&self) -> WhittedCoeffs {
        WhittedCoeffs {
            ka: self.reflectance[0],
            kd: self.reflectance[0],
            ..WhittedCoeffs::BLACK
        }
    }
}
