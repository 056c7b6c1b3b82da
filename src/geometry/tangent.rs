//! Per-vertex tangent frames from UVs, in the MikkTSpace convention that
//! normal maps baked by other tools assume: each vertex stores a unit
//! tangent `T` (the direction of increasing `u`, orthogonalised against
//! the vertex normal) and a handedness sign `w`, and the bitangent is
//! rebuilt where it is used as `w * cross(N, T)` from the interpolated
//! normal and tangent. Triangles contribute to their corners weighted by
//! the corner's angle, as MikkTSpace weighs them (it also splits
//! vertices whose tangent spaces disagree; here such a vertex keeps their
//! angle-weighted mean).

use super::Mesh;
use glam::{Vec3, Vec4};

/// Tangents of every vertex (`xyz` unit, `w` = +-1); a vertex whose
/// triangles have degenerate UVs gets any unit vector orthogonal to its
/// normal. Empty when the mesh has no UVs.
pub fn vertex_tangents(mesh: &Mesh) -> Vec<Vec4> {
    if !mesh.has_uvs() {
        return Vec::new();
    }
    let n = mesh.positions.len();
    let (mut tan, mut bit, mut nrm) = (
        vec![Vec3::ZERO; n],
        vec![Vec3::ZERO; n],
        vec![Vec3::ZERO; n],
    );
    for t in &mesh.triangles {
        let idx = t.map(|i| i as usize);
        if idx.iter().any(|&i| i >= n) {
            continue;
        }
        let p = idx.map(|i| mesh.positions[i]);
        let uv = idx.map(|i| mesh.uvs[i]);
        let (e1, e2) = (p[1] - p[0], p[2] - p[0]);
        let (d1, d2) = (uv[1] - uv[0], uv[2] - uv[0]);
        let det = d1.x * d2.y - d2.x * d1.y;
        let face = e1.cross(e2);
        let (ft, fb) = if det.abs() > 1e-20 {
            ((e1 * d2.y - e2 * d1.y) / det, (e2 * d1.x - e1 * d2.x) / det)
        } else {
            (Vec3::ZERO, Vec3::ZERO)
        };
        for c in 0..3 {
            let a = p[(c + 1) % 3] - p[c];
            let b = p[(c + 2) % 3] - p[c];
            let angle = a
                .normalize_or_zero()
                .dot(b.normalize_or_zero())
                .clamp(-1.0, 1.0)
                .acos();
            let i = idx[c];
            tan[i] += ft.normalize_or_zero() * angle;
            bit[i] += fb.normalize_or_zero() * angle;
            nrm[i] += face.normalize_or_zero() * angle;
        }
    }
    (0..n)
        .map(|i| {
            let normal = mesh
                .normals
                .get(i)
                .copied()
                .filter(|v| v.length_squared() > 0.0)
                .unwrap_or(nrm[i])
                .normalize_or_zero();
            frame(normal, tan[i], bit[i])
        })
        .collect()
}

/// Gram-Schmidt of `t` against `n`, with the sign that makes
/// `sign * cross(n, t)` point along `b`.
fn frame(n: Vec3, t: Vec3, b: Vec3) -> Vec4 {
    let mut t = (t - n * n.dot(t)).normalize_or_zero();
    if t == Vec3::ZERO {
        t = n.any_orthonormal_vector();
        if !t.is_finite() || t == Vec3::ZERO {
            t = Vec3::X;
        }
    }
    let sign = if n.cross(t).dot(b) < 0.0 { -1.0 } else { 1.0 };
    t.extend(sign)
}

/// The shading normal `n` (unit) bent by normal-map texel `texel`, whose
/// RGB holds `(x, y, z) / 2 + 1/2` in the frame `(T, B, N)`: `T` the
/// tangent orthogonalised against `n`, `B = sign * cross(n, T)`, `N = n`.
/// Returns `n` unchanged when the frame or the mapped normal is degenerate.
pub fn bend(n: Vec3, tangent: Vec3, sign: f32, texel: Vec4) -> Vec3 {
    let Some((t, b)) = tangent_frame(n, tangent, sign) else {
        return n;
    };
    let c = texel.truncate() * 2.0 - Vec3::ONE;
    let bent = (t * c.x + b * c.y + n * c.z).normalize_or_zero();
    if bent == Vec3::ZERO { n } else { bent }
}

/// The texel RGB that [`bend`] turns into `normal` (unit) in the frame of
/// `n`, `tangent` and `sign`: the inverse of the decoding, before any
/// quantisation. `None` when the frame is degenerate.
pub fn encode(n: Vec3, tangent: Vec3, sign: f32, normal: Vec3) -> Option<Vec3> {
    let (t, b) = tangent_frame(n, tangent, sign)?;
    let c = Vec3::new(normal.dot(t), normal.dot(b), normal.dot(n));
    Some(c * 0.5 + Vec3::splat(0.5))
}

/// The tangent `T` (unit, orthogonal to the unit normal `n`) and bitangent
/// `B = sign * cross(n, T)` of the MikkTSpace frame at a point.
pub fn tangent_frame(n: Vec3, tangent: Vec3, sign: f32) -> Option<(Vec3, Vec3)> {
    let t = (tangent - n * n.dot(tangent)).normalize_or_zero();
    if t == Vec3::ZERO {
        return None;
    }
    let b = n.cross(t) * if sign < 0.0 { -1.0 } else { 1.0 };
    Some((t, b))
}
