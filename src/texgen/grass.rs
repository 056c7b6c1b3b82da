//! Grass ground: a green sward of short blade streaks (noise stretched
//! along one axis at several angles), dry yellow patches and darker
//! clumps. Tileable.

use super::{Params, noise, smoothstep};
use glam::Vec3;

pub fn sample(p: &Params, u: f32, v: f32) -> Vec3 {
    let base = p.color_or([0.07, 0.16, 0.035]);
    let clumps = noise::fbm(p.seed ^ 0x6a55, u, v, (6, 6), 4);
    let dry = smoothstep(0.55, 0.75, noise::fbm(p.seed ^ 0x6a56, u, v, (3, 3), 4));
    // Blades: thin streaks in two directions.
    let a = noise::fbm(p.seed ^ 0x6a57, u, v, (128, 24), 2);
    let b = noise::fbm(p.seed ^ 0x6a58, v, u, (112, 20), 2);
    let blades = (a.max(b) - 0.5).max(0.0) * 2.0;
    let mut c = base * (0.55 + 0.7 * clumps);
    c = c.lerp(Vec3::new(0.3, 0.27, 0.09), dry * 0.6);
    c *= 0.7 + 0.8 * blades;
    c.min(Vec3::ONE)
}
