//! Seeded 2D gradient noise and its fractal sums.
//!
//! Gradient (Perlin) noise with gradients drawn from a hash of the lattice
//! point and the seed, so no permutation table is stored and any seed gives
//! an independent field. `fbm` sums octaves of signed noise; `ridged`
//! sums `(1 - |n|)^2`, which turns the zero crossings into sharp crests.

use std::f32::consts::TAU;

/// Fractal sum flavour.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum NoiseKind {
    /// Fractional Brownian motion: rolling hills.
    #[default]
    Fbm,
    /// Ridged multifractal: mountain crests.
    Ridged,
}

/// Parameters of a fractal sum of noise octaves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fractal {
    pub kind: NoiseKind,
    pub seed: u64,
    pub octaves: u32,
    pub lacunarity: f32,
    pub gain: f32,
    /// Cycles per unit of the input coordinates at the first octave.
    pub frequency: f32,
}

#[inline]
fn hash(ix: i32, iz: i32, seed: u32) -> u32 {
    let mut h = (ix as u32).wrapping_mul(0x8da6_b343)
        ^ (iz as u32).wrapping_mul(0xd816_3841)
        ^ seed.wrapping_mul(0xcb1a_b31f);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2c1b_3c6d);
    h ^= h >> 12;
    h = h.wrapping_mul(0x297a_2d39);
    h ^ (h >> 15)
}

#[inline]
fn grad(ix: i32, iz: i32, seed: u32, dx: f32, dz: f32) -> f32 {
    let a = hash(ix, iz, seed) as f32 * (TAU / 4_294_967_296.0);
    let (s, c) = a.sin_cos();
    c * dx + s * dz
}

#[inline]
fn fade(t: f32) -> f32 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

/// Gradient noise at `(x, z)`, roughly in [-1, 1], 0 on the integer lattice.
pub fn gradient_noise(x: f32, z: f32, seed: u32) -> f32 {
    let (fx, fz) = (x.floor(), z.floor());
    let (ix, iz) = (fx as i32, fz as i32);
    let (dx, dz) = (x - fx, z - fz);
    let n00 = grad(ix, iz, seed, dx, dz);
    let n10 = grad(ix + 1, iz, seed, dx - 1.0, dz);
    let n01 = grad(ix, iz + 1, seed, dx, dz - 1.0);
    let n11 = grad(ix + 1, iz + 1, seed, dx - 1.0, dz - 1.0);
    let (u, v) = (fade(dx), fade(dz));
    let a = n00 + u * (n10 - n00);
    let b = n01 + u * (n11 - n01);
    // sqrt(2) scales the 2D gradient noise range to about [-1, 1].
    std::f32::consts::SQRT_2 * (a + v * (b - a))
}

impl Fractal {
    /// The fractal sum at `(x, z)`, normalised to [0, 1] (approximately for fBm).
    pub fn eval(&self, x: f32, z: f32) -> f32 {
        let mut freq = self.frequency;
        let mut amp = 1.0;
        let mut sum = 0.0;
        let mut norm = 0.0;
        let seed = (self.seed ^ (self.seed >> 32)) as u32;
        for o in 0..self.octaves {
            let s = seed.wrapping_add(o.wrapping_mul(0x9e37_79b9));
            let n = gradient_noise(x * freq, z * freq, s);
            sum += amp
                * match self.kind {
                    NoiseKind::Fbm => 0.5 + 0.5 * n,
                    NoiseKind::Ridged => {
                        let r = 1.0 - n.abs();
                        r * r
                    }
                };
            norm += amp;
            amp *= self.gain;
            freq *= self.lacunarity;
        }
        if norm > 0.0 {
            (sum / norm).clamp(0.0, 1.0)
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_zero_on_lattice_and_bounded() {
        assert_eq!(gradient_noise(3.0, -7.0, 5), 0.0);
        let mut lo = f32::MAX;
        let mut hi = f32::MIN;
        for i in 0..10_000 {
            let v = gradient_noise(i as f32 * 0.137, i as f32 * 0.071 + 0.3, 9);
            lo = lo.min(v);
            hi = hi.max(v);
        }
        assert!(lo >= -1.01 && hi <= 1.01, "{lo} {hi}");
        assert!(hi - lo > 0.8, "noise has no range: {lo} {hi}");
    }

    #[test]
    fn seeds_give_different_fields() {
        let f = |seed| Fractal {
            kind: NoiseKind::Fbm,
            seed,
            octaves: 4,
            lacunarity: 2.0,
            gain: 0.5,
            frequency: 0.1,
        };
        let a = f(1).eval(12.3, 4.5);
        assert_eq!(a, f(1).eval(12.3, 4.5));
        assert_ne!(a, f(2).eval(12.3, 4.5));
    }
}
