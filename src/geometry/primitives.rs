//! Analytic primitives: spheres, axis-aligned boxes and parallelograms
//! (quads; a ground plane is a large quad).
//!
//! The intersection routines are the classic ones: the geometric ray-sphere
//! test with its early-outs, the slab test for boxes, and ray-plane followed
//! by an inside test for the parallelogram. Every routine honours
//! `[ray.tmin, ray.tmax]` and returns `None` on a miss.
//!
//! ```toml
//! [[sphere]]
//! center = [0.0, 1.0, 0.0]
//! radius = 1.0
//! material = "glass"
//! ```

use glam::{Vec2, Vec3, Vec3A};
use obvhs::{aabb::Aabb, ray::Ray};

/// A closed set of analytic shapes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Analytic {
    Sphere {
        center: Vec3,
        radius: f32,
    },
    /// Axis-aligned box.
    Box {
        min: Vec3,
        max: Vec3,
    },
    /// The parallelogram `origin + s*edge_u + t*edge_v`, s, t in [0, 1];
    /// its normal is `edge_u x edge_v`, normalised.
    Quad {
        origin: Vec3,
        edge_u: Vec3,
        edge_v: Vec3,
    },
}

impl Analytic {
    pub fn aabb(&self) -> Aabb {
        match *self {
            Analytic::Sphere { center, radius } => Aabb::new(
                Vec3A::from(center - Vec3::splat(radius)),
                Vec3A::from(center + Vec3::splat(radius)),
            ),
            Analytic::Box { min, max } => Aabb::new(min.into(), max.into()),
            Analytic::Quad {
                origin,
                edge_u,
                edge_v,
            } => {
                let pts = [
                    origin,
                    origin + edge_u,
                    origin + edge_v,
                    origin + edge_u + edge_v,
                ];
                let lo = pts.iter().fold(Vec3::INFINITY, |a, &p| a.min(p));
                let hi = pts.iter().fold(Vec3::NEG_INFINITY, |a, &p| a.max(p));
                Aabb::new(lo.into(), hi.into())
            }
        }
    }

    /// Closest intersection in `[ray.tmin, ray.tmax]`: `(t, uv)` where `uv`
    /// is the surface parametrisation (sphere: (phi/2pi, theta/pi); box:
    /// the face coordinates; quad: (s, t)).
    pub fn intersect(&self, ray: &Ray) -> Option<(f32, Vec2)> {
        match *self {
            Analytic::Sphere { center, radius } => intersect_sphere(ray, center, radius).map(|t| {
                (
                    t,
                    sphere_uv((Vec3::from(ray.origin + ray.direction * t) - center) / radius),
                )
            }),
            Analytic::Box { min, max } => intersect_box(ray, min, max).map(|t| {
                let p = Vec3::from(ray.origin + ray.direction * t);
                let rel = (p - min) / (max - min).max(Vec3::splat(f32::MIN_POSITIVE));
                let n = box_normal(p, min, max);
                let uv = if n.x != 0.0 {
                    Vec2::new(rel.z, rel.y)
                } else if n.y != 0.0 {
                    Vec2::new(rel.x, rel.z)
                } else {
                    Vec2::new(rel.x, rel.y)
                };
                (t, uv)
            }),
            Analytic::Quad {
                origin,
                edge_u,
                edge_v,
            } => intersect_quad(ray, origin, edge_u, edge_v),
        }
    }

    /// Outward geometric normal at the surface point `p`.
    pub fn normal(&self, p: Vec3) -> Vec3 {
        match *self {
            Analytic::Sphere { center, .. } => (p - center).normalize_or_zero(),
            Analytic::Box { min, max } => box_normal(p, min, max),
            Analytic::Quad { edge_u, edge_v, .. } => edge_u.cross(edge_v).normalize_or_zero(),
        }
    }

    pub fn area(&self) -> f32 {
        match *self {
            Analytic::Sphere { radius, .. } => 4.0 * std::f32::consts::PI * radius * radius,
            Analytic::Box { min, max } => {
                let d = max - min;
                2.0 * (d.x * d.y + d.y * d.z + d.z * d.x)
            }
            Analytic::Quad { edge_u, edge_v, .. } => edge_u.cross(edge_v).length(),
        }
    }

    /// Checks the shape is finite and not degenerate.
    pub fn validate(&self) -> Result<(), &'static str> {
        let finite = |v: Vec3| v.is_finite();
        match *self {
            Analytic::Sphere { center, radius } => {
                if !finite(center) || !radius.is_finite() {
                    return Err("sphere has a non-finite center or radius");
                }
                if radius <= 0.0 {
                    return Err("sphere radius must be > 0");
                }
            }
            Analytic::Box { min, max } => {
                if !finite(min) || !finite(max) {
                    return Err("box has non-finite corners");
                }
                if !(min.cmplt(max).all()) {
                    return Err("box min must be below max on every axis");
                }
            }
            Analytic::Quad {
                origin,
                edge_u,
                edge_v,
            } => {
                if !finite(origin) || !finite(edge_u) || !finite(edge_v) {
                    return Err("quad has non-finite corners");
                }
                if edge_u.cross(edge_v).length_squared() == 0.0 {
                    return Err("quad has zero area");
                }
            }
        }
        Ok(())
    }
}

fn sphere_uv(n: Vec3) -> Vec2 {
    let phi = n.z.atan2(n.x);
    let phi = if phi < 0.0 {
        phi + 2.0 * std::f32::consts::PI
    } else {
        phi
    };
    Vec2::new(
        phi / (2.0 * std::f32::consts::PI),
        n.y.clamp(-1.0, 1.0).acos() / std::f32::consts::PI,
    )
}

/// The geometric ray-sphere test (Haines, "Essential Ray Tracing
/// Algorithms"): with `L = center - origin`, an origin outside the sphere
/// whose ray points away (`L.d < 0`) misses at once; otherwise the half
/// chord `thc` gives both roots. The direction need not be unit length.
pub fn intersect_sphere(ray: &Ray, center: Vec3, radius: f32) -> Option<f32> {
    let d = Vec3::from(ray.direction);
    let dd = d.length_squared();
    if dd == 0.0 {
        return None;
    }
    let l = center - Vec3::from(ray.origin);
    let r2 = radius * radius;
    let l2 = l.length_squared();
    let outside = l2 > r2;
    // Distance along the ray (in units of |d|^2 t) to the closest approach.
    let tca = l.dot(d) / dd;
    if outside && tca < 0.0 {
        return None;
    }
    // Squared distance from the centre to the closest approach, computed from
    // the perpendicular component for accuracy (avoids l2 - tca^2 dd).
    let perp = l - d * tca;
    let m2 = perp.length_squared();
    if m2 > r2 {
        return None;
    }
    let thc = ((r2 - m2) / dd).sqrt();
    let (t0, t1) = (tca - thc, tca + thc);
    if t0 >= ray.tmin && t0 <= ray.tmax {
        Some(t0)
    } else if t1 >= ray.tmin && t1 <= ray.tmax {
        Some(t1)
    } else {
        None
    }
}

/// Kay-Kajiya slab test; returns the entry distance, or the exit distance
/// for an origin inside the box.
pub fn intersect_box(ray: &Ray, min: Vec3, max: Vec3) -> Option<f32> {
    let o = Vec3::from(ray.origin);
    let inv = Vec3::from(ray.inv_direction);
    let t0 = (min - o) * inv;
    let t1 = (max - o) * inv;
    // NaN (0 * inf on a slab boundary) is discarded by min/max ordering.
    let tnear = t0.min(t1).max_element();
    let tfar = t0.max(t1).min_element();
    if tnear > tfar || tfar < ray.tmin {
        return None;
    }
    if tnear >= ray.tmin {
        (tnear <= ray.tmax).then_some(tnear)
    } else {
        (tfar <= ray.tmax).then_some(tfar)
    }
}

fn box_normal(p: Vec3, min: Vec3, max: Vec3) -> Vec3 {
    let c = 0.5 * (min + max);
    let h = 0.5 * (max - min);
    let q = (p - c) / h.max(Vec3::splat(f32::MIN_POSITIVE));
    let a = q.abs();
    if a.x >= a.y && a.x >= a.z {
        Vec3::new(q.x.signum(), 0.0, 0.0)
    } else if a.y >= a.z {
        Vec3::new(0.0, q.y.signum(), 0.0)
    } else {
        Vec3::new(0.0, 0.0, q.z.signum())
    }
}

/// Ray-plane intersection, then the parallelogram's (s, t) coordinates.
pub fn intersect_quad(ray: &Ray, origin: Vec3, edge_u: Vec3, edge_v: Vec3) -> Option<(f32, Vec2)> {
    let n = edge_u.cross(edge_v);
    let d = Vec3::from(ray.direction);
    let denom = n.dot(d);
    if denom == 0.0 {
        return None; // parallel to the plane
    }
    let t = n.dot(origin - Vec3::from(ray.origin)) / denom;
    if !(t >= ray.tmin && t <= ray.tmax) {
        return None;
    }
    let p = Vec3::from(ray.origin) + d * t - origin;
    // Solve p = s*edge_u + t*edge_v by projecting onto the dual basis.
    let w = n / n.length_squared();
    let s = w.dot(p.cross(edge_v));
    let r = w.dot(edge_u.cross(p));
    if (0.0..=1.0).contains(&s) && (0.0..=1.0).contains(&r) {
        Some((t, Vec2::new(s, r)))
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray(o: [f32; 3], d: [f32; 3]) -> Ray {
        Ray::new(
            Vec3A::from_array(o),
            Vec3A::from_array(d),
            0.0,
            f32::INFINITY,
        )
    }

    #[test]
    fn sphere_hand_computed() {
        // Unit sphere at (0,0,-5), ray from the origin down -z: t = 4.
        let s = Analytic::Sphere {
            center: Vec3::new(0.0, 0.0, -5.0),
            radius: 1.0,
        };
        let (t, _) = s
            .intersect(&ray([0.0, 0.0, 0.0], [0.0, 0.0, -1.0]))
            .unwrap();
        assert!((t - 4.0).abs() < 1e-6);
        // Non-unit direction: t is in units of the direction (|d| = 2).
        let (t, _) = s
            .intersect(&ray([0.0, 0.0, 0.0], [0.0, 0.0, -2.0]))
            .unwrap();
        assert!((t - 2.0).abs() < 1e-6);
        // Offset ray x = 0.6: thc = 0.8, t = 5 - 0.8.
        let (t, _) = s
            .intersect(&ray([0.6, 0.0, 0.0], [0.0, 0.0, -1.0]))
            .unwrap();
        assert!((t - 4.2).abs() < 1e-5);
        // Pointing away from outside: early-out miss.
        assert!(
            s.intersect(&ray([0.0, 0.0, 0.0], [0.0, 0.0, 1.0]))
                .is_none()
        );
        // Passing beside.
        assert!(
            s.intersect(&ray([1.01, 0.0, 0.0], [0.0, 0.0, -1.0]))
                .is_none()
        );
        // Grazing: tangent at x = 1 hits once at t = 5.
        let (t, _) = s
            .intersect(&ray([1.0, 0.0, 0.0], [0.0, 0.0, -1.0]))
            .unwrap();
        assert!((t - 5.0).abs() < 1e-3);
        // Origin inside: the exit point, t = 1 from the centre.
        let (t, _) = s
            .intersect(&ray([0.0, 0.0, -5.0], [1.0, 0.0, 0.0]))
            .unwrap();
        assert!((t - 1.0).abs() < 1e-6);
        let n = s.normal(Vec3::new(0.0, 0.0, -4.0));
        assert!((n - Vec3::Z).length() < 1e-6);
    }

    #[test]
    fn box_hand_computed() {
        let b = Analytic::Box {
            min: Vec3::new(-1.0, -1.0, -1.0),
            max: Vec3::new(1.0, 2.0, 1.0),
        };
        let (t, _) = b
            .intersect(&ray([-5.0, 0.0, 0.0], [1.0, 0.0, 0.0]))
            .unwrap();
        assert!((t - 4.0).abs() < 1e-6);
        assert_eq!(b.normal(Vec3::new(-1.0, 0.0, 0.0)), Vec3::NEG_X);
        // Diagonal ray entering through the top face y = 2 at t = 3.
        let (t, _) = b
            .intersect(&ray([0.0, 5.0, 0.0], [0.0, -1.0, 0.0]))
            .unwrap();
        assert!((t - 3.0).abs() < 1e-6);
        // Origin inside: exit distance.
        let (t, _) = b.intersect(&ray([0.0, 0.0, 0.0], [0.0, 0.0, 1.0])).unwrap();
        assert!((t - 1.0).abs() < 1e-6);
        // Miss, and a ray along a face plane outside the box.
        assert!(
            b.intersect(&ray([-5.0, 3.0, 0.0], [1.0, 0.0, 0.0]))
                .is_none()
        );
        // Grazing, parallel to the top face: just inside hits, just outside misses.
        assert!(
            b.intersect(&ray([-5.0, 1.999, 0.0], [1.0, 0.0, 0.0]))
                .is_some()
        );
        assert!(
            b.intersect(&ray([-5.0, 2.001, 0.0], [1.0, 0.0, 0.0]))
                .is_none()
        );
        // tmax respected.
        let mut r = ray([-5.0, 0.0, 0.0], [1.0, 0.0, 0.0]);
        r.tmax = 3.9;
        assert!(b.intersect(&r).is_none());
    }

    #[test]
    fn quad_hand_computed() {
        // Unit square in the xz plane facing +y (edge_u = z, edge_v = x).
        let q = Analytic::Quad {
            origin: Vec3::ZERO,
            edge_u: Vec3::Z,
            edge_v: Vec3::X,
        };
        assert_eq!(q.normal(Vec3::ZERO), Vec3::Y);
        let (t, uv) = q
            .intersect(&ray([0.25, 2.0, 0.75], [0.0, -1.0, 0.0]))
            .unwrap();
        assert!((t - 2.0).abs() < 1e-6);
        assert!((uv - Vec2::new(0.75, 0.25)).length() < 1e-6);
        assert!(
            q.intersect(&ray([1.5, 2.0, 0.5], [0.0, -1.0, 0.0]))
                .is_none()
        );
        // Parallel ray misses.
        assert!(
            q.intersect(&ray([0.5, 0.0, -1.0], [0.0, 0.0, 1.0]))
                .is_none()
        );
        assert!((q.area() - 1.0).abs() < 1e-6);
    }
}
