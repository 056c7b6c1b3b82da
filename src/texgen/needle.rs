//! The needle-twig atlas: per cell a brown stem up the middle and pairs
//! of needles on both sides, angled toward the tip and shorter near it,
//! lighter at their tips.

use super::{Params, cell, cell_random, noise, smoothstep};
use glam::{Vec2, Vec4};

const PAIRS: u32 = 22;
const STEM_HALF_WIDTH: f32 = 0.014;
const NEEDLE_HALF_WIDTH: f32 = 0.011;

pub fn sample(p: &Params, u: f32, v: f32) -> Vec4 {
    let (id, s, t) = cell(p, u, v);
    let q = Vec2::new(s, t);
    let base = p.color_or([0.03, 0.12, 0.045]);
    for k in 0..PAIRS {
        let a = (k as f32 + 0.5) / PAIRS as f32;
        let root_t = 0.06 + 0.86 * a;
        let length = 0.3 * (1.0 - 0.55 * a) * (0.85 + 0.3 * cell_random(p, id * 64 + k, 1));
        for side in [-1.0f32, 1.0] {
            let angle = (55.0 + 12.0 * cell_random(p, id * 64 + k, 2 + side as u64)).to_radians();
            let dir = Vec2::new(side * angle.sin(), angle.cos());
            let root = Vec2::new(0.5, root_t);
            let along = (q - root).dot(dir);
            if !(0.0..=length).contains(&along) {
                continue;
            }
            let across = (q - root - dir * along).length();
            let f = along / length;
            if across < NEEDLE_HALF_WIDTH * (1.0 - 0.7 * f) {
                let tip = smoothstep(0.6, 1.0, f);
                let grain = noise::fbm(p.seed ^ 0x9eed, u, v, (16, 16), 3);
                let c = base * (0.75 + 0.5 * grain) * (1.0 + 0.8 * tip);
                return c.extend(1.0);
            }
        }
    }
    if (s - 0.5).abs() < STEM_HALF_WIDTH * (1.0 - 0.5 * t) && t > 0.02 && t < 0.96 {
        return Vec4::new(0.12, 0.07, 0.035, 1.0);
    }
    Vec4::ZERO
}
