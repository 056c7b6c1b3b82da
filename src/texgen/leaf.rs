//! The leaf atlas: one pointed leaf per cell, its petiole at the cell's
//! bottom centre, with a curved midrib, lateral veins, a lighter rim and
//! mottling; each cell's size, bend and hue vary with the seed.

use super::{Params, cell, cell_random, noise, smoothstep};
use glam::{Vec3, Vec4};

/// Where the blade starts and ends along the cell's height.
const BASE: f32 = 0.08;
const TIP: f32 = 0.97;

pub fn sample(p: &Params, u: f32, v: f32) -> Vec4 {
    let (id, s, t) = cell(p, u, v);
    let scale = 0.85 + 0.15 * cell_random(p, id, 1);
    let bend = (cell_random(p, id, 2) - 0.5) * 0.12;
    // Leaf coordinates: `a` along the blade 0..1, `x` across it -1..1.
    let t = t / scale;
    let a = (t - BASE) / (TIP - BASE);
    let mid = 0.5 + bend * (std::f32::consts::PI * a.clamp(0.0, 1.0)).sin();
    let petiole = t < BASE + 0.01 && t > 0.0 && (s - 0.5).abs() < 0.012;
    if !(0.0..=1.0).contains(&a) {
        return stem(petiole);
    }
    let half = 0.34 * (std::f32::consts::PI * a).sin().powf(0.75) * (1.0 - 0.35 * a);
    let x = (s - mid) / (half * scale).max(1e-4);
    if x.abs() > 1.0 {
        return stem(petiole);
    }
    let base = p.color_or([0.06, 0.20, 0.035]);
    Vec4::from((shade(p, id, base, a, x, u, v), 1.0))
}

fn stem(petiole: bool) -> Vec4 {
    if petiole {
        Vec4::new(0.16, 0.2, 0.06, 1.0)
    } else {
        Vec4::ZERO
    }
}

/// The blade's colour at `(a, x)`: veins, rim, hue and mottling.
fn shade(p: &Params, id: u32, base: Vec3, a: f32, x: f32, u: f32, v: f32) -> Vec3 {
    let hue = cell_random(p, id, 3);
    let yellow = Vec3::new(1.5, 1.15, 0.6);
    let mut c = base * Vec3::ONE.lerp(yellow, 0.35 * hue);
    // Midrib and lateral veins running out toward the tip.
    let midrib = 1.0 - smoothstep(0.0, 0.06, x.abs());
    let along = a - 0.45 * x.abs();
    let lateral =
        (1.0 - smoothstep(
            0.0,
            0.08,
            (along * 9.0).fract().min(1.0 - (along * 9.0).fract()),
        )) * smoothstep(0.05, 0.2, x.abs());
    let veins = midrib.max(0.6 * lateral);
    c = c.lerp(base * Vec3::new(2.2, 2.0, 1.3), veins * 0.7);
    // A lighter rim, a darker base, mottling.
    c *= 1.0 + 0.35 * smoothstep(0.75, 1.0, x.abs()) - 0.2 * (1.0 - smoothstep(0.0, 0.25, a));
    let mottle = noise::fbm(p.seed ^ 0x1eaf, u, v, (12, 12), 4);
    c * (0.8 + 0.4 * mottle)
}
