//! Per-sample random streams.
//!
//! Every camera sample owns a PCG32 stream whose state is a hash of
//! (seed, pixel index, sample index), so the image does not depend on the
//! thread count or the order in which tiles are rendered.

use glam::Vec2;
use rand::Rng;
use rand_pcg::Pcg32;

/// SplitMix64 finaliser: a cheap, well-mixed 64-bit hash.
pub fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The random stream of one camera sample.
pub struct Sampler {
    rng: Pcg32,
}

impl Sampler {
    pub fn new(seed: u64, pixel: u64, sample: u64) -> Sampler {
        let state = mix64(seed ^ mix64(pixel.wrapping_mul(0x2545_F491_4F6C_DD1D) ^ mix64(sample)));
        Sampler {
            rng: Pcg32::new(state, 0xDA3E_39CB_94B9_5BDB),
        }
    }

    /// A uniform float in [0, 1).
    #[inline]
    pub fn next_f32(&mut self) -> f32 {
        (self.rng.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
    }

    #[inline]
    pub fn next_2d(&mut self) -> Vec2 {
        let x = self.next_f32();
        Vec2::new(x, self.next_f32())
    }
}

/// The jittered position of sample `s` of `n` in the unit square: the
/// square is cut into `nx * ny` strata (`nx = ceil(sqrt n)`), sample `s`
/// takes stratum `s` and a uniform offset inside it.
pub fn stratified(s: u32, n: u32, jitter: Vec2) -> Vec2 {
    let nx = (n as f32).sqrt().ceil().max(1.0) as u32;
    let ny = n.div_ceil(nx).max(1);
    let (ix, iy) = (s % nx, (s / nx) % ny);
    Vec2::new(
        (ix as f32 + jitter.x) / nx as f32,
        (iy as f32 + jitter.y) / ny as f32,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<f32> = (0..4)
            .map(|_| 0.0)
            .scan(Sampler::new(1, 2, 3), |s, _| Some(s.next_f32()))
            .collect();
        let b: Vec<f32> = (0..4)
            .map(|_| 0.0)
            .scan(Sampler::new(1, 2, 3), |s, _| Some(s.next_f32()))
            .collect();
        let c: Vec<f32> = (0..4)
            .map(|_| 0.0)
            .scan(Sampler::new(1, 2, 4), |s, _| Some(s.next_f32()))
            .collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert!(a.iter().all(|x| (0.0..1.0).contains(x)));
    }

    #[test]
    fn strata_cover_the_square() {
        let mut seen = [false; 16];
        for s in 0..16 {
            let p = stratified(s, 16, Vec2::splat(0.5));
            seen[(p.x * 4.0) as usize + 4 * (p.y * 4.0) as usize] = true;
        }
        assert!(seen.iter().all(|&b| b));
    }
}
