//! Microfacet and Fresnel building blocks for the materials.
//!
//! * Trowbridge-Reitz (GGX) distribution `D(m)`, anisotropic with
//!   roughnesses `alpha_x`, `alpha_y` along the local x and y axes:
//!   `D(m) = 1 / (pi ax ay (mx^2/ax^2 + my^2/ay^2 + mz^2)^2)`, normalised so
//!   that `integral D(m) cos(theta_m) dm = 1`.
//! * Smith masking `Lambda(w) = (sqrt(1 + (ax^2 wx^2 + ay^2 wy^2)/wz^2) - 1)/2`,
//!   `G1 = 1/(1+Lambda)`, height-correlated `G2 = 1/(1+Lambda(wo)+Lambda(wi))`.
//! * Visible-normal sampling after Heitz, "Sampling the GGX Distribution of
//!   Visible Normals", JCGT 7(4), 2018: the sampled normal has density
//!   `D_wo(m) = G1(wo) max(0, wo.m) D(m) / wo.z`.
//! * Fresnel: exact unpolarised dielectric and conductor (complex IOR)
//!   reflectance, and Schlick's approximation from an F0 colour.
//!
//! All directions are in the local shading frame (z = normal) and unit length.

use glam::{Vec2, Vec3};
use std::f32::consts::PI;

/// GGX / Trowbridge-Reitz distribution with per-axis roughness.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ggx {
    pub alpha_x: f32,
    pub alpha_y: f32,
}

impl Ggx {
    pub fn new(alpha_x: f32, alpha_y: f32) -> Self {
        Ggx { alpha_x, alpha_y }
    }

    /// Normal distribution D(m) for a unit m with m.z > 0 (zero otherwise).
    pub fn d(&self, m: Vec3) -> f32 {
        if m.z <= 0.0 {
            return 0.0;
        }
        let (ax, ay) = (self.alpha_x, self.alpha_y);
        let t = (m.x / ax) * (m.x / ax) + (m.y / ay) * (m.y / ay) + m.z * m.z;
        1.0 / (PI * ax * ay * t * t)
    }

    /// Smith's auxiliary function Lambda(w).
    pub fn lambda(&self, w: Vec3) -> f32 {
        let z2 = w.z * w.z;
        if z2 == 0.0 {
            return f32::INFINITY;
        }
        let a2 = self.alpha_x * self.alpha_x * w.x * w.x + self.alpha_y * self.alpha_y * w.y * w.y;
        0.5 * ((1.0 + a2 / z2).sqrt() - 1.0)
    }

    /// Smith masking G1(w).
    pub fn g1(&self, w: Vec3) -> f32 {
        1.0 / (1.0 + self.lambda(w))
    }

    /// Height-correlated masking-shadowing G2(wo, wi).
    pub fn g2(&self, wo: Vec3, wi: Vec3) -> f32 {
        1.0 / (1.0 + self.lambda(wo) + self.lambda(wi))
    }

    /// Density of visible normals from `wo` (wo.z > 0).
    pub fn d_visible(&self, wo: Vec3, m: Vec3) -> f32 {
        if wo.z <= 0.0 {
            return 0.0;
        }
        self.g1(wo) * wo.dot(m).max(0.0) * self.d(m) / wo.z
    }

    /// Heitz 2018 visible-normal sample for `wo` with wo.z > 0.
    pub fn sample_visible(&self, wo: Vec3, u: Vec2) -> Vec3 {
        // Stretch the view direction to the hemisphere configuration.
        let vh = Vec3::new(self.alpha_x * wo.x, self.alpha_y * wo.y, wo.z).normalize();
        // Orthonormal basis around vh (T1 is undefined at normal incidence).
        let lensq = vh.x * vh.x + vh.y * vh.y;
        let t1 = if lensq > 0.0 {
            Vec3::new(-vh.y, vh.x, 0.0) / lensq.sqrt()
        } else {
            Vec3::X
        };
        let t2 = vh.cross(t1);
        // Uniform point on the disk, warped to the projected visible half.
        let r = u.x.sqrt();
        let phi = 2.0 * PI * u.y;
        let p1 = r * phi.cos();
        let mut p2 = r * phi.sin();
        let s = 0.5 * (1.0 + vh.z);
        p2 = (1.0 - s) * (1.0 - p1 * p1).max(0.0).sqrt() + s * p2;
        let nh = p1 * t1 + p2 * t2 + (1.0 - p1 * p1 - p2 * p2).max(0.0).sqrt() * vh;
        // Unstretch back to the ellipsoid configuration.
        Vec3::new(self.alpha_x * nh.x, self.alpha_y * nh.y, nh.z.max(1e-6)).normalize()
    }
}

/// Exact unpolarised Fresnel reflectance of a dielectric interface.
/// `cos_i` is the cosine with the normal on the incident side's convention:
/// positive = arriving from outside (the side the normal points to);
/// `eta` = n_inside / n_outside.
pub fn fresnel_dielectric(cos_i: f32, eta: f32) -> f32 {
    let (mut cos_i, mut eta) = (cos_i.clamp(-1.0, 1.0), eta);
    if cos_i < 0.0 {
        eta = 1.0 / eta;
        cos_i = -cos_i;
    }
    let sin2_t = (1.0 - cos_i * cos_i) / (eta * eta);
    if sin2_t >= 1.0 {
        return 1.0; // total internal reflection
    }
    let cos_t = (1.0 - sin2_t).max(0.0).sqrt();
    let r_parl = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    let r_perp = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    0.5 * (r_parl * r_parl + r_perp * r_perp)
}

/// Minimal complex arithmetic for the conductor Fresnel term.
#[derive(Clone, Copy, Debug)]
struct Complex {
    re: f32,
    im: f32,
}

impl Complex {
    fn new(re: f32, im: f32) -> Self {
        Complex { re, im }
    }
    fn add(self, o: Complex) -> Complex {
        Complex::new(self.re + o.re, self.im + o.im)
    }
    fn sub(self, o: Complex) -> Complex {
        Complex::new(self.re - o.re, self.im - o.im)
    }
    fn mul(self, o: Complex) -> Complex {
        Complex::new(
            self.re * o.re - self.im * o.im,
            self.re * o.im + self.im * o.re,
        )
    }
    fn scale(self, s: f32) -> Complex {
        Complex::new(self.re * s, self.im * s)
    }
    fn div(self, o: Complex) -> Complex {
        let d = o.re * o.re + o.im * o.im;
        Complex::new(
            (self.re * o.re + self.im * o.im) / d,
            (self.im * o.re - self.re * o.im) / d,
        )
    }
    fn norm(self) -> f32 {
        self.re * self.re + self.im * self.im
    }
    fn sqrt(self) -> Complex {
        let n = self.norm().sqrt();
        if n == 0.0 {
            return Complex::new(0.0, 0.0);
        }
        let t1 = (0.5 * (n + self.re.abs())).sqrt();
        let t2 = 0.5 * self.im / t1;
        if self.re >= 0.0 {
            Complex::new(t1, t2)
        } else {
            Complex::new(t2.abs(), t1.copysign(self.im))
        }
    }
}

/// Unpolarised Fresnel reflectance of a conductor with complex IOR
/// `eta + i k` (relative to the outside medium), for `cos_i` in [0, 1].
pub fn fresnel_conductor_scalar(cos_i: f32, eta: f32, k: f32) -> f32 {
    let cos_i = cos_i.clamp(0.0, 1.0);
    let e = Complex::new(eta, k);
    let sin2_i = 1.0 - cos_i * cos_i;
    let sin2_t = Complex::new(sin2_i, 0.0).div(e.mul(e));
    let cos_t = Complex::new(1.0, 0.0).sub(sin2_t).sqrt();
    let ci = Complex::new(cos_i, 0.0);
    let r_parl = e.scale(cos_i).sub(cos_t).div(e.scale(cos_i).add(cos_t));
    let r_perp = ci.sub(e.mul(cos_t)).div(ci.add(e.mul(cos_t)));
    (0.5 * (r_parl.norm() + r_perp.norm())).clamp(0.0, 1.0)
}

/// Per-channel conductor Fresnel reflectance.
pub fn fresnel_conductor(cos_i: f32, eta: Vec3, k: Vec3) -> Vec3 {
    Vec3::new(
        fresnel_conductor_scalar(cos_i, eta.x, k.x),
        fresnel_conductor_scalar(cos_i, eta.y, k.y),
        fresnel_conductor_scalar(cos_i, eta.z, k.z),
    )
}

/// Schlick's approximation from the normal-incidence reflectance `f0`.
pub fn fresnel_schlick(cos_i: f32, f0: Vec3) -> Vec3 {
    let m = (1.0 - cos_i.clamp(0.0, 1.0)).powi(5);
    f0 + (Vec3::ONE - f0) * m
}

/// Mirror of `wo` about the local normal (+z).
pub fn reflect_z(wo: Vec3) -> Vec3 {
    Vec3::new(-wo.x, -wo.y, wo.z)
}

/// Mirror of `wo` about the unit vector `m`.
pub fn reflect(wo: Vec3, m: Vec3) -> Vec3 {
    2.0 * wo.dot(m) * m - wo
}

/// Refraction of `wo` through the local z = 0 interface whose inside has
/// relative IOR `ior` (inside / outside). `wo.z > 0` arrives from outside.
/// Returns `None` on total internal reflection.
pub fn refract_z(wo: Vec3, ior: f32) -> Option<Vec3> {
    let (eta, cos_i, n) = if wo.z >= 0.0 {
        (ior, wo.z, Vec3::Z)
    } else {
        (1.0 / ior, -wo.z, -Vec3::Z)
    };
    let sin2_t = (1.0 - cos_i * cos_i).max(0.0) / (eta * eta);
    if sin2_t >= 1.0 {
        return None;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    Some((-wo / eta + (cos_i / eta - cos_t) * n).normalize())
}
