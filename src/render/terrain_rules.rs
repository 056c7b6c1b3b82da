//! Terrain materials: rules over the terrain's own fields choose the
//! material of each terrain hit. A rule holds where its fields lie in
//! its ranges, fading out across a transition band broken by noise; the
//! rules are layered in file order (a rule covers what the earlier ones
//! leave), and what no rule covers keeps the terrain's `material`:
//!
//! ```toml
//! [[terrain.rule]]          # first: snow on the tops
//! material = "snow"
//! min_altitude = 2600.0     # m, the terrain's y in the file
//! max_slope = 40.0          # degrees, in [0, 90]
//! [[terrain.rule]]          # then rock where it is steep or high
//! material = "rock"
//! min_slope = 32.0
//! [[terrain.rule]]
//! material = "grass"
//! max_altitude = 2300.0
//! # also: min_moisture / max_moisture, min_density / max_density (in [0, 1])
//! ```
//!
//! With memberships `m_i` in [0, 1] (the product of a smooth ramp at each
//! bound the rule sets), rule `i` gets weight `m_i (1 - m_0) ... (1 -
//! m_{i-1})` and the terrain's own material the rest, `(1 - m_0) ... (1 -
//! m_{n-1})`: the weights sum to 1, overlapping rules go to the earlier,
//! and gaps to the terrain's material. A hit takes one material, drawn
//! with these probabilities by a hash of the hit (its triangle,
//! barycentrics and the ray's direction), as pbrt-v4's mix material
//! does: the pixel's samples average the blend, without a BSDF of BSDFs,
//! and the draw is a pure function of the hit.
//!
//! Fields at a hit: altitude and slope from the terrain mesh's
//! interpolated position and normal in the file's coordinates (so the
//! choice does not move with the render's origin), moisture and plant
//! density (the fraction of the ground under crowns) interpolated from
//! per-vertex values baked at build. Nothing is allocated per hit.

use crate::texgen::noise;

/// Most rules a terrain holds.
pub const MAX_RULES: usize = 16;

/// An interval of one field; either end may be open.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Range {
    pub min: Option<f32>,
    pub max: Option<f32>,
}

impl Range {
    pub const ANY: Range = Range {
        min: None,
        max: None,
    };

    /// 1 well inside, 0 well outside, a smooth ramp `band` wide centred
    /// on each bound (a step when `band` is 0).
    #[inline]
    pub fn membership(&self, x: f32, band: f32) -> f32 {
        let ramp = |edge: f32| {
            if band <= 0.0 {
                return if x >= edge { 1.0 } else { 0.0 };
            }
            let t = ((x - edge) / band + 0.5).clamp(0.0, 1.0);
            t * t * (3.0 - 2.0 * t)
        };
        self.min.map_or(1.0, ramp) * self.max.map_or(1.0, |m| 1.0 - ramp(m))
    }
}

/// One rule: a material where the fields lie in its ranges.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rule {
    pub material: u32,
    /// Metres.
    pub altitude: Range,
    /// Degrees from horizontal.
    pub slope: Range,
    /// [0, 1].
    pub moisture: Range,
    /// [0, 1]: the fraction of the ground under plant crowns.
    pub density: Range,
}

/// The transition: band widths per field, and the noise that breaks them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transition {
    /// Metres of altitude over which a rule fades (default 40).
    pub altitude: f32,
    /// Degrees of slope (default 6).
    pub slope: f32,
    /// Moisture and density units (default 0.1).
    pub fraction: f32,
    /// Metres: the size of the noise's largest features (default 20).
    pub noise_scale: f32,
    /// How far the noise moves a boundary, in band widths (default 1.5).
    pub noise_amount: f32,
    pub seed: u64,
}

impl Default for Transition {
    fn default() -> Self {
        Transition {
            altitude: 40.0,
            slope: 6.0,
            fraction: 0.1,
            noise_scale: 20.0,
            noise_amount: 1.5,
            seed: 0,
        }
    }
}

/// The fields at a terrain point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GroundPoint {
    /// Position in the file's coordinates (x, z for the noise).
    pub x: f32,
    pub z: f32,
    pub altitude: f32,
    pub slope: f32,
    pub moisture: f32,
    pub density: f32,
}

/// A terrain's rules and the per-vertex fields they read.
#[derive(Clone, Debug, PartialEq)]
pub struct TerrainRules {
    pub rules: Vec<Rule>,
    /// The terrain's own material: where no rule holds.
    pub fallback: u32,
    pub transition: Transition,
    /// The material index the terrain mesh's triangles carry: a hit of it
    /// is resolved by the rules.
    pub marker: u32,
    /// Per terrain-mesh vertex: moisture and plant density.
    pub fields: Vec<[f32; 2]>,
}

impl TerrainRules {
    /// The noise in [-1, 1] at `(x, z)` metres: three octaves of value
    /// noise, features `noise_scale` across.
    #[inline]
    fn noise(&self, x: f32, z: f32) -> f32 {
        let t = &self.transition;
        let s = 1.0 / t.noise_scale.max(1e-3);
        let (mut sum, mut amp) = (0.0, 0.5);
        for o in 0..3u32 {
            let f = s * (1u32 << o) as f32;
            sum += amp
                * noise::value(
                    t.seed.wrapping_add(o as u64),
                    x * f,
                    z * f,
                    (1 << 40, 1 << 40),
                );
            amp *= 0.5;
        }
        (sum / 0.875) * 2.0 - 1.0
    }

    /// The weight of each rule and, last, of the fallback, at `pt`; they
    /// sum to 1. Returns the number of weights written (rules + 1).
    pub fn weights(&self, pt: &GroundPoint, out: &mut [f32; MAX_RULES + 1]) -> usize {
        let t = &self.transition;
        let n = self.noise(pt.x, pt.z) * t.noise_amount;
        let mut rest = 1.0f32;
        for (k, r) in self.rules.iter().enumerate() {
            let m = r
                .altitude
                .membership(pt.altitude + n * t.altitude, t.altitude)
                * r.slope.membership(pt.slope + n * t.slope, t.slope)
                * r.moisture
                    .membership(pt.moisture + n * t.fraction, t.fraction)
                * r.density
                    .membership(pt.density + n * t.fraction, t.fraction);
            out[k] = m * rest;
            rest *= 1.0 - m;
        }
        out[self.rules.len()] = rest;
        self.rules.len() + 1
    }

    /// The material drawn at `pt` for a uniform number `xi` in [0, 1).
    #[inline]
    pub fn select(&self, pt: &GroundPoint, xi: f32) -> u32 {
        let mut w = [0.0f32; MAX_RULES + 1];
        let n = self.weights(pt, &mut w);
        let mut acc = 0.0;
        for (k, &wk) in w[..n - 1].iter().enumerate() {
            acc += wk;
            if xi < acc {
                return self.rules[k].material;
            }
        }
        self.fallback
    }
}

/// A uniform number in [0, 1) from a hit: its triangle, barycentrics and
/// the ray's direction (bits), so that each sample of a pixel draws anew
/// while the same ray always draws the same.
#[inline]
pub fn hit_random(prim: u32, b1: f32, b2: f32, dir: [f32; 3]) -> f32 {
    let h = noise::hash(&[
        prim as u64,
        ((b1.to_bits() as u64) << 32) | b2.to_bits() as u64,
        ((dir[0].to_bits() as u64) << 32) | dir[1].to_bits() as u64,
        dir[2].to_bits() as u64,
    ]);
    noise::unit(h)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn alpine(noise_amount: f32) -> TerrainRules {
        let r = |material, altitude, slope| Rule {
            material,
            altitude,
            slope,
            moisture: Range::ANY,
            density: Range::ANY,
        };
        TerrainRules {
            rules: vec![
                r(
                    1,
                    Range {
                        min: Some(2000.0),
                        max: None,
                    },
                    Range::ANY,
                ),
                r(
                    2,
                    Range::ANY,
                    Range {
                        min: Some(30.0),
                        max: None,
                    },
                ),
                r(
                    3,
                    Range {
                        min: None,
                        max: Some(1500.0),
                    },
                    Range {
                        min: None,
                        max: Some(30.0),
                    },
                ),
            ],
            fallback: 0,
            transition: Transition {
                noise_amount,
                ..Transition::default()
            },
            marker: 9,
            fields: Vec::new(),
        }
    }

    fn at(altitude: f32, slope: f32) -> GroundPoint {
        GroundPoint {
            x: 13.0,
            z: -7.0,
            altitude,
            slope,
            moisture: 0.5,
            density: 0.0,
        }
    }

    #[test]
    fn rules_select_by_altitude_and_slope_away_from_the_bands() {
        let t = alpine(1.5);
        for xi in [0.0, 0.3, 0.999] {
            assert_eq!(t.select(&at(1000.0, 10.0), xi), 3, "grass low and flat");
            assert_eq!(t.select(&at(1000.0, 50.0), xi), 2, "rock on steep slopes");
            assert_eq!(t.select(&at(2500.0, 10.0), xi), 1, "snow on the tops");
            assert_eq!(
                t.select(&at(2500.0, 60.0), xi),
                1,
                "snow first: earlier rules win"
            );
            assert_eq!(
                t.select(&at(1750.0, 10.0), xi),
                0,
                "no rule: the terrain's material"
            );
        }
    }

    #[test]
    fn weights_sum_to_one_and_follow_the_smooth_band() {
        let t = alpine(0.0);
        let mut w = [0.0; MAX_RULES + 1];
        for k in 0..200 {
            let pt = at(1400.0 + k as f32 * 4.0, k as f32 * 0.4);
            let n = t.weights(&pt, &mut w);
            assert_eq!(n, 4);
            let sum: f32 = w[..n].iter().sum();
            assert!((sum - 1.0).abs() < 1e-5, "{sum}");
            assert!(w[..n].iter().all(|&x| (0.0..=1.0).contains(&x)));
        }
        // At a bound, without noise, the rule holds half (a band centred on it).
        t.weights(&at(1500.0, 10.0), &mut w);
        assert!((w[2] - 0.5).abs() < 1e-5, "{:?}", &w[..4]);
        // Half a band below the snow line: no snow; half above: all snow.
        t.weights(&at(1980.0, 10.0), &mut w);
        assert_eq!(w[0], 0.0);
        t.weights(&at(2020.0, 10.0), &mut w);
        assert_eq!(w[0], 1.0);
    }

    #[test]
    fn the_noise_moves_the_boundary_from_place_to_place() {
        let t = alpine(1.5);
        let mut w = [0.0; MAX_RULES + 1];
        let snow: Vec<f32> = (0..64)
            .map(|k| {
                let mut pt = at(2000.0, 10.0);
                pt.x = k as f32 * 7.3;
                t.weights(&pt, &mut w);
                w[0]
            })
            .collect();
        let lo = snow.iter().cloned().fold(1.0, f32::min);
        let hi = snow.iter().cloned().fold(0.0, f32::max);
        assert!(lo < 0.2 && hi > 0.8, "{lo} {hi}");
    }

    #[test]
    fn draws_follow_the_weights() {
        let t = alpine(0.0);
        let pt = at(1500.0, 10.0);
        let n = 20_000;
        let grass = (0..n)
            .filter(|&k| t.select(&pt, hit_random(k, 0.25, 0.25, [0.0, -1.0, 0.5])) == 3)
            .count();
        let f = grass as f64 / n as f64;
        assert!((f - 0.5).abs() < 0.02, "{f}");
    }
}
