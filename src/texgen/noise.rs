//! Periodic noise for textures that tile: value noise on an integer
//! lattice wrapped by a period, fractal sums of it, and cellular (Worley)
//! noise. Every function is pure: the same arguments give the same bits.

/// A 64-bit hash of a few words (SplitMix64 finaliser chained).
#[inline]
pub fn hash(words: &[u64]) -> u64 {
    let mut h = 0x9E37_79B9_7F4A_7C15u64;
    for &w in words {
        h ^= w.wrapping_add(0x9E37_79B9_7F4A_7C15);
        h = (h ^ (h >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        h = (h ^ (h >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        h ^= h >> 31;
    }
    h
}

/// The top 24 bits of a hash as a number in [0, 1).
#[inline]
pub fn unit(h: u64) -> f32 {
    (h >> 40) as f32 / (1u64 << 24) as f32
}

#[inline]
fn lattice(seed: u64, i: i64, j: i64, period: (i64, i64)) -> f32 {
    let (i, j) = (i.rem_euclid(period.0), j.rem_euclid(period.1));
    unit(hash(&[seed, i as u64, j as u64]))
}

#[inline]
fn fade(t: f32) -> f32 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

/// Value noise in [0, 1] at lattice coordinates `(x, y)`, repeating every
/// `period` lattice cells along each axis.
#[inline]
pub fn value(seed: u64, x: f32, y: f32, period: (i64, i64)) -> f32 {
    let (fx, fy) = (x.floor(), y.floor());
    let (i, j) = (fx as i64, fy as i64);
    let (sx, sy) = (fade(x - fx), fade(y - fy));
    let a = lattice(seed, i, j, period);
    let b = lattice(seed, i + 1, j, period);
    let c = lattice(seed, i, j + 1, period);
    let d = lattice(seed, i + 1, j + 1, period);
    let top = a + (b - a) * sx;
    let bottom = c + (d - c) * sx;
    top + (bottom - top) * sy
}

/// Fractal sum of `octaves` octaves of value noise over a unit tile
/// (`u`, `v` in tile units), the first octave `cells` lattice cells
/// across each axis and each next twice as many: periodic in `u` and `v`
/// with period 1. In [0, 1].
pub fn fbm(seed: u64, u: f32, v: f32, cells: (u32, u32), octaves: u32) -> f32 {
    let (mut sum, mut amp, mut norm) = (0.0, 1.0, 0.0);
    for o in 0..octaves {
        let (cx, cy) = ((cells.0 as i64) << o, (cells.1 as i64) << o);
        sum += amp
            * value(
                seed.wrapping_add(o as u64),
                u * cx as f32,
                v * cy as f32,
                (cx, cy),
            );
        norm += amp;
        amp *= 0.5;
    }
    sum / norm
}

/// Cellular noise over a unit tile of `cells x cells` jittered feature
/// points, periodic with period 1: the distances (in cell units) to the
/// nearest and second-nearest point and a hash of the nearest one's cell.
pub fn worley(seed: u64, u: f32, v: f32, cells: u32) -> (f32, f32, u64) {
    let (x, y) = (u * cells as f32, v * cells as f32);
    let (cx, cy) = (x.floor() as i64, y.floor() as i64);
    let n = cells as i64;
    let (mut f1, mut f2, mut id) = (f32::MAX, f32::MAX, 0u64);
    for dj in -1..=1 {
        for di in -1..=1 {
            let (i, j) = (cx + di, cy + dj);
            let h = hash(&[seed, i.rem_euclid(n) as u64, j.rem_euclid(n) as u64]);
            let px = i as f32 + unit(h);
            let py = j as f32 + unit(h.rotate_left(24));
            let d = ((px - x).powi(2) + (py - y).powi(2)).sqrt();
            if d < f1 {
                f2 = f1;
                f1 = d;
                id = h;
            } else if d < f2 {
                f2 = d;
            }
        }
    }
    (f1, f2, id)
}
