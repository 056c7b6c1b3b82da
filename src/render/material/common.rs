//! Helpers every material uses: luminance, and the local-frame hemisphere
//! tests (`z` is the shading normal; see the module docs of
//! [`super`]).

use crate::render::warp::cosine_hemisphere;
use glam::{Vec2, Vec3};

/// Rec. 709 luminance of a linear RGB colour.
pub(crate) fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// Mirrors a local direction across the tangent plane when `flip`.
#[inline]
pub(super) fn side(v: Vec3, flip: bool) -> Vec3 {
    if flip { Vec3::new(v.x, v.y, -v.z) } else { v }
}

#[inline]
pub(super) fn same_side(wo: Vec3, wi: Vec3) -> bool {
    wo.z * wi.z > 0.0
}

/// Cosine-weighted direction on the hemisphere of sign `up`.
#[inline]
pub(super) fn cosine_on(u: Vec2, up: bool) -> Vec3 {
    side(cosine_hemisphere(u), !up)
}
