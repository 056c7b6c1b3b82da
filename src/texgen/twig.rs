//! The twig atlas: per cell a stem up the middle with seven alternating
//! elliptical leaves and one at its tip (the foliage of one card), each
//! veined and mottled.

use super::{Params, cell, cell_random, noise, smoothstep};
use glam::{Vec3, Vec4};

/// Half width of the stem, in cell units.
const STEM_HALF_WIDTH: f32 = 0.012;

/// The leaves in cell units: centre (s, t), half length, half width and
/// the angle of the long axis (radians).
fn leaves() -> [(f32, f32, f32, f32, f32); 8] {
    let mut out = [(0.5, 0.93, 0.07, 0.035, std::f32::consts::FRAC_PI_2); 8];
    for (k, leaf) in out.iter_mut().take(7).enumerate() {
        let t = 0.18 + 0.11 * k as f32;
        let side = if k % 2 == 0 { 1.0 } else { -1.0 };
        let length = 0.2 - 0.012 * k as f32;
        let angle = std::f32::consts::FRAC_PI_2 - side * 0.9;
        *leaf = (
            0.5 + side * 0.55 * length,
            t + 0.35 * length,
            length,
            0.42 * length,
            angle,
        );
    }
    out
}

pub fn sample(p: &Params, u: f32, v: f32) -> Vec4 {
    let (id, s, t) = cell(p, u, v);
    for (k, (cs, ct, a, b, ang)) in leaves().into_iter().enumerate() {
        let (ds, dt) = (s - cs, t - ct);
        let x = (ds * ang.cos() + dt * ang.sin()) / a;
        let y = (-ds * ang.sin() + dt * ang.cos()) / b;
        if x * x + y * y <= 1.0 {
            return Vec4::from((shade(p, id * 8 + k as u32, x, y, u, v), 1.0));
        }
    }
    if (s - 0.5).abs() < STEM_HALF_WIDTH && t > 0.05 && t < 0.9 {
        return Vec4::new(0.2, 0.15, 0.05, 1.0);
    }
    Vec4::ZERO
}

/// A leaf's colour at `x` along its axis and `y` across it (both -1..1).
fn shade(p: &Params, leaf: u32, x: f32, y: f32, u: f32, v: f32) -> Vec3 {
    let base = p.color_or([0.07, 0.22, 0.04]);
    let hue = cell_random(p, leaf, 5);
    let mut c = base * Vec3::ONE.lerp(Vec3::new(1.4, 1.1, 0.7), 0.4 * hue);
    let midrib = 1.0 - smoothstep(0.0, 0.1, y.abs());
    let f = (x * 3.0 - 1.2 * y.abs()) * 2.5;
    let lateral = 1.0 - smoothstep(0.0, 0.1, f.fract().min(1.0 - f.fract()));
    c = c.lerp(
        base * Vec3::new(2.0, 1.9, 1.3),
        midrib.max(0.5 * lateral) * 0.6,
    );
    let mottle = noise::fbm(p.seed ^ 0x7419, u, v, (10, 10), 4);
    c * (0.78 + 0.4 * mottle) * (1.0 - 0.15 * x.max(0.0))
}
