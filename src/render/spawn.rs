//! Spawning rays off surfaces: conservative floating-point error bounds on
//! hit points, and origins moved just past them (Pharr, Jakob and
//! Humphreys, *Physically Based Rendering* 4th ed., sections 6.8.4-6.8.6).
//!
//! A spawned ray (a bounce, a shadow feeler) must start on the side of its
//! surface it leaves toward, or it hits that surface again; but every
//! centimetre it starts too far out lets it skip thin geometry that should
//! occlude it (leaves a few centimetres wide). So the offset is the
//! computed point's own error bound projected on the geometric normal, no
//! more: it scales with the magnitude of the coordinates involved, which
//! the render keeps small by placing the world's origin at the camera
//! (`scene::build`), so images do not depend on where the world's origin is.
//!
//! The bound of an instanced triangle's hit point sums:
//! * the barycentric interpolation in instance space:
//!   `gamma(7) (|b0 p0| + |b1 p1| + |b2 p2|)` (PBR eq. 6.23);
//! * mapping it to world space with `W = world_from_instance`:
//!   `gamma(3) (|W| |p_obj| + |W_t|)` plus `(1 + gamma(3)) |W| e_obj`
//!   (PBR 6.8.6);
//! * the round trip: traversal maps the spawned origin back into the
//!   instance with the stored `A = instance_from_world`, which is only
//!   nearly `W`'s inverse. The residual `|A(p) - p_obj|` measured at the
//!   hit, plus twice the rounding of that map (`gamma(3) (|A| |p| + |A_t|)`),
//!   carried back to world space by `|W|`.

use super::world::Surface;
use crate::accel::Ray;
use glam::{Affine3A, Mat3A, Vec3, Vec3A};

/// `gamma(n) = n eps / (1 - n eps)` with `eps` half an ulp of 1 (PBR eq. 6.6).
#[inline]
pub const fn gamma(n: u32) -> f32 {
    let e = f32::EPSILON * 0.5;
    n as f32 * e / (1.0 - n as f32 * e)
}

/// `|m|`: the matrix of absolute values.
#[inline]
fn abs_matrix(m: &Mat3A) -> Mat3A {
    Mat3A::from_cols(m.x_axis.abs(), m.y_axis.abs(), m.z_axis.abs())
}

/// World-space point and error bound of a hit on an instanced triangle:
/// `p_obj` interpolated from `corners` with barycentrics `b`.
#[inline]
pub fn instanced_point(
    corners: [Vec3; 3],
    b: [f32; 3],
    instance_from_world: &Affine3A,
    world_from_instance: &Affine3A,
) -> (Vec3, Vec3) {
    let [p0, p1, p2] = corners.map(Vec3A::from);
    let p_obj = p0 * b[0] + p1 * b[1] + p2 * b[2];
    let e_obj =
        ((p0 * b[0]).abs() + (p1 * b[1]).abs() + (p2 * b[2]).abs()) * Vec3A::splat(gamma(7));
    let (w, a) = (world_from_instance, instance_from_world);
    let p = w.transform_point3a(p_obj);
    let w_abs = abs_matrix(&w.matrix3);
    let a_abs = abs_matrix(&a.matrix3);
    let to_world = (w_abs * p_obj.abs() + w.translation.abs()) * gamma(3);
    let residual = (a.transform_point3a(p) - p_obj).abs();
    let back = (a_abs * p.abs() + a.translation.abs()) * (2.0 * gamma(3));
    let err = to_world + w_abs * (e_obj * (1.0 + gamma(3)) + residual + back);
    (Vec3::from(p), Vec3::from(err))
}

/// The error that a traversal's maps, applied one level after another
/// (`levels`: the instance's instance-from-world, then each group member's
/// member-from-group), add to world point `p` on the way into the leaf's
/// space, mapped back by `world_from_leaf`: each level rounds its product
/// (`gamma(3)` of `|A| |q| + |t|`) and carries the error before it through
/// `|A|`. [`instanced_point`] bounds one composed map; this adds the rest.
pub fn levels_error(levels: &[Affine3A], world_from_leaf: &Affine3A, p: Vec3) -> Vec3 {
    let mut q = Vec3A::from(p);
    let mut e = Vec3A::ZERO;
    for a in levels {
        let a_abs = abs_matrix(&a.matrix3);
        e = a_abs * e + (a_abs * q.abs() + a.translation.abs()) * gamma(3);
        q = a.transform_point3a(q);
    }
    Vec3::from(abs_matrix(&world_from_leaf.matrix3) * e)
}

/// Moves `p` along `n` (unit, pointing where the new ray goes) just past
/// its error box `err`: by `err . |n|`, then each coordinate one float
/// further away (the add itself rounds; PBR's `OffsetRayOrigin`).
#[inline]
pub fn offset_origin(p: Vec3, err: Vec3, n: Vec3) -> Vec3 {
    let d = n.abs().dot(err);
    let o = p + n * d;
    let away = |o: f32, n: f32| -> f32 {
        if n > 0.0 {
            o.next_up()
        } else if n < 0.0 {
            o.next_down()
        } else {
            o
        }
    };
    Vec3::new(away(o.x, n.x), away(o.y, n.y), away(o.z, n.z))
}

/// A ray leaving surface point `s` in direction `wi` (unit), up to `tmax`.
#[inline]
pub fn spawn_ray(s: &Surface, wi: Vec3, tmax: f32) -> Ray {
    let n = if wi.dot(s.ng) >= 0.0 { s.ng } else { -s.ng };
    Ray::new(
        Vec3A::from(offset_origin(s.p, s.err, n)),
        Vec3A::from(wi),
        0.0,
        tmax,
    )
}

/// A shadow ray from `s` toward a light point at `distance` along `wi`,
/// stopping short of the light's own surface: by the light point's error
/// (that of a point at `distance` from `s`, `gamma(4)` of its coordinates)
/// and the offset the origin moved by, so a feeler never reaches the
/// emitter it aims at.
#[inline]
pub fn shadow_ray(s: &Surface, wi: Vec3, distance: f32) -> Ray {
    let mut ray = spawn_ray(s, wi, f32::INFINITY);
    if distance.is_finite() {
        let end = s.p + wi * distance;
        let light_err = (end.abs() + (wi * distance).abs()) * gamma(4);
        let start_shift = (Vec3::from(ray.origin) - s.p).length() + s.err.length();
        let pull = light_err.length() + start_shift;
        ray.tmax = (distance - pull).max(0.0) * (1.0 - gamma(2));
    }
    ray
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gamma_matches_its_definition() {
        let e = 2f64.powi(-24);
        for n in [1u32, 3, 7] {
            let want = n as f64 * e / (1.0 - n as f64 * e);
            assert!((gamma(n) as f64 - want).abs() < want * 1e-6, "{n}");
        }
    }

    /// The offset moves each coordinate strictly past the error box along
    /// the normal, and by no more than the box's projection plus an ulp.
    #[test]
    fn offset_clears_the_error_box_and_no_more() {
        for scale in [1e-3f32, 1.0, 1e3, 1e5] {
            let p = Vec3::new(0.3, 1.0, -0.7) * scale;
            let err = p.abs() * gamma(5);
            let n = Vec3::new(0.0, 1.0, 0.0);
            let o = offset_origin(p, err, n);
            assert!(o.y > p.y + err.y, "{scale}");
            assert!(
                o.y - p.y <= err.y + 4.0 * (p.y.abs() * f32::EPSILON),
                "{scale}"
            );
            assert_eq!((o.x, o.z), (p.x, p.z));
        }
    }
}
