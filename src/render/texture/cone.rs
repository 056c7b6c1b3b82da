//! Texture level of detail from ray cones (Akenine-Möller et al. 2019,
//! "Texture level of detail strategies for real-time ray tracing", Ray
//! Tracing Gems ch. 20, eq. 34):
//!
//! ```text
//! lod = 0.5 log2(t_a / p_a) + log2(W / |n . d|)
//! t_a = w h |(t1 - t0) x (t2 - t0)|     (twice the triangle's texel area)
//! p_a = |(p1 - p0) x (p2 - p0)|         (twice its world area)
//! ```
//!
//! `W` is the cone's width at the hit: the camera's pixel spread angle
//! times the distance the path has travelled (the cone is carried through
//! every bounce without widening, as the paper's first-hit cone; a
//! diffuse bounce then reads the same level a mirror would, which blurs no
//! more than the camera's footprint). The texture's own size enters as
//! `0.5 log2(w h)`, so one [`Footprint`] per hit serves every texture.

use glam::{Vec2, Vec3};

/// The texture-independent part of the level of detail at a hit:
/// `log2(sqrt(uv_area / world_area) W / |n . d|)`, in log2 of `[0, 1]`
/// texture units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Footprint {
    pub log2_uv_width: f32,
}

impl Footprint {
    /// The finest level everywhere (a zero-width cone).
    pub const SHARP: Footprint = Footprint {
        log2_uv_width: f32::NEG_INFINITY,
    };

    /// From a triangle's corners in world space and in UV space, the
    /// cone's width at the hit and the cosine between the ray and the
    /// geometric normal.
    pub fn of_triangle(p: [Vec3; 3], uv: [Vec2; 3], cone_width: f32, cos_theta: f32) -> Self {
        let world = (p[1] - p[0]).cross(p[2] - p[0]).length();
        let uv_area = (uv[1] - uv[0]).perp_dot(uv[2] - uv[0]).abs();
        Footprint::from_areas(uv_area, world, cone_width, cos_theta)
    }

    /// From twice the triangle's UV and world areas (any common factor).
    pub fn from_areas(uv_area: f32, world_area: f32, cone_width: f32, cos_theta: f32) -> Self {
        let cos = cos_theta.abs().max(1e-4);
        if !(world_area > 0.0 && uv_area > 0.0 && cone_width > 0.0) {
            return Footprint::SHARP;
        }
        Footprint {
            log2_uv_width: 0.5 * (uv_area / world_area).log2() + (cone_width / cos).log2(),
        }
    }

    /// The mip level for a texture of `width x height` texels.
    pub fn lod(&self, width: u32, height: u32) -> f32 {
        let l = self.log2_uv_width + 0.5 * (width as f32 * height as f32).log2();
        if l.is_nan() { 0.0 } else { l.max(0.0) }
    }
}
