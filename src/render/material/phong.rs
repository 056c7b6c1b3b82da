//! Phong: the classic coefficients verbatim for the Whitted tracer, the
//! normalized modified Phong BRDF `kd/pi + ks (n+2)/(2 pi) cos^n(alpha)`
//! plus mirror and refraction lobes for the path tracer.

use super::common::{luminance, side};
use super::{BsdfSample, WhittedCoeffs};
use crate::render::microfacet::{reflect_z, refract_z};
use crate::render::warp::{Frame, cosine_hemisphere};
use glam::{Vec2, Vec3};
use std::f32::consts::PI;

/// Phong material. `coeffs` are kept verbatim for the Whitted tracer; the
/// path tracer uses them scaled by `scale` so that kd + ks + kr + kt <= 1.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Phong {
    coeffs: WhittedCoeffs,
    /// Energy-conservation scale applied to kd, ks, kr, kt in the path tracer.
    scale: f32,
    /// Cumulative lobe-selection probabilities: diffuse, glossy, mirror,
    /// transmission (the last is 1 unless the material is black).
    cdf: [f32; 4],
}

impl Phong {
    /// Derives the path-tracing normalisation from the Whitted coefficients.
    pub fn new(coeffs: WhittedCoeffs) -> Self {
        let sum = coeffs.kd + coeffs.ks + coeffs.kr + coeffs.kt;
        let max = sum.max_element();
        let scale = if max > 1.0 { 1.0 / max } else { 1.0 };
        let w = [
            luminance(coeffs.kd),
            luminance(coeffs.ks),
            luminance(coeffs.kr),
            luminance(coeffs.kt),
        ];
        let total: f32 = w.iter().sum();
        let mut cdf = [0.0; 4];
        if total > 0.0 {
            let mut acc = 0.0;
            for i in 0..4 {
                acc += w[i] / total;
                cdf[i] = acc;
            }
            // Guard against round-off: the last non-empty lobe ends at 1.
            for i in (0..4).rev() {
                if w[i] > 0.0 {
                    for c in cdf.iter_mut().skip(i) {
                        *c = 1.0;
                    }
                    break;
                }
            }
        }
        Phong { coeffs, scale, cdf }
    }

    pub fn coeffs(&self) -> &WhittedCoeffs {
        &self.coeffs
    }

    /// The factor applied to kd, ks, kr and kt by the path tracer.
    pub fn scale(&self) -> f32 {
        self.scale
    }

    /// Probabilities of the diffuse, glossy, mirror and transmission lobes.
    pub fn lobe_probabilities(&self) -> [f32; 4] {
        let c = self.cdf;
        [c[0], c[1] - c[0], c[2] - c[1], c[3] - c[2]]
    }

    fn glossy_value(&self, wo: Vec3, wi: Vec3) -> f32 {
        let cos_a = reflect_z(wo).dot(wi);
        if cos_a <= 0.0 {
            0.0
        } else {
            cos_a.powf(self.coeffs.exponent)
        }
    }

    /// eval with wo.z > 0.
    fn eval_up(&self, wo: Vec3, wi: Vec3) -> Vec3 {
        if wi.z <= 0.0 {
            return Vec3::ZERO;
        }
        let n = self.coeffs.exponent;
        let kd = self.coeffs.kd * self.scale;
        let ks = self.coeffs.ks * self.scale;
        (kd / PI + ks * ((n + 2.0) / (2.0 * PI)) * self.glossy_value(wo, wi)) * wi.z
    }

    /// pdf with wo.z > 0.
    fn pdf_up(&self, wo: Vec3, wi: Vec3) -> f32 {
        if wi.z <= 0.0 {
            return 0.0;
        }
        let [pd, ps, _, _] = self.lobe_probabilities();
        let n = self.coeffs.exponent;
        pd * wi.z / PI + ps * (n + 1.0) / (2.0 * PI) * self.glossy_value(wo, wi)
    }

    pub(super) fn eval(&self, wo: Vec3, wi: Vec3) -> Vec3 {
        let flip = wo.z < 0.0;
        self.eval_up(side(wo, flip), side(wi, flip))
    }

    pub(super) fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        let flip = wo.z < 0.0;
        self.pdf_up(side(wo, flip), side(wi, flip))
    }

    pub(super) fn sample(&self, wo: Vec3, u_lobe: f32, u: Vec2) -> Option<BsdfSample> {
        let flip = wo.z < 0.0;
        let wo_up = side(wo, flip);
        let lobe = self.cdf.iter().position(|&c| u_lobe < c)?;
        let probs = self.lobe_probabilities();
        match lobe {
            0 | 1 => {
                let wi_up = if lobe == 0 {
                    cosine_hemisphere(u)
                } else {
                    // cos^n lobe about the mirror direction.
                    let cos_a = u.x.powf(1.0 / (self.coeffs.exponent + 1.0));
                    let sin_a = (1.0 - cos_a * cos_a).max(0.0).sqrt();
                    let phi = 2.0 * PI * u.y;
                    Frame::from_z(reflect_z(wo_up)).to_world(Vec3::new(
                        sin_a * phi.cos(),
                        sin_a * phi.sin(),
                        cos_a,
                    ))
                };
                if wi_up.z <= 0.0 {
                    return None;
                }
                let pdf = self.pdf_up(wo_up, wi_up);
                if pdf <= 0.0 {
                    return None;
                }
                Some(BsdfSample {
                    wi: side(wi_up, flip),
                    weight: self.eval_up(wo_up, wi_up) / pdf,
                    pdf,
                    delta: false,
                })
            }
            2 => Some(BsdfSample {
                wi: reflect_z(wo),
                weight: self.coeffs.kr * self.scale / probs[2],
                pdf: probs[2],
                delta: true,
            }),
            _ => Some(BsdfSample {
                // Total internal reflection sends kt's energy back.
                wi: refract_z(wo, self.coeffs.ior).unwrap_or_else(|| reflect_z(wo)),
                weight: self.coeffs.kt * self.scale / probs[3],
                pdf: probs[3],
                delta: true,
            }),
        }
    }

    pub(super) fn albedo(&self) -> Vec3 {
        let c = &self.coeffs;
        ((c.kd + c.ks + c.kr + c.kt) * self.scale).min(Vec3::ONE)
    }

    /// Only the mirror and refraction lobes carry energy.
    pub(super) fn is_specular(&self) -> bool {
        let [pd, ps, _, _] = self.lobe_probabilities();
        pd + ps == 0.0 && self.cdf[3] > 0.0
    }

    pub(super) fn whitted(&self) -> WhittedCoeffs {
        self.coeffs
    }
}
