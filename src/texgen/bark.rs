//! Bark: one height field of vertical, furrowed ridges (a stripe pattern
//! warped by noise, folded into ridges, cut across into plates) gives
//! the colour texture (dark furrows, lighter plates, lichen) and the
//! tangent-space normal map, so the two always match. Tileable.

use super::{Params, noise, smoothstep};
use glam::Vec3;

/// Height in [0, 1] at `(u, v)`, periodic with period 1: `RIDGES`
/// meandering vertical ridges (a folded stripe pattern warped by noise),
/// cut across into plates, with fine grain.
pub fn height(p: &Params, u: f32, v: f32) -> f32 {
    const RIDGES: f32 = 9.0;
    let warp = noise::fbm(p.seed ^ 0xba4c, u, v, (3, 2), 3) - 0.5;
    let stripe = (u * RIDGES + 2.5 * warp).rem_euclid(1.0);
    let ridge = (1.0 - (2.0 * stripe - 1.0).abs()).powf(0.6);
    let plates = noise::fbm(p.seed ^ 0xba4d, u, v, (9, 7), 2);
    let cut = 0.55 + 0.45 * smoothstep(0.32, 0.46, plates);
    let grain = noise::fbm(p.seed ^ 0xba4f, u, v, (48, 24), 2);
    (ridge * cut * 0.88 + 0.12 * grain).clamp(0.0, 1.0)
}

pub fn colour(p: &Params, u: f32, v: f32) -> Vec3 {
    let h = height(p, u, v);
    let base = p.color_or([0.16, 0.11, 0.07]);
    let mut c = (base * 0.25).lerp(base * 1.5, smoothstep(0.1, 0.8, h));
    let tint = noise::fbm(p.seed ^ 0x11c3, u, v, (4, 4), 3);
    c *= 0.85 + 0.3 * tint;
    let lichen = smoothstep(0.7, 0.8, noise::fbm(p.seed ^ 0x11c4, u, v, (6, 6), 4));
    c = c.lerp(
        Vec3::new(0.2, 0.22, 0.15),
        0.5 * lichen * smoothstep(0.5, 0.8, h),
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
