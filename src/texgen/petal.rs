//! The petal atlas: one rounded petal per cell, its base at the cell's
//! bottom centre: veins fanning from the base, a yellow nectar guide at
//! the base, a lighter rim and a slight notch at the tip.

use super::{Params, cell, cell_random, noise, smoothstep};
use glam::{Vec3, Vec4};

pub fn sample(p: &Params, u: f32, v: f32) -> Vec4 {
    let (id, s, t) = cell(p, u, v);
    let scale = 0.88 + 0.12 * cell_random(p, id, 1);
    let a = t / (0.96 * scale);
    if !(0.0..=1.0).contains(&a) {
        return Vec4::ZERO;
    }
    let notch = 0.06 * (1.0 - smoothstep(0.0, 0.12, (s - 0.5).abs())) * smoothstep(0.85, 1.0, a);
    let half = 0.44
        * (std::f32::consts::PI * (0.08 + 0.92 * a))
            .sin()
            .max(0.0)
            .powf(0.55)
        * (0.45 + 0.55 * a.sqrt());
    let x = (s - 0.5) / half.max(1e-4);
    if x.abs() > 1.0 || a > 1.0 - notch {
        return Vec4::ZERO;
    }
    let base = p.color_or([0.8, 0.25, 0.45]);
    let hue = cell_random(p, id, 2);
    let mut c = base * (0.85 + 0.3 * hue);
    // Nectar guide, veins fanning out from the base, a lighter rim.
    c = c.lerp(Vec3::new(0.9, 0.7, 0.1), 1.0 - smoothstep(0.0, 0.22, a));
    let fan = (x * (0.3 + a)).atan2(a + 0.05) * 14.0;
    let vein = 1.0 - smoothstep(0.0, 0.12, fan.fract().min(1.0 - fan.fract()));
    c *= 1.0 - 0.18 * vein * smoothstep(0.1, 0.3, a);
    c = c.lerp(Vec3::ONE, 0.25 * smoothstep(0.6, 1.0, x.abs().max(a)));
    let grain = noise::fbm(p.seed ^ 0x9e7a, u, v, (14, 14), 3);
    (c * (0.9 + 0.2 * grain)).min(Vec3::ONE).extend(1.0)
}
