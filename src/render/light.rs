//! Lights: the closed set sampled for next-event estimation.
//!
//! * `Sun`: a distant disc of angular diameter `angular_diameter` delivering
//!   `irradiance` W/m^2 at normal incidence (so its radiance is the
//!   irradiance over the disc's solid angle); sampled uniformly in its cone,
//!   which gives soft shadows. Zero diameter makes it a delta light.
//! * `Sky`: the environment (see [`super::sky`]), importance sampled.
//! * `Point`: intensity in W/sr.
//! * `Triangle`, `Sphere`, `Quad`: emissive surfaces (area lights) in world
//!   space, sampled by area (triangles, quads) or by the cone the sphere
//!   subtends.
//!
//! ```toml
//! [sun]
//! direction = [0.4, 0.8, 0.3]   # towards the sun
//! irradiance = 1000.0           # W/m^2
//! angular_diameter = 0.53       # degrees
//! color = [1.0, 0.95, 0.9]
//!
//! [[point_light]]
//! position = [1.0, 3.0, 2.0]
//! intensity = [50.0, 50.0, 50.0]  # W/sr
//! ```

use super::warp::{Frame, uniform_cone, uniform_cone_pdf, uniform_triangle};
use glam::{Vec2, Vec3};

/// A light sample as seen from a shading point.
#[derive(Clone, Copy, Debug)]
pub struct LightSample {
    /// Unit direction from the shading point toward the light.
    pub wi: Vec3,
    /// Distance to the sampled point (infinity for distant lights).
    pub distance: f32,
    /// Radiance (or, for delta lights, radiance times the delta) arriving.
    pub radiance: Vec3,
    /// Solid-angle density of the sample (1 for delta lights).
    pub pdf: f32,
    pub delta: bool,
}

#[derive(Clone, Copy, Debug)]
pub enum Light {
    Sun {
        to_sun: Vec3,
        frame: Frame,
        cos_max: f32,
        radiance: Vec3,
    },
    Sky,
    Point {
        position: Vec3,
        intensity: Vec3,
    },
    Triangle {
        p0: Vec3,
        e1: Vec3,
        e2: Vec3,
        normal: Vec3,
        area: f32,
        radiance: Vec3,
        two_sided: bool,
    },
    Sphere {
        center: Vec3,
        radius: f32,
        radiance: Vec3,
    },
    Quad {
        origin: Vec3,
        edge_u: Vec3,
        edge_v: Vec3,
        normal: Vec3,
        area: f32,
        radiance: Vec3,
        two_sided: bool,
    },
}

impl Light {
    /// A sun of `irradiance` (colour-scaled) and angular diameter in degrees.
    pub fn sun(to_sun: Vec3, irradiance: Vec3, angular_diameter_deg: f32) -> Light {
        let to_sun = to_sun.normalize();
        let half = (angular_diameter_deg * 0.5).to_radians();
        let cos_max = half.cos();
        let radiance = if half > 0.0 {
            irradiance / (2.0 * std::f32::consts::PI * (1.0 - cos_max))
        } else {
            irradiance
        };
        Light::Sun {
            to_sun,
            frame: Frame::from_z(to_sun),
            cos_max,
            radiance,
        }
    }

    pub fn triangle(p: [Vec3; 3], radiance: Vec3, two_sided: bool) -> Light {
        let e1 = p[1] - p[0];
        let e2 = p[2] - p[0];
        let c = e1.cross(e2);
        Light::Triangle {
            p0: p[0],
            e1,
            e2,
            normal: c.normalize_or_zero(),
            area: 0.5 * c.length(),
            radiance,
            two_sided,
        }
    }

    pub fn is_delta(&self) -> bool {
        match self {
            Light::Point { .. } => true,
            Light::Sun { cos_max, .. } => *cos_max >= 1.0,
            _ => false,
        }
    }

    /// Radiance leaving an area light's surface toward `-w` seen along the
    /// unit direction `w`, given the surface normal at the point.
    fn area_le(radiance: Vec3, normal: Vec3, two_sided: bool, w: Vec3) -> Vec3 {
        let c = normal.dot(-w);
        if c > 0.0 || (two_sided && c < 0.0) {
            radiance
        } else {
            Vec3::ZERO
        }
    }

    /// Samples a direction toward the light from `p` (not for `Sky`, whose
    /// sampling lives with the sky model).
    pub fn sample(&self, p: Vec3, u: Vec2) -> Option<LightSample> {
        match *self {
            Light::Sun {
                to_sun,
                frame,
                cos_max,
                radiance,
            } => {
                if cos_max >= 1.0 {
                    return Some(LightSample {
                        wi: to_sun,
                        distance: f32::INFINITY,
                        radiance,
                        pdf: 1.0,
                        delta: true,
                    });
                }
                let wi = frame.to_world(uniform_cone(u, cos_max));
                Some(LightSample {
                    wi,
                    distance: f32::INFINITY,
                    radiance,
                    pdf: uniform_cone_pdf(cos_max),
                    delta: false,
                })
            }
            Light::Sky => None,
            Light::Point {
                position,
                intensity,
            } => {
                let d = position - p;
                let d2 = d.length_squared();
                if d2 == 0.0 {
                    return None;
                }
                let dist = d2.sqrt();
                Some(LightSample {
                    wi: d / dist,
                    distance: dist,
                    radiance: intensity / d2,
                    pdf: 1.0,
                    delta: true,
                })
            }
            Light::Triangle {
                p0,
                e1,
                e2,
                normal,
                area,
                radiance,
                two_sided,
            } => {
                let b = uniform_triangle(u);
                let y = p0 + e1 * b.x + e2 * b.y;
                Self::area_sample(p, y, normal, area, radiance, two_sided)
            }
            Light::Quad {
                origin,
                edge_u,
                edge_v,
                normal,
                area,
                radiance,
                two_sided,
            } => {
                let y = origin + edge_u * u.x + edge_v * u.y;
                Self::area_sample(p, y, normal, area, radiance, two_sided)
            }
            Light::Sphere {
                center,
                radius,
                radiance,
            } => {
                let d = center - p;
                let d2 = d.length_squared();
                if d2 <= radius * radius {
                    return None; // inside the emitter: it lights nothing we can see past
                }
                let dist = d2.sqrt();
                let sin2 = radius * radius / d2;
                let cos_max = (1.0 - sin2).max(0.0).sqrt();
                let frame = Frame::from_z(d / dist);
                let wi = frame.to_world(uniform_cone(u, cos_max));
                // Distance to the sphere along wi (near root).
                let b = wi.dot(d);
                let disc = (b * b - (d2 - radius * radius)).max(0.0);
                let t = b - disc.sqrt();
                Some(LightSample {
                    wi,
                    distance: t,
                    radiance,
                    pdf: uniform_cone_pdf(cos_max),
                    delta: false,
                })
            }
        }
    }

    fn area_sample(
        p: Vec3,
        y: Vec3,
        normal: Vec3,
        area: f32,
        radiance: Vec3,
        two_sided: bool,
    ) -> Option<LightSample> {
        let d = y - p;
        let d2 = d.length_squared();
        if d2 == 0.0 || area == 0.0 {
            return None;
        }
        let dist = d2.sqrt();
        let wi = d / dist;
        let cos_l = normal.dot(-wi).abs();
        if cos_l == 0.0 {
            return None;
        }
        let le = Self::area_le(radiance, normal, two_sided, wi);
        if le == Vec3::ZERO {
            return None;
        }
        Some(LightSample {
            wi,
            distance: dist,
            radiance: le,
            pdf: d2 / (cos_l * area),
            delta: false,
        })
    }

    /// Solid-angle density with which [`Light::sample`] picks direction `wi`
    /// from `p`, given that the ray along `wi` hits the light at distance
    /// `distance` (area lights) or escapes (the sun).
    pub fn pdf(&self, p: Vec3, wi: Vec3, distance: f32) -> f32 {
        match *self {
            Light::Sun {
                to_sun, cos_max, ..
            } => {
                if cos_max < 1.0 && wi.dot(to_sun) >= cos_max {
                    uniform_cone_pdf(cos_max)
                } else {
                    0.0
                }
            }
            Light::Sky | Light::Point { .. } => 0.0,
            Light::Triangle { normal, area, .. } | Light::Quad { normal, area, .. } => {
                let cos_l = normal.dot(-wi).abs();
                if cos_l == 0.0 || area == 0.0 {
                    0.0
                } else {
                    distance * distance / (cos_l * area)
                }
            }
            Light::Sphere { center, radius, .. } => {
                let d2 = (center - p).length_squared();
                if d2 <= radius * radius {
                    return 0.0;
                }
                let cos_max = (1.0 - radius * radius / d2).max(0.0).sqrt();
                uniform_cone_pdf(cos_max)
            }
        }
    }

    /// Radiance the sun adds along an escaping direction `w`.
    pub fn sun_radiance(&self, w: Vec3) -> Vec3 {
        match *self {
            Light::Sun {
                to_sun,
                cos_max,
                radiance,
                ..
            } if cos_max < 1.0 && w.dot(to_sun) >= cos_max => radiance,
            _ => Vec3::ZERO,
        }
    }

    /// Rough emitted power (luminance-weighted), for choosing lights in
    /// proportion to what they contribute. `scene_radius` bounds the scene.
    pub fn power(&self, scene_radius: f32, sky_average: Vec3) -> f32 {
        let lum = |c: Vec3| c.dot(Vec3::new(0.2126, 0.7152, 0.0722));
        let pi = std::f32::consts::PI;
        let disc = pi * scene_radius * scene_radius;
        match *self {
            Light::Sun {
                cos_max, radiance, ..
            } => {
                let e = if cos_max < 1.0 {
                    lum(radiance) * 2.0 * pi * (1.0 - cos_max)
                } else {
                    lum(radiance)
                };
                e * disc
            }
            Light::Sky => lum(sky_average) * pi * disc,
            Light::Point { intensity, .. } => 4.0 * pi * lum(intensity),
            Light::Triangle {
                area,
                radiance,
                two_sided,
                ..
            }
            | Light::Quad {
                area,
                radiance,
                two_sided,
                ..
            } => lum(radiance) * pi * area * if two_sided { 2.0 } else { 1.0 },
            Light::Sphere {
                radius, radiance, ..
            } => lum(radiance) * pi * 4.0 * pi * radius * radius,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sun_delivers_its_irradiance() {
        // Integrate radiance * cos over the cone by sampling: E = mean(L cos / pdf).
        let sun = Light::sun(Vec3::Y, Vec3::splat(1000.0), 0.53);
        let n = 4096;
        let mut e = 0.0;
        for i in 0..n {
            let u = Vec2::new((i as f32 + 0.5) / n as f32, ((i * 7) % n) as f32 / n as f32);
            let s = sun.sample(Vec3::ZERO, u).unwrap();
            e += s.radiance.x * s.wi.y / s.pdf;
            assert!((sun.pdf(Vec3::ZERO, s.wi, f32::INFINITY) - s.pdf).abs() / s.pdf < 1e-4);
        }
        assert!((e / n as f32 - 1000.0).abs() < 0.5, "{}", e / n as f32);
    }

    #[test]
    fn quad_light_irradiance_matches_the_form_factor() {
        // A unit-radiance 2x2 quad 1 m above a point, facing down: E = 4 * atan-based
        // closed form for a square centred above the point, E = 4 * (x / sqrt(1+x^2)) atan(x / sqrt(1+x^2)) with x = 1.
        let q = Light::Quad {
            origin: Vec3::new(-1.0, 1.0, -1.0),
            edge_u: Vec3::new(2.0, 0.0, 0.0),
            edge_v: Vec3::new(0.0, 0.0, 2.0),
            normal: Vec3::NEG_Y,
            area: 4.0,
            radiance: Vec3::ONE,
            two_sided: false,
        };
        let n = 256;
        let mut e = 0.0f64;
        for i in 0..n {
            for j in 0..n {
                let u = Vec2::new((i as f32 + 0.5) / n as f32, (j as f32 + 0.5) / n as f32);
                let s = q.sample(Vec3::ZERO, u).unwrap();
                e += (s.radiance.x * s.wi.y / s.pdf) as f64;
            }
        }
        let e = e / (n * n) as f64;
        let x = 1.0f64 / 2f64.sqrt();
        let expected = 4.0 * x * (x).atan(); // unit square quadrant form factor * pi
        assert!((e - expected).abs() < 2e-3, "{e} vs {expected}");
    }
}
