//! Rock: grey stone in layered bands, broken into plates by dark cracks
//! (the edges of cellular noise), with lichen spots. Tileable.

use super::{Params, noise, smoothstep};
use glam::Vec3;

pub fn sample(p: &Params, u: f32, v: f32) -> Vec3 {
    let base = p.color_or([0.26, 0.25, 0.23]);
    let layers = noise::fbm(p.seed ^ 0x70c1, u, v, (3, 8), 5);
    let grain = noise::fbm(p.seed ^ 0x70c2, u, v, (96, 96), 2);
    let (f1, f2, id) = noise::worley(p.seed ^ 0x70c3, u, v, 7);
    let crack = 1.0 - smoothstep(0.0, 0.06, f2 - f1);
    let plate = 0.85 + 0.3 * noise::unit(id);
    let mut c = base * plate * (0.65 + 0.6 * layers) * (0.85 + 0.3 * grain);
    c *= 1.0 - 0.7 * crack;
    let lichen = smoothstep(0.7, 0.78, noise::fbm(p.seed ^ 0x70c4, u, v, (8, 8), 4));
    c = c.lerp(Vec3::new(0.35, 0.33, 0.18), 0.5 * lichen * (1.0 - crack));
    c.min(Vec3::ONE)
}
