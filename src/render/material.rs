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
//! # Scene file
//!
//! A `[[material]]` table is a flat [`MaterialDesc`]: a `name`, a `type`,
//! and the fields that type uses. A field another type uses is an error
//! (`material "glass": field "exponent" is not used by type "dielectric"`).
//! Colours are linear RGB triples; reflectances must lie in [0, 1].
//!
//! ```toml
//! [[material]]            # Lambertian
//! name = "clay"
//! type = "diffuse"
//! color = [0.8, 0.6, 0.4]          # reflectance, default 0.8 grey
//!
//! [[material]]            # Phong: Whitted uses the coefficients as-is;
//! name = "plastic"        # the path tracer uses the normalized modified
//! type = "phong"          # Phong BRDF kd/pi + ks (n+2)/(2 pi) cos^n(alpha)
//! ka = [0.1, 0.1, 0.1]             # ambient (Whitted only), default 0
//! kd = [0.5, 0.1, 0.1]             # diffuse, default 0.5
//! ks = [0.3, 0.3, 0.3]             # glossy, default 0
//! exponent = 64.0                  # Phong exponent n >= 0, default 32
//! kr = [0.0, 0.0, 0.0]             # perfect mirror, default 0
//! kt = [0.0, 0.0, 0.0]             # perfect refraction, default 0
//! ior = 1.5                        # used by kt, >= 1, default 1.5
//!
//! [[material]]            # rough conductor (GGX, visible-normal sampling)
//! name = "gold"
//! type = "conductor"
//! metal = "gold"                   # gold | silver | copper | aluminium
//! # or eta = [..], k = [..]        # complex IOR per RGB channel
//! # or color = [0.9, 0.6, 0.3]     # F0 colour, Schlick's Fresnel
//! roughness = 0.2                  # GGX alpha in [0, 1]; 0 = perfect mirror
//! roughness_v = 0.05               # optional: alpha along v (anisotropic)
//!
//! [[material]]            # smooth dielectric
//! name = "glass"
//! type = "dielectric"
//! ior = 1.5                        # > 1, default 1.5
//! color = [1.0, 1.0, 1.0]          # transmission tint, default white
//!
//! [[material]]            # two-sided leaf: diffuse reflection + transmission
//! name = "leaf"
//! type = "leaf"
//! color = [0.10, 0.30, 0.05]       # front reflectance
//! transmittance = [0.10, 0.35, 0.05] # front transmittance
//! back_color = [0.15, 0.30, 0.10]  # default: color
//! back_transmittance = [0.1, 0.35, 0.05] # default: transmittance
//!
//! [[material]]            # area light
//! name = "lamp"
//! type = "emissive"
//! color = [1.0, 0.9, 0.8]          # radiance colour, default white
//! strength = 10.0                  # multiplier, W/(m^2 sr), default 1
//! two_sided = false                # default false: emits toward +normal only
//! ```
//!
//! The leaf's colours are chosen by the side `wo` lies on (the viewer's
//! side). Its BSDF is reciprocal when the front and back transmittances are
//! equal; distinct ones are an artistic control. `build` rejects a side whose
//! reflectance + transmittance exceeds 1 in any channel.

use crate::render::microfacet::{
    Ggx, fresnel_conductor, fresnel_dielectric, fresnel_schlick, reflect, reflect_z, refract_z,
};
use crate::render::warp::{Frame, cosine_hemisphere};
use glam::{Vec2, Vec3};
use serde::Deserialize;
use std::f32::consts::PI;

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

/// Lambertian reflector.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Diffuse {
    pub reflectance: Vec3,
}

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

/// Smooth dielectric interface; `ior` = inside / outside.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dielectric {
    pub ior: f32,
    pub tint: Vec3,
}

/// Two-sided thin leaf: Lambertian reflection and Lambertian transmission.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Leaf {
    /// Index 0 = front (+z), 1 = back.
    pub reflectance: [Vec3; 2],
    pub transmittance: [Vec3; 2],
}

/// Area light surface with no BSDF (paths end on it).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Emissive {
    /// Emitted radiance, W/(m^2 sr), linear sRGB.
    pub radiance: Vec3,
    pub two_sided: bool,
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

pub(crate) fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// Mirrors a local direction across the tangent plane when `flip`.
#[inline]
fn side(v: Vec3, flip: bool) -> Vec3 {
    if flip { Vec3::new(v.x, v.y, -v.z) } else { v }
}

#[inline]
fn same_side(wo: Vec3, wi: Vec3) -> bool {
    wo.z * wi.z > 0.0
}

/// Cosine-weighted direction on the hemisphere of sign `up`.
#[inline]
fn cosine_on(u: Vec2, up: bool) -> Vec3 {
    side(cosine_hemisphere(u), !up)
}

impl Diffuse {
    pub fn new(reflectance: Vec3) -> Self {
        Diffuse { reflectance }
    }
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
}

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
            Material::Diffuse(d) => {
                if same_side(wo, wi) {
                    d.reflectance * (wi.z.abs() / PI)
                } else {
                    Vec3::ZERO
                }
            }
            Material::Phong(p) => {
                let flip = wo.z < 0.0;
                p.eval_up(side(wo, flip), side(wi, flip))
            }
            Material::Conductor(c) => {
                let Some(ggx) = c.ggx else {
                    return Vec3::ZERO;
                };
                let flip = wo.z < 0.0;
                let (wo, wi) = (side(wo, flip), side(wi, flip));
                if wi.z <= 0.0 {
                    return Vec3::ZERO;
                }
                let m = (wo + wi).normalize();
                let f = c.fresnel.eval(wo.dot(m));
                f * (ggx.d(m) * ggx.g2(wo, wi) / (4.0 * wo.z))
            }
            Material::Dielectric(_) | Material::Emissive(_) => Vec3::ZERO,
            Material::Leaf(l) => {
                let s = Leaf::side_index(wo);
                let c = if same_side(wo, wi) {
                    l.reflectance[s]
                } else {
                    l.transmittance[s]
                };
                c * (wi.z.abs() / PI)
            }
        }
    }

    /// Solid-angle pdf with which `sample` returns `wi` (non-delta part).
    pub fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        if wo.z == 0.0 {
            return 0.0;
        }
        match self {
            Material::Diffuse(_) => {
                if same_side(wo, wi) {
                    wi.z.abs() / PI
                } else {
                    0.0
                }
            }
            Material::Phong(p) => {
                let flip = wo.z < 0.0;
                p.pdf_up(side(wo, flip), side(wi, flip))
            }
            Material::Conductor(c) => {
                let Some(ggx) = c.ggx else {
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
            Material::Dielectric(_) | Material::Emissive(_) => 0.0,
            Material::Leaf(l) => {
                let s = Leaf::side_index(wo);
                let pr = l.reflect_probability(s);
                let has_any = luminance(l.reflectance[s] + l.transmittance[s]) > 0.0;
                if !has_any || wi.z == 0.0 {
                    return 0.0;
                }
                let p = if same_side(wo, wi) { pr } else { 1.0 - pr };
                p * wi.z.abs() / PI
            }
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
            Material::Diffuse(d) => {
                let wi = cosine_on(u, wo.z > 0.0);
                if wi.z == 0.0 {
                    return None;
                }
                Some(BsdfSample {
                    wi,
                    weight: d.reflectance,
                    pdf: wi.z.abs() / PI,
                    delta: false,
                })
            }
            Material::Phong(p) => {
                let flip = wo.z < 0.0;
                let wo_up = side(wo, flip);
                let lobe = p.cdf.iter().position(|&c| u_lobe < c)?;
                let probs = p.lobe_probabilities();
                match lobe {
                    0 | 1 => {
                        let wi_up = if lobe == 0 {
                            cosine_hemisphere(u)
                        } else {
                            // cos^n lobe about the mirror direction.
                            let cos_a = u.x.powf(1.0 / (p.coeffs.exponent + 1.0));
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
                        let pdf = p.pdf_up(wo_up, wi_up);
                        if pdf <= 0.0 {
                            return None;
                        }
                        Some(BsdfSample {
                            wi: side(wi_up, flip),
                            weight: p.eval_up(wo_up, wi_up) / pdf,
                            pdf,
                            delta: false,
                        })
                    }
                    2 => Some(BsdfSample {
                        wi: reflect_z(wo),
                        weight: p.coeffs.kr * p.scale / probs[2],
                        pdf: probs[2],
                        delta: true,
                    }),
                    _ => Some(BsdfSample {
                        // Total internal reflection sends kt's energy back.
                        wi: refract_z(wo, p.coeffs.ior).unwrap_or_else(|| reflect_z(wo)),
                        weight: p.coeffs.kt * p.scale / probs[3],
                        pdf: probs[3],
                        delta: true,
                    }),
                }
            }
            Material::Conductor(c) => {
                let flip = wo.z < 0.0;
                let wo = side(wo, flip);
                let Some(ggx) = c.ggx else {
                    return Some(BsdfSample {
                        wi: side(reflect_z(wo), flip),
                        weight: c.fresnel.eval(wo.z),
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
                let weight = c.fresnel.eval(wo_m) * (ggx.g2(wo, wi) / ggx.g1(wo));
                Some(BsdfSample {
                    wi: side(wi, flip),
                    weight,
                    pdf,
                    delta: false,
                })
            }
            Material::Dielectric(d) => {
                let f = fresnel_dielectric(wo.z, d.ior);
                if u_lobe < f {
                    return Some(BsdfSample {
                        wi: reflect_z(wo),
                        weight: Vec3::ONE,
                        pdf: f,
                        delta: true,
                    });
                }
                // Fresnel < 1 here, so refraction exists; fall back anyway.
                let Some(wi) = refract_z(wo, d.ior) else {
                    return Some(BsdfSample {
                        wi: reflect_z(wo),
                        weight: Vec3::ONE,
                        pdf: 1.0,
                        delta: true,
                    });
                };
                Some(BsdfSample {
                    wi,
                    weight: d.tint,
                    pdf: 1.0 - f,
                    delta: true,
                })
            }
            Material::Leaf(l) => {
                let s = Leaf::side_index(wo);
                if luminance(l.reflectance[s] + l.transmittance[s]) <= 0.0 {
                    return None;
                }
                let pr = l.reflect_probability(s);
                let reflect = u_lobe < pr;
                let up = (wo.z > 0.0) == reflect;
                let wi = cosine_on(u, up);
                if wi.z == 0.0 {
                    return None;
                }
                let (c, p) = if reflect {
                    (l.reflectance[s], pr)
                } else {
                    (l.transmittance[s], 1.0 - pr)
                };
                Some(BsdfSample {
                    wi,
                    weight: c / p,
                    pdf: p * wi.z.abs() / PI,
                    delta: false,
                })
            }
            Material::Emissive(_) => None,
        }
    }

    /// Radiance emitted toward `wo` (local frame).
    pub fn emitted(&self, wo: Vec3) -> Vec3 {
        match self {
            Material::Emissive(e) if e.two_sided || wo.z > 0.0 => e.radiance,
            _ => Vec3::ZERO,
        }
    }

    /// Surface colour for the albedo AOV.
    pub fn albedo(&self) -> Vec3 {
        match self {
            Material::Diffuse(d) => d.reflectance,
            Material::Phong(p) => {
                let c = &p.coeffs;
                ((c.kd + c.ks + c.kr + c.kt) * p.scale).min(Vec3::ONE)
            }
            Material::Conductor(c) => c.fresnel.eval(1.0),
            Material::Dielectric(d) => d.tint,
            Material::Leaf(l) => l.reflectance[0] + l.transmittance[0],
            Material::Emissive(e) => {
                let m = e.radiance.max_element();
                if m > 0.0 { e.radiance / m } else { Vec3::ZERO }
            }
        }
    }

    pub fn is_emissive(&self) -> bool {
        matches!(self, Material::Emissive(e) if e.radiance.max_element() > 0.0)
    }

    /// Only delta lobes: next-event estimation is pointless here.
    pub fn is_specular(&self) -> bool {
        match self {
            Material::Diffuse(_) | Material::Leaf(_) | Material::Emissive(_) => false,
            Material::Phong(p) => {
                let [pd, ps, _, _] = p.lobe_probabilities();
                pd + ps == 0.0 && p.cdf[3] > 0.0
            }
            Material::Conductor(c) => c.ggx.is_none(),
            Material::Dielectric(_) => true,
        }
    }

    /// Coefficients for the Whitted tracer. Phong is used verbatim; the
    /// others map to the closest classic equivalent.
    pub fn whitted(&self) -> WhittedCoeffs {
        match self {
            Material::Diffuse(d) => WhittedCoeffs {
                ka: d.reflectance,
                kd: d.reflectance,
                ..WhittedCoeffs::BLACK
            },
            Material::Phong(p) => p.coeffs,
            Material::Conductor(c) => {
                let f0 = c.fresnel.eval(1.0);
                let alpha = c.ggx.map_or(0.0, |g| (g.alpha_x * g.alpha_y).sqrt());
                // Smooth metals mirror; rough ones blur into a coloured
                // diffuse look (Whitted has no glossy reflection rays).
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
            Material::Dielectric(d) => {
                let f0 = fresnel_dielectric(1.0, d.ior);
                WhittedCoeffs {
                    ks: Vec3::splat(f0),
                    exponent: 1000.0,
                    kr: Vec3::splat(f0),
                    kt: d.tint * (1.0 - f0),
                    ior: d.ior,
                    ..WhittedCoeffs::BLACK
                }
            }
            Material::Leaf(l) => WhittedCoeffs {
                ka: l.reflectance[0],
                kd: l.reflectance[0],
                ..WhittedCoeffs::BLACK
            },
            Material::Emissive(_) => WhittedCoeffs::BLACK,
        }
    }
}

// ---------------------------------------------------------------------------
// Scene description

/// A `[[material]]` table (see the module docs for each type's fields).
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MaterialDesc {
    pub name: String,
    #[serde(rename = "type")]
    pub kind: String,
    pub color: Option<[f32; 3]>,
    // phong
    pub ka: Option<[f32; 3]>,
    pub kd: Option<[f32; 3]>,
    pub ks: Option<[f32; 3]>,
    pub exponent: Option<f32>,
    pub kr: Option<[f32; 3]>,
    pub kt: Option<[f32; 3]>,
    pub ior: Option<f32>,
    // conductor
    pub metal: Option<String>,
    pub eta: Option<[f32; 3]>,
    pub k: Option<[f32; 3]>,
    pub roughness: Option<f32>,
    pub roughness_v: Option<f32>,
    // leaf
    pub transmittance: Option<[f32; 3]>,
    pub back_color: Option<[f32; 3]>,
    pub back_transmittance: Option<[f32; 3]>,
    // emissive
    pub strength: Option<f32>,
    pub two_sided: Option<bool>,
}

/// Why a [`MaterialDesc`] does not build; names the material and field.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum MaterialError {
    #[error(
        "material \"{material}\": unknown type \"{kind}\" (expected diffuse, phong, conductor, dielectric, leaf or emissive)"
    )]
    UnknownType { material: String, kind: String },
    #[error("material \"{material}\": field \"{field}\" is not used by type \"{kind}\"")]
    UnusedField {
        material: String,
        field: &'static str,
        kind: String,
    },
    #[error("material \"{material}\": field \"{field}\" {reason}")]
    InvalidField {
        material: String,
        field: &'static str,
        reason: String,
    },
}

impl MaterialError {
    /// The offending field (`"type"` for an unknown type), so the scene
    /// loader can point at its line.
    pub fn field(&self) -> &'static str {
        match self {
            MaterialError::UnknownType { .. } => "type",
            MaterialError::UnusedField { field, .. }
            | MaterialError::InvalidField { field, .. } => field,
        }
    }
}

const TYPES: [(&str, &[&str]); 6] = [
    ("diffuse", &["color"]),
    ("phong", &["ka", "kd", "ks", "exponent", "kr", "kt", "ior"]),
    (
        "conductor",
        &["metal", "eta", "k", "color", "roughness", "roughness_v"],
    ),
    ("dielectric", &["ior", "color"]),
    (
        "leaf",
        &["color", "transmittance", "back_color", "back_transmittance"],
    ),
    ("emissive", &["color", "strength", "two_sided"]),
];

impl MaterialDesc {
    fn set_fields(&self) -> [(&'static str, bool); 18] {
        [
            ("color", self.color.is_some()),
            ("ka", self.ka.is_some()),
            ("kd", self.kd.is_some()),
            ("ks", self.ks.is_some()),
            ("exponent", self.exponent.is_some()),
            ("kr", self.kr.is_some()),
            ("kt", self.kt.is_some()),
            ("ior", self.ior.is_some()),
            ("metal", self.metal.is_some()),
            ("eta", self.eta.is_some()),
            ("k", self.k.is_some()),
            ("roughness", self.roughness.is_some()),
            ("roughness_v", self.roughness_v.is_some()),
            ("transmittance", self.transmittance.is_some()),
            ("back_color", self.back_color.is_some()),
            ("back_transmittance", self.back_transmittance.is_some()),
            ("strength", self.strength.is_some()),
            ("two_sided", self.two_sided.is_some()),
        ]
    }

    fn invalid(&self, field: &'static str, reason: impl Into<String>) -> MaterialError {
        MaterialError::InvalidField {
            material: self.name.clone(),
            field,
            reason: reason.into(),
        }
    }

    /// A reflectance-like colour: finite, each channel in [0, 1].
    fn unit_color(
        &self,
        field: &'static str,
        v: Option<[f32; 3]>,
        default: [f32; 3],
    ) -> Result<Vec3, MaterialError> {
        let c = v.unwrap_or(default);
        if c.iter().all(|x| x.is_finite() && (0.0..=1.0).contains(x)) {
            Ok(Vec3::from(c))
        } else {
            Err(self.invalid(field, format!("must have components in [0, 1], got {c:?}")))
        }
    }

    fn unit_scalar(
        &self,
        field: &'static str,
        v: Option<f32>,
        default: f32,
    ) -> Result<f32, MaterialError> {
        let x = v.unwrap_or(default);
        if x.is_finite() && (0.0..=1.0).contains(&x) {
            Ok(x)
        } else {
            Err(self.invalid(field, format!("must be in [0, 1], got {x}")))
        }
    }

    /// Validates the description and builds the render-time material.
    pub fn build(&self) -> Result<Material, MaterialError> {
        let Some((kind, allowed)) = TYPES.iter().find(|(t, _)| *t == self.kind) else {
            return Err(MaterialError::UnknownType {
                material: self.name.clone(),
                kind: self.kind.clone(),
            });
        };
        if let Some((field, _)) = self
            .set_fields()
            .into_iter()
            .find(|(f, set)| *set && !allowed.contains(f))
        {
            return Err(MaterialError::UnusedField {
                material: self.name.clone(),
                field,
                kind: kind.to_string(),
            });
        }
        match *kind {
            "diffuse" => Ok(Material::diffuse(
                self.unit_color("color", self.color, [0.8; 3])?,
            )),
            "phong" => {
                let exponent = self.exponent.unwrap_or(32.0);
                if !(exponent.is_finite() && (0.0..=1e6).contains(&exponent)) {
                    return Err(
                        self.invalid("exponent", format!("must be in [0, 1e6], got {exponent}"))
                    );
                }
                let ior = self.ior.unwrap_or(1.5);
                if !(ior.is_finite() && ior >= 1.0) {
                    return Err(self.invalid("ior", format!("must be >= 1.0, got {ior}")));
                }
                Ok(Material::Phong(Phong::new(WhittedCoeffs {
                    ka: self.unit_color("ka", self.ka, [0.0; 3])?,
                    kd: self.unit_color("kd", self.kd, [0.5; 3])?,
                    ks: self.unit_color("ks", self.ks, [0.0; 3])?,
                    exponent,
                    kr: self.unit_color("kr", self.kr, [0.0; 3])?,
                    kt: self.unit_color("kt", self.kt, [0.0; 3])?,
                    ior,
                })))
            }
            "conductor" => self.build_conductor(),
            "dielectric" => {
                let ior = self.ior.unwrap_or(1.5);
                if !(ior.is_finite() && ior > 1.0) {
                    return Err(self.invalid("ior", format!("must be > 1.0, got {ior}")));
                }
                Ok(Material::Dielectric(Dielectric {
                    ior,
                    tint: self.unit_color("color", self.color, [1.0; 3])?,
                }))
            }
            "leaf" => {
                let r0 = self.unit_color("color", self.color, [0.10, 0.30, 0.05])?;
                let t0 =
                    self.unit_color("transmittance", self.transmittance, [0.10, 0.35, 0.05])?;
                let r1 = self.unit_color("back_color", self.back_color, r0.to_array())?;
                let t1 =
                    self.unit_color("back_transmittance", self.back_transmittance, t0.to_array())?;
                let back_field = if self.back_transmittance.is_some() {
                    "back_transmittance"
                } else {
                    "back_color"
                };
                for (field, side, r, t) in [
                    ("transmittance", "front", r0, t0),
                    (back_field, "back", r1, t1),
                ] {
                    if (r + t).max_element() > 1.0 + 1e-6 {
                        return Err(self.invalid(
                            field,
                            format!(
                                "makes the {side} reflectance + transmittance exceed 1 (got {:?})",
                                (r + t).to_array()
                            ),
                        ));
                    }
                }
                Ok(Material::Leaf(Leaf {
                    reflectance: [r0, r1],
                    transmittance: [t0, t1],
                }))
            }
            "emissive" => {
                let c = self.color.unwrap_or([1.0; 3]);
                if !c.iter().all(|x| x.is_finite() && *x >= 0.0) {
                    return Err(
                        self.invalid("color", format!("must be finite and >= 0, got {c:?}"))
                    );
                }
                let s = self.strength.unwrap_or(1.0);
                if !(s.is_finite() && s >= 0.0) {
                    return Err(
                        self.invalid("strength", format!("must be finite and >= 0, got {s}"))
                    );
                }
                Ok(Material::emissive(
                    Vec3::from(c) * s,
                    self.two_sided.unwrap_or(false),
                ))
            }
            _ => unreachable!("TYPES and this match list the same names"),
        }
    }

    fn build_conductor(&self) -> Result<Material, MaterialError> {
        let alpha_u = self.unit_scalar("roughness", self.roughness, 0.0)?;
        let alpha_v = self.unit_scalar("roughness_v", self.roughness_v, alpha_u)?;
        let sources = [
            self.metal.is_some(),
            self.eta.is_some() || self.k.is_some(),
            self.color.is_some(),
        ];
        match sources.iter().filter(|s| **s).count() {
            0 => {
                return Err(self.invalid(
                    "metal",
                    "is required: give metal = \"gold\" | \"silver\" | \"copper\" | \"aluminium\", or eta and k, or an F0 color",
                ));
            }
            1 => {}
            _ => {
                let field = if self.metal.is_some() && sources[1] {
                    if self.eta.is_some() { "eta" } else { "k" }
                } else {
                    "color"
                };
                return Err(self.invalid(
                    field,
                    "conflicts with another Fresnel source: use only one of metal, eta + k, color",
                ));
            }
        }
        let fresnel = if let Some(name) = &self.metal {
            let key = match name.to_ascii_lowercase().as_str() {
                "aluminum" => "aluminium".to_string(),
                n => n.to_string(),
            };
            let Some((_, eta, k)) = METALS.iter().find(|m| m.0 == key) else {
                return Err(self.invalid(
                    "metal",
                    format!(
                        "names unknown metal \"{name}\" (known: gold, silver, copper, aluminium)"
                    ),
                ));
            };
            ConductorFresnel::Complex {
                eta: Vec3::from(*eta),
                k: Vec3::from(*k),
            }
        } else if sources[1] {
            let Some(eta) = self.eta else {
                return Err(self.invalid("eta", "is required together with \"k\""));
            };
            let Some(k) = self.k else {
                return Err(self.invalid("k", "is required together with \"eta\""));
            };
            if !eta.iter().all(|x| x.is_finite() && *x > 0.0) {
                return Err(self.invalid("eta", format!("must have components > 0, got {eta:?}")));
            }
            if !k.iter().all(|x| x.is_finite() && *x >= 0.0) {
                return Err(self.invalid("k", format!("must have components >= 0, got {k:?}")));
            }
            ConductorFresnel::Complex {
                eta: Vec3::from(eta),
                k: Vec3::from(k),
            }
        } else {
            ConductorFresnel::Schlick {
                f0: self.unit_color("color", self.color, [1.0; 3])?,
            }
        };
        Ok(Material::Conductor(Conductor::new(
            fresnel, alpha_u, alpha_v,
        )))
    }
}
