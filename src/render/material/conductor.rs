//! Rough conductor: GGX microfacets with height-correlated Smith G and
//! visible-normal sampling, a perfect mirror below [`MIRROR_ALPHA`];
//! Fresnel from a complex IOR or Schlick's F0.

use super::common::side;
use super::{BsdfSample, WhittedCoeffs};
use crate::render::microfacet::{Ggx, fresnel_conductor, fresnel_schlick, reflect, reflect_z};
use glam::{Vec2, Vec3};

/// Fresnel model of a conductor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ConductorFresnel {
    /// Complex index of refraction `eta + i k` per RGB channel.
    Complex { eta: Vec3, k: Vec3 },
    /// Schlick's approximation from a normal-incidence colour.
    Schlick { f0: Vec3 },
}

impl ConductorFresnel {
    pub fn eval(&self, cos_i: f32) -> Vec3 {
        match *self {
            ConductorFresnel::Complex { eta, k } => fresnel_conductor(cos_i, eta, k),
            ConductorFresnel::Schlick { f0 } => fresnel_schlick(cos_i, f0),
        }
    }
}

/// Below this GGX alpha (on both axes) a conductor is a perfect mirror.
pub const MIRROR_ALPHA: f32 = 1e-3;

/// Rough conductor: GGX microfacets, height-correlated Smith G, visible
/// normal sampling; a perfect mirror when `ggx` is `None`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Conductor {
    pub fresnel: ConductorFresnel,
    pub ggx: Option<Ggx>,
}

/// Named presets: complex IOR (eta, k) of metals at roughly 650, 550 and
/// 450 nm (the RGB fits commonly used by Mitsuba and pbrt scenes).
pub const METALS: [(&str, [f32; 3], [f32; 3]); 4] = [
    (
        "gold",
        [0.143_119, 0.374_957, 1.442_48],
        [3.983_16, 2.385_72, 1.603_22],
    ),
    (
        "silver",
        [0.155_265, 0.116_723, 0.138_342],
        [4.828_35, 3.122_25, 2.146_96],
    ),
    (
        "copper",
        [0.200_438, 0.924_033, 1.102_21],
        [3.912_95, 2.452_85, 2.142_19],
    ),
    (
        "aluminium",
        [1.657_46, 0.880_369, 0.521_229],
        [9.223_87, 6.269_52, 4.837],
    ),
];

impl Conductor {
    /// `alpha_x`, `alpha_y` below [`MIRROR_ALPHA`] on both axes give a mirror.
    pub fn new(fresnel: ConductorFresnel, alpha_x: f32, alpha_y: f32) -> Self {
        let ggx = if alpha_x < MIRROR_ALPHA && alpha_y < MIRROR_ALPHA {
            None
        } else {
            Some(Ggx::new(
                alpha_x.max(MIRROR_ALPHA),
                alpha_y.max(MIRROR_ALPHA),
            ))
        };
        Conductor { fresnel, ggx }
    }

    /// Complex-IOR conductor from a preset name (see [`METALS`]).
    pub fn metal(name: &str, alpha: f32) -> Option<Self> {
        let (_, eta, k) = METALS.iter().find(|m| m.0 == name)?;
        Some(Conductor::new(
            ConductorFresnel::Complex {
                eta: Vec3::from(*eta),
                k: Vec3::from(*k),
            },
            alpha,
            alpha,
        ))
    }

    pub(super) fn eval(&self, wo: Vec3, wi: Vec3) -> Vec3 {
        let Some(ggx) = self.ggx else {
            return Vec3::ZERO;
        };
        let flip = wo.z < 0.0;
        let (wo, wi) = (side(wo, flip), side(wi, flip));
        if wi.z <= 0.0 {
            return Vec3::ZERO;
        }
        let m = (wo + wi).normalize();
        let f = self.fresnel.eval(wo.dot(m));
        f * (ggx.d(m) * ggx.g2(wo, wi) / (4.0 * wo.z))
    }

    pub(super) fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        let Some(ggx) = self.ggx else {
            return 0.0;
        };
        let flip = wo.z < 0.0;
        let (wo, wi) = (side(wo, flip), side(wi, flip));
        if wi.z <= 0.0 {
            return 0.0;
        }
        let m = (wo + wi).normalize();
        let wo_m = wo.dot(m);
        if wo_m <= 0.0 {
            return 0.0;
        }
        ggx.d_visible(wo, m) / (4.0 * wo_m)
    }

    pub(super) fn sample(&self, wo: Vec3, u: Vec2) -> Option<BsdfSample> {
        let flip = wo.z < 0.0;
        let wo = side(wo, flip);
        let Some(ggx) = self.ggx else {
            return Some(BsdfSample {
                wi: side(reflect_z(wo), flip),
                weight: self.fresnel.eval(wo.z),
                pdf: 1.0,
                delta: true,
            });
        };
        let m = ggx.sample_visible(wo, u);
        let wo_m = wo.dot(m);
        if wo_m <= 0.0 {
            return None;
        }
        let wi = reflect(wo, m);
        if wi.z <= 0.0 {
            return None;
        }
        let pdf = ggx.d_visible(wo, m) / (4.0 * wo_m);
        if pdf.is_nan() || pdf <= 0.0 {
            return None;
        }
        // f cos / pdf = F G2 / G1(wo), independent of D.
        let weight = self.fresnel.eval(wo_m) * (ggx.g2(wo, wi) / ggx.g1(wo));
        Some(BsdfSample {
            wi: side(wi, flip),
            weight,
            pdf,
            delta: false,
        })
    }

    pub(super) fn whitted(&self) -> WhittedCoeffs {
        let f0 = self.fresnel.eval(1.0);
        let alpha = self.ggx.map_or(0.0, |g| (g.alpha_x * g.alpha_y).sqrt());
        // Smooth metals mirror; rough ones blur into a coloured diffuse
        // look (Whitted has no glossy reflection rays).
        let t = (alpha / 0.25).clamp(0.0, 1.0);
        WhittedCoeffs {
            ka: f0 * t,
            kd: f0 * t,
            ks: f0,
            exponent: (2.0 / (alpha * alpha).max(1e-4) - 2.0).clamp(1.0, 1e4),
            kr: f0 * (1.0 - t),
            kt: Vec3::ZERO,
            ior: 1.0,
        }
    }
}
