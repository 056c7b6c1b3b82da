//! Sampling building blocks shared by cameras, lights and materials:
//! warps from the unit square, an orthonormal frame, and tabulated 1D/2D
//! distributions for importance sampling environment maps.

use glam::{Vec2, Vec3};
use std::f32::consts::{FRAC_PI_2, FRAC_PI_4, PI};

/// Orthonormal basis whose `z` is a given unit vector (Duff et al. 2017).
#[derive(Clone, Copy, Debug)]
pub struct Frame {
    pub x: Vec3,
    pub y: Vec3,
    pub z: Vec3,
}

impl Frame {
    pub fn from_z(z: Vec3) -> Self {
        let sign = 1.0f32.copysign(z.z);
        let a = -1.0 / (sign + z.z);
        let b = z.x * z.y * a;
        let x = Vec3::new(1.0 + sign * z.x * z.x * a, sign * b, -sign * z.x);
        let y = Vec3::new(b, sign + z.y * z.y * a, -z.y);
        Frame { x, y, z }
    }

    pub fn to_local(&self, v: Vec3) -> Vec3 {
        Vec3::new(v.dot(self.x), v.dot(self.y), v.dot(self.z))
    }

    pub fn to_world(&self, v: Vec3) -> Vec3 {
        self.x * v.x + self.y * v.y + self.z * v.z
    }
}

/// Shirley-Chiu concentric map of the square onto the unit disk.
pub fn concentric_disk(u: Vec2) -> Vec2 {
    let o = 2.0 * u - Vec2::ONE;
    if o.x == 0.0 && o.y == 0.0 {
        return Vec2::ZERO;
    }
    let (r, theta) = if o.x.abs() > o.y.abs() {
        (o.x, FRAC_PI_4 * (o.y / o.x))
    } else {
        (o.y, FRAC_PI_2 - FRAC_PI_4 * (o.x / o.y))
    };
    r * Vec2::new(theta.cos(), theta.sin())
}

/// Cosine-weighted direction about +z; pdf = cos(theta) / pi.
pub fn cosine_hemisphere(u: Vec2) -> Vec3 {
    let d = concentric_disk(u);
    let z = (1.0 - d.length_squared()).max(0.0).sqrt();
    Vec3::new(d.x, d.y, z)
}

pub fn cosine_hemisphere_pdf(cos_theta: f32) -> f32 {
    cos_theta.max(0.0) / PI
}

/// Uniform direction on the unit sphere; pdf = 1 / (4 pi).
pub fn uniform_sphere(u: Vec2) -> Vec3 {
    let z = 1.0 - 2.0 * u.x;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = 2.0 * PI * u.y;
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

pub const UNIFORM_SPHERE_PDF: f32 = 1.0 / (4.0 * PI);

/// Uniform direction in the cone of half-angle acos(cos_max) about +z;
/// pdf = 1 / (2 pi (1 - cos_max)).
pub fn uniform_cone(u: Vec2, cos_max: f32) -> Vec3 {
    let cos_t = 1.0 - u.x * (1.0 - cos_max);
    let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
    let phi = 2.0 * PI * u.y;
    Vec3::new(sin_t * phi.cos(), sin_t * phi.sin(), cos_t)
}

pub fn uniform_cone_pdf(cos_max: f32) -> f32 {
    1.0 / (2.0 * PI * (1.0 - cos_max))
}

/// Uniform point on a triangle as barycentrics (b1, b2) (Heitz 2019 low
/// distortion map).
pub fn uniform_triangle(u: Vec2) -> Vec2 {
    let (b0, b1);
    if u.x < u.y {
        b0 = u.x / 2.0;
        b1 = u.y - b0;
    } else {
        b1 = u.y / 2.0;
        b0 = u.x - b1;
    }
    Vec2::new(b0, b1)
}

/// Veach's power heuristic with beta = 2.
pub fn power_heuristic(pdf_a: f32, pdf_b: f32) -> f32 {
    let (a, b) = (pdf_a * pdf_a, pdf_b * pdf_b);
    if a == 0.0 || b.is_infinite() {
        0.0
    } else {
        a / (a + b)
    }
}

/// A piecewise-constant distribution over [0, 1).
#[derive(Clone, Debug)]
pub struct Distribution1D {
    func: Vec<f32>,
    cdf: Vec<f32>,
    integral: f32,
}

impl Distribution1D {
    /// `func` must be non-negative; an all-zero function samples uniformly.
    pub fn new(func: &[f32]) -> Self {
        let n = func.len().max(1);
        let func: Vec<f32> = if func.is_empty() {
            vec![1.0]
        } else {
            func.iter().map(|f| f.max(0.0)).collect()
        };
        let mut cdf = Vec::with_capacity(n + 1);
        cdf.push(0.0f32);
        let mut acc = 0.0f64;
        for f in &func {
            acc += *f as f64 / n as f64;
            cdf.push(acc as f32);
        }
        let integral = acc as f32;
        if integral == 0.0 {
            for (i, c) in cdf.iter_mut().enumerate() {
                *c = i as f32 / n as f32;
            }
        } else {
            for c in &mut cdf {
                *c /= integral;
            }
        }
        *cdf.last_mut().unwrap() = 1.0;
        Distribution1D {
            func,
            cdf,
            integral,
        }
    }

    pub fn len(&self) -> usize {
        self.func.len()
    }

    pub fn is_empty(&self) -> bool {
        self.func.is_empty()
    }

    pub fn integral(&self) -> f32 {
        self.integral
    }

    /// Returns (x in [0,1), pdf(x), bucket index).
    #[inline]
    pub fn sample(&self, u: f32) -> (f32, f32, usize) {
        sample_buckets(&self.func, &self.cdf, self.integral, u)
    }

    /// Density of bucket `i` with respect to [0, 1).
    pub fn pdf_bucket(&self, i: usize) -> f32 {
        if self.integral == 0.0 {
            1.0
        } else {
            self.func[i] / self.integral
        }
    }

    /// Discrete probability of bucket `i`.
    pub fn discrete_pdf(&self, i: usize) -> f32 {
        self.pdf_bucket(i) / self.func.len() as f32
    }

    /// Samples a bucket index, returning (index, probability).
    pub fn sample_discrete(&self, u: f32) -> (usize, f32) {
        let (_, _, i) = self.sample(u);
        (i, self.discrete_pdf(i))
    }
}

/// Inverts the CDF of a piecewise-constant function: (x in [0,1), pdf(x),
/// bucket index). Shared by [`Distribution1D`] and the flat rows of
/// [`Distribution2D`], so both give bit-identical samples.
#[inline]
fn sample_buckets(func: &[f32], cdf: &[f32], integral: f32, u: f32) -> (f32, f32, usize) {
    let n = func.len();
    // Largest i with cdf[i] <= u.
    let i = cdf.partition_point(|&c| c <= u).clamp(1, n) - 1;
    let width = cdf[i + 1] - cdf[i];
    let du = if width > 0.0 {
        (u - cdf[i]) / width
    } else {
        0.0
    };
    let pdf = if integral == 0.0 {
        1.0
    } else {
        func[i] / integral
    };
    (((i as f32 + du) / n as f32).min(1.0 - f32::EPSILON), pdf, i)
}

/// A piecewise-constant distribution over [0, 1)^2, rows (v) of columns (u).
///
/// The rows' functions and CDFs live in two flat arrays rather than one
/// [`Distribution1D`] (three heap blocks) per row: a sky sample then costs
/// no pointer chase through a row header, which on a large scene is one
/// cache miss less per light sample.
#[derive(Clone, Debug)]
pub struct Distribution2D {
    nu: usize,
    nv: usize,
    /// Row `v`'s function at `func[v * nu..][..nu]`.
    func: Vec<f32>,
    /// Row `v`'s CDF at `cdf[v * (nu + 1)..][..nu + 1]`.
    cdf: Vec<f32>,
    /// Row `v`'s integral.
    row_integral: Vec<f32>,
    marginal: Distribution1D,
}

impl Distribution2D {
    /// `func[v * nu + u]`.
    pub fn new(func: &[f32], nu: usize, nv: usize) -> Self {
        assert!(
            nu > 0 && nv > 0 && func.len() >= nu * nv,
            "Distribution2D of {nu} x {nv}"
        );
        let mut d = Distribution2D {
            nu,
            nv,
            func: Vec::with_capacity(nu * nv),
            cdf: Vec::with_capacity((nu + 1) * nv),
            row_integral: Vec::with_capacity(nv),
            marginal: Distribution1D::new(&[]),
        };
        for v in 0..nv {
            let r = Distribution1D::new(&func[v * nu..(v + 1) * nu]);
            d.func.extend_from_slice(&r.func);
            d.cdf.extend_from_slice(&r.cdf);
            d.row_integral.push(r.integral);
        }
        d.marginal = Distribution1D::new(&d.row_integral);
        d
    }

    /// Returns (point in [0,1)^2, pdf).
    pub fn sample(&self, u: Vec2) -> (Vec2, f32) {
        let (v, pdf_v, iv) = self.marginal.sample(u.y);
        let nu = self.nu;
        let (x, pdf_u, _) = sample_buckets(
            &self.func[iv * nu..(iv + 1) * nu],
            &self.cdf[iv * (nu + 1)..(iv + 1) * (nu + 1)],
            self.row_integral[iv],
            u.x,
        );
        (Vec2::new(x, v), pdf_u * pdf_v)
    }

    pub fn pdf(&self, p: Vec2) -> f32 {
        let (nu, nv) = (self.nu, self.nv);
        let iv = ((p.y * nv as f32) as usize).min(nv - 1);
        let iu = ((p.x * nu as f32) as usize).min(nu - 1);
        if self.marginal.integral() == 0.0 {
            return 1.0;
        }
        self.func[iv * nu + iu] / self.marginal.integral()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_is_orthonormal() {
        for z in [
            Vec3::Z,
            -Vec3::Z,
            Vec3::new(0.3, -0.4, 0.866).normalize(),
            Vec3::X,
        ] {
            let f = Frame::from_z(z);
            assert!(f.x.dot(f.y).abs() < 1e-5 && f.x.dot(f.z).abs() < 1e-5);
            assert!((f.x.length() - 1.0).abs() < 1e-5 && (f.y.length() - 1.0).abs() < 1e-5);
            let v = Vec3::new(0.2, 0.5, -0.7);
            assert!((f.to_world(f.to_local(v)) - v).length() < 1e-5);
        }
    }

    /// The flat rows sample exactly as one `Distribution1D` per row did
    /// (marginal over the row integrals, then the chosen row), bit for bit,
    /// and `pdf` is the product of the two densities.
    #[test]
    fn distribution_2d_matches_nested_rows_bitwise() {
        let (nu, nv) = (7, 5);
        let func: Vec<f32> = (0..nu * nv)
            .map(|i| {
                if i / nu == 2 {
                    0.0
                } else {
                    ((i * 37) % 11) as f32
                }
            })
            .collect();
        let d = Distribution2D::new(&func, nu, nv);
        let rows: Vec<Distribution1D> = (0..nv)
            .map(|v| Distribution1D::new(&func[v * nu..(v + 1) * nu]))
            .collect();
        let marginal = Distribution1D::new(&rows.iter().map(|r| r.integral()).collect::<Vec<_>>());
        for k in 0..2000u32 {
            let u = Vec2::new(
                (k.wrapping_mul(2_654_435_761) >> 8) as f32 / 16_777_216.0,
                (k as f32 + 0.5) / 2000.0,
            );
            let (v, pdf_v, iv) = marginal.sample(u.y);
            let (x, pdf_u, _) = rows[iv].sample(u.x);
            let (p, pdf) = d.sample(u);
            assert_eq!(p.x.to_bits(), x.to_bits());
            assert_eq!(p.y.to_bits(), v.to_bits());
            assert_eq!(pdf.to_bits(), (pdf_u * pdf_v).to_bits());
            assert_ne!(iv, 2, "a zero row is never chosen");
            assert!(
                (d.pdf(p) - pdf).abs() <= 1e-5 * pdf,
                "{} vs {pdf}",
                d.pdf(p)
            );
        }
    }

    #[test]
    fn distribution_1d_pdf_matches_function() {
        let d = Distribution1D::new(&[1.0, 3.0, 0.0, 4.0]);
        assert!((d.integral() - 2.0).abs() < 1e-6);
        assert!((d.discrete_pdf(1) - 3.0 / 8.0).abs() < 1e-6);
        let (_, _, i) = d.sample(0.2);
        assert_eq!(i, 1);
        let (_, _, i) = d.sample(0.6);
        assert_eq!(i, 3);
        // Bucket 2 has zero weight and is never chosen.
        for k in 0..1000 {
            assert_ne!(d.sample(k as f32 / 1000.0).2, 2);
        }
    }
}
