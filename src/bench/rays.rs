//! Ray sets for other tracers (`sylva rays`) and answer keys
//! (`sylva trace --expect`).
//!
//! `sylva rays` records the rays the renderer traces
//! ([`crate::render::record`]), puts them in an order ([`RayOrder`]) and
//! writes them as a ray file ([`super::replay`]: six little-endian f32 a
//! ray, origin then direction, in the scene file's coordinates); with
//! `--hits`, the answer key: each ray's closest-hit `t` (+inf for a miss)
//! as `sylva trace` computes it for that file, in the hit-file format.
//!
//! [`compare`] weighs another tracer's hits against an answer key: the
//! fraction of rays that agree on hit or miss, and of those that also
//! agree on `t` within a relative tolerance.
//!
//! ```
//! use sylva::bench::rays::{RayOrder, order};
//! // A 4 x 2 film, one ray a pixel: Morton order visits 2 x 2 blocks.
//! let pixels: Vec<u32> = (0..8).collect();
//! assert_eq!(order(&pixels, 4, RayOrder::Morton, 0), vec![0, 1, 4, 5, 2, 3, 6, 7]);
//! ```

use std::path::Path;

use rand::{RngExt, SeedableRng};

use super::BenchError;

/// The order rays are written in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RayOrder {
    /// As recorded: pass by pass, pixels in scanline order, each sample's
    /// rays in the order traced.
    Scanline,
    /// A seeded shuffle of the scanline order (incoherent).
    Random,
    /// Pixels along a Morton (Z-order) curve, each pixel's rays in
    /// scanline order (coherent blocks).
    Morton,
}

impl RayOrder {
    pub fn by_name(name: &str) -> Option<RayOrder> {
        Some(match name {
            "scanline" => RayOrder::Scanline,
            "random" => RayOrder::Random,
            "morton" => RayOrder::Morton,
            _ => return None,
        })
    }
}

/// Most rays a set may hold (2^28: 6 GiB of rays).
pub const MAX_RAYS: u64 = 1 << 28;
/// Bytes held per ray while a set is made: the ray, its pixel, its place
/// in the order, its hit, and the reordered copy.
pub const BYTES_PER_RAY: u64 = 24 + 4 + 4 + 4 + 24;

/// Fails unless `count` rays are in 1..=[`MAX_RAYS`] and fit in the
/// memory this machine allows ([`crate::sys::default_memory_limit`]).
pub fn check_count(count: u64) -> Result<(), BenchError> {
    if !(1..=MAX_RAYS).contains(&count) {
        return Err(BenchError::Count(format!(
            "--count {count} must be in 1..={MAX_RAYS}"
        )));
    }
    if let Some(limit) = crate::sys::exceeds_memory_limit(count * BYTES_PER_RAY) {
        return Err(BenchError::Count(format!(
            "--count {count}: about {} bytes for the rays, more than the {limit} this machine allows",
            count * BYTES_PER_RAY
        )));
    }
    Ok(())
}

/// Interleaves the low 16 bits of `x` and `y` (x in the even bits).
fn morton(x: u32, y: u32) -> u32 {
    let spread = |v: u32| {
        let mut v = v & 0xffff;
        v = (v | (v << 8)) & 0x00ff_00ff;
        v = (v | (v << 4)) & 0x0f0f_0f0f;
        v = (v | (v << 2)) & 0x3333_3333;
        (v | (v << 1)) & 0x5555_5555
    };
    spread(x) | (spread(y) << 1)
}

/// The permutation putting rays recorded for `pixels` (scanline order, a
/// film `width` pixels wide) in `order`: entry `k` is the index of the
/// `k`-th ray to write.
pub fn order(pixels: &[u32], width: u32, order: RayOrder, seed: u64) -> Vec<u32> {
    let mut idx: Vec<u32> = (0..pixels.len() as u32).collect();
    match order {
        RayOrder::Scanline => {}
        RayOrder::Morton => {
            let w = width.max(1);
            idx.sort_by_key(|&i| morton(pixels[i as usize] % w, pixels[i as usize] / w));
        }
        RayOrder::Random => {
            // Mixed with a constant, so that the shuffle's stream is none
            // of the render's streams of the same seed.
            let mut r = rand_pcg::Pcg64Mcg::seed_from_u64(seed ^ 0x7261_7973_0000_0000);
            for i in (1..idx.len()).rev() {
                idx.swap(i, r.random_range(0..=i));
            }
        }
    }
    idx
}

/// Reads a hit file (one little-endian f32 per ray), bounded by its size.
pub fn read_hits(path: &Path) -> Result<Vec<f32>, BenchError> {
    let bytes = crate::input::read(path).map_err(|source| BenchError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    if !bytes.len().is_multiple_of(4) {
        return Err(BenchError::Invalid {
            path: path.to_path_buf(),
            message: format!(
                "size {} bytes is not a multiple of 4 (one little-endian f32 per ray)",
                bytes.len()
            ),
        });
    }
    Ok(bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect())
}

/// How well hits agree with an answer key.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Agreement {
    pub rays: u64,
    /// Rays hit in both or missed in both.
    pub same_hit: u64,
    /// Of those, misses and hits whose `t` agree within the tolerance.
    pub same_t: u64,
    /// The first ray that disagrees on hit or miss, if any.
    pub first_disagreement: Option<u64>,
}

impl Agreement {
    pub fn hit_fraction(&self) -> f64 {
        self.same_hit as f64 / self.rays.max(1) as f64
    }
    pub fn t_fraction(&self) -> f64 {
        self.same_t as f64 / self.rays.max(1) as f64
    }
}

/// Compares `got` with the answer key `expected` ray by ray: a hit is a
/// finite value, a miss +inf (or any non-finite value); two hits' `t`
/// agree when `|a - b| <= rel_tol * max(|a|, |b|)`. With `hit_only` (an
/// any-hit result, 1.0 for a hit) `t` is not compared.
pub fn compare(expected: &[f32], got: &[f32], rel_tol: f32, hit_only: bool) -> Agreement {
    let mut a = Agreement {
        rays: expected.len() as u64,
        ..Agreement::default()
    };
    for (k, (&e, &g)) in expected.iter().zip(got).enumerate() {
        if e.is_finite() != g.is_finite() {
            a.first_disagreement.get_or_insert(k as u64);
            continue;
        }
        a.same_hit += 1;
        let same_t = hit_only || !e.is_finite() || (e - g).abs() <= rel_tol * e.abs().max(g.abs());
        a.same_t += same_t as u64;
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orders_are_permutations_and_morton_walks_blocks() {
        // Two passes over a 5 x 3 film: 30 rays.
        let pixels: Vec<u32> = (0..2).flat_map(|_| 0..15).collect();
        for o in [RayOrder::Scanline, RayOrder::Random, RayOrder::Morton] {
            let mut p = order(&pixels, 5, o, 7);
            p.sort();
            assert_eq!(p, (0..30).collect::<Vec<u32>>(), "{o:?}");
        }
        let m = order(&pixels, 5, RayOrder::Morton, 7);
        // Pixel 0's two samples first, in pass order, then pixel 1's.
        assert_eq!(&m[..4], &[0, 15, 1, 16]);
        assert_eq!(morton(3, 5), 0b100111);
        assert_ne!(
            order(&pixels, 5, RayOrder::Random, 7),
            order(&pixels, 5, RayOrder::Random, 8)
        );
    }

    #[test]
    fn agreement_counts_hit_and_t_separately() {
        let inf = f32::INFINITY;
        let key = [1.0, 2.0, inf, 4.0, inf];
        let got = [1.0, 2.001, inf, inf, 3.0];
        let a = compare(&key, &got, 1e-4, false);
        assert_eq!((a.rays, a.same_hit, a.same_t), (5, 3, 2));
        assert_eq!(a.first_disagreement, Some(3));
        assert_eq!(compare(&key, &got, 1e-3, false).same_t, 3);
        assert_eq!(
            compare(&key, &[1.0, 1.0, inf, inf, 1.0], 0.0, true).same_t,
            3
        );
    }
}
