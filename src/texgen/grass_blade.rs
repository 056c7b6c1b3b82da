//! The grass-blade atlas: per cell a tuft of tapering blades rising from
//! the bottom, each leaning and curving its own way, darker at the base
//! and yellower toward the tip, with a lighter midrib.

use super::{Params, cell, cell_random, smoothstep};
use glam::{Vec3, Vec4};

const BLADES: u32 = 7;

pub fn sample(p: &Params, u: f32, v: f32) -> Vec4 {
    let (id, s, t) = cell(p, u, v);
    let base = p.color_or([0.06, 0.2, 0.03]);
    // Later blades are in front.
    for k in (0..BLADES).rev() {
        let r = |salt: u64| cell_random(p, id * 16 + k, salt);
        let root = 0.3 + 0.4 * r(1);
        let height = 0.55 + 0.42 * r(2);
        let lean = (r(3) - 0.5) * 0.5;
        let width = 0.035 + 0.02 * r(4);
        if t < 0.0 || t > height {
            continue;
        }
        let f = t / height;
        let centre = root + lean * f * f;
        let half = width * (1.0 - f).powf(0.7);
        let x = (s - centre) / half.max(1e-5);
        if x.abs() > 1.0 {
            continue;
        }
        let mut c = base * (0.6 + 0.6 * f);
        c = c.lerp(
            Vec3::new(0.35, 0.32, 0.1),
            smoothstep(0.6, 1.0, f) * 0.5 * r(5),
        );
        c *= 1.0 + 0.3 * (1.0 - smoothstep(0.0, 0.2, x.abs())) - 0.15 * x.abs();
        return c.extend(1.0);
    }
    Vec4::ZERO
}
