//! Bark: one height field of vertical, furrowed ridges (fractal noise
//! stretched along `v`, folded into ridges, broken by cross cracks) gives
//! the colour texture (dark furrows, lighter plates, lichen) and the
//! tangent-space normal map, so the two always match. Tileable.

use super::{Params, noise, smoothstep};
use glam::Vec3;

/// Height in [0, 1] at `(u, v)`, periodic with period 1.
pub fn height(p: &Params, u: f32, v: f32) -> f32 {
    let warp = noise::fbm(p.seed ^ 0xba4c, u, v, (4, 2), 3) - 0.5;
    let ridges = noise::fbm(p.seed ^ 0xba4d, u + 0.08 * warp, v, (10, 2), 4);
    let fold = 1.0 - (2.0 * ridges - 1.0).abs();
    let cracks = noise::fbm(p.seed ^ 0xba4e, u, v, (6, 14), 2);
    let grain = noise::fbm(p.seed ^ 0xba4f, u, v, (48, 24), 2);
    (fold.powf(0.7) * (0.75 + 0.25 * smoothstep(0.3, 0.6, cracks)) * 0.9 + 0.1 * grain)
        .clamp(0.0, 1.0)
}

pub fn colour(p: &Params, u: f32, v: f32) -> Vec3 {
    let h = height(p, u, v);
    let base = p.color_or([0.16, 0.11, 0.07]);
    let mut c = (base * 0.3).lerp(base * 1.4, smoothstep(0.15, 0.85, h));
    let lichen = smoothstep(0.62, 0.75, noise::fbm(p.seed ^ 0x11c4, u, v, (5, 5), 4));
    c = c.lerp(
        Vec3::new(0.22, 0.25, 0.17),
        0.6 * lichen * smoothstep(0.4, 0.7, h),
    );
    c.min(Vec3::ONE)
}

/// The normal map's vector at `(u, v)` as (x, y, z) / 2 + 1/2: x along +u,
/// y along +v (MikkTSpace, OpenGL's y), from the height field's slope over
/// one texel.
pub fn normal(p: &Params, u: f32, v: f32) -> Vec3 {
    let d = 1.0 / p.size as f32;
    let du = (height(p, u + d, v) - height(p, u - d, v)) / (2.0 * d);
    let dv = (height(p, u, v + d) - height(p, u, v - d)) / (2.0 * d);
    // Relief depth in texture units: about a fiftieth of the tile.
    let depth = 0.02;
    let n = Vec3::new(-du * depth, -dv * depth, 1.0).normalize();
    n * 0.5 + Vec3::splat(0.5)
}
