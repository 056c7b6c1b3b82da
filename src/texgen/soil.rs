//! Soil: brown earth with darker humus patches, small pebbles (cellular
//! noise) and fine grain. Tileable.

use super::{Params, noise, smoothstep};
use glam::Vec3;

pub fn sample(p: &Params, u: f32, v: f32) -> Vec3 {
    let base = p.color_or([0.14, 0.09, 0.055]);
    let patches = noise::fbm(p.seed ^ 0x5011, u, v, (4, 4), 5);
    let grain = noise::fbm(p.seed ^ 0x5012, u, v, (64, 64), 2);
    let mut c = base * (0.6 + 0.8 * patches) * (0.85 + 0.3 * grain);
    let (f1, _, id) = noise::worley(p.seed ^ 0x5013, u, v, 24);
    let size = 0.18 + 0.2 * noise::unit(id.rotate_left(7));
    if noise::unit(id) < 0.45 && f1 < size {
        let stone = Vec3::splat(0.18 + 0.2 * noise::unit(id.rotate_left(13)));
        c = c.lerp(
            stone * (1.2 - f1 / size * 0.5),
            1.0 - smoothstep(size * 0.8, size, f1),
        );
    }
    c.min(Vec3::ONE)
}
