//! Rock: grey stone in warped layered bands, faceted and broken by thin
//! dark cracks that fade in and out (the edges of cellular noise), with
//! lichen spots. Tileable.

use super::{Params, noise, smoothstep};
use glam::Vec3;

pub fn sample(p: &Params, u: f32, v: f32) -> Vec3 {
    let base = p.color_or([0.26, 0.25, 0.23]);
    let warp = noise::fbm(p.seed ^ 0x70c0, u, v, (4, 4), 3) - 0.5;
    let layers = noise::fbm(p.seed ^ 0x70c1, u, v + 0.15 * warp, (2, 9), 5);
    let grain = noise::fbm(p.seed ^ 0x70c2, u, v, (96, 96), 2);
    let (f1, f2, id) = noise::worley(p.seed ^ 0x70c3, u, v, 5);
    // Cracks: the cells' edges, thin, fading in and out along their length.
    let fade = smoothstep(0.35, 0.6, noise::fbm(p.seed ^ 0x70c5, u, v, (8, 8), 3));
    let crack = (1.0 - smoothstep(0.0, 0.035, f2 - f1)) * fade;
    let facet = 0.88 + 0.24 * noise::unit(id) - 0.12 * f1;
    let mut c = base * facet * (0.6 + 0.7 * layers) * (0.85 + 0.3 * grain);
    c *= 1.0 - 0.65 * crack;
    let lichen = smoothstep(0.72, 0.8, noise::fbm(p.seed ^ 0x70c4, u, v, (8, 8), 4));
    c = c.lerp(Vec3::new(0.33, 0.32, 0.2), 0.45 * lichen * (1.0 - crack));
    c.min(Vec3::ONE)
}
