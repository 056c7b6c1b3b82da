//! Snow: near-white with wind-blown drifts (soft bluish hollows) and a
//! fine crystalline grain. Tileable.

use super::{Params, noise};
use glam::Vec3;

pub fn sample(p: &Params, u: f32, v: f32) -> Vec3 {
    let base = p.color_or([0.85, 0.87, 0.9]);
    let drifts = noise::fbm(p.seed ^ 0x5a0e, u, v, (3, 5), 5);
    let grain = noise::fbm(p.seed ^ 0x5a0f, u, v, (128, 128), 1);
    let hollow = (0.55 - drifts).max(0.0) * 0.35;
    let c = base * (1.0 - hollow) * (0.96 + 0.06 * grain);
    (c * Vec3::new(1.0 - 0.5 * hollow, 1.0 - 0.2 * hollow, 1.0)).min(Vec3::ONE)
}
