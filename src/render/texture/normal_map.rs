//! Tangent-space normal maps (MikkTSpace convention): a texel's RGB holds
//! `(x, y, z) / 2 + 1/2` in the frame `(T, B, N)` of the interpolated
//! tangent, bitangent `B = sign * cross(N, T)` and shading normal `N`.

use glam::{Vec3, Vec4};

/// The shading normal `n` (unit, world space) bent by normal-map texel
/// `texel`, with `tangent` the interpolated vertex tangent in world space
/// and `sign` its handedness. Returns `n` unchanged when the frame or the
/// mapped normal is degenerate.
pub fn bend(n: Vec3, tangent: Vec3, sign: f32, texel: Vec4) -> Vec3 {
    let t = (tangent - n * n.dot(tangent)).normalize_or_zero();
    if t == Vec3::ZERO {
        return n;
    }
    let b = n.cross(t) * if sign < 0.0 { -1.0 } else { 1.0 };
    let c = texel.truncate() * 2.0 - Vec3::ONE;
    let bent = (t * c.x + b * c.y + n * c.z).normalize_or_zero();
    if bent == Vec3::ZERO { n } else { bent }
}
