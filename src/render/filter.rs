//! The pixel reconstruction filter, applied by filter importance sampling
//! (as pbrt-v4 does): each camera sample is offset from the pixel centre
//! with density proportional to the filter, and all samples of a pixel are
//! averaged with equal weight. Nothing is splatted into neighbouring pixels,
//! so tiles are independent and the image is deterministic.
//!
//! The filter is a separable Gaussian (sigma 0.5 pixel, radius 1.5 pixels)
//! tabulated for inversion; `box` and `tent` are offered for comparison.

use super::warp::Distribution1D;
use glam::Vec2;

#[derive(Clone, Debug)]
pub enum Filter {
    Box { radius: f32 },
    Tent { radius: f32 },
    Gaussian { radius: f32, table: Distribution1D },
}

impl Filter {
    pub fn gaussian(radius: f32, sigma: f32) -> Filter {
        let n = 64;
        let edge = (-radius * radius / (2.0 * sigma * sigma)).exp();
        let f: Vec<f32> = (0..n)
            .map(|i| {
                let x = -radius + 2.0 * radius * (i as f32 + 0.5) / n as f32;
                ((-x * x / (2.0 * sigma * sigma)).exp() - edge).max(0.0)
            })
            .collect();
        Filter::Gaussian {
            radius,
            table: Distribution1D::new(&f),
        }
    }

    pub fn by_name(name: &str) -> Option<Filter> {
        match name {
            "gaussian" => Some(Filter::gaussian(1.5, 0.5)),
            "box" => Some(Filter::Box { radius: 0.5 }),
            "tent" => Some(Filter::Tent { radius: 1.0 }),
            _ => None,
        }
    }

    /// Maps a uniform sample in the square to an offset from the pixel
    /// centre distributed like the filter.
    pub fn sample(&self, u: Vec2) -> Vec2 {
        let one = |u: f32| -> f32 {
            match self {
                Filter::Box { radius } => (2.0 * u - 1.0) * radius,
                Filter::Tent { radius } => {
                    // Inverse CDF of the tent on [-r, r].
                    if u < 0.5 {
                        radius * ((2.0 * u).sqrt() - 1.0)
                    } else {
                        radius * (1.0 - (2.0 - 2.0 * u).sqrt())
                    }
                }
                Filter::Gaussian { radius, table } => {
                    let (x, _, _) = table.sample(u);
                    (2.0 * x - 1.0) * radius
                }
            }
        };
        Vec2::new(one(u.x), one(u.y))
    }
}

impl Default for Filter {
    fn default() -> Self {
        Filter::gaussian(1.5, 0.5)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn filter_samples_are_centred_bounded_and_spread_like_the_filter() {
        // The variance of each filter's density: box r^2 / 3, tent r^2 / 6,
        // and the tabulated Gaussian (64 constant bins of exp(-x^2 / 2 s^2)
        // minus its value at the radius) integrated here bin by bin.
        let (r, s, bins) = (1.5f64, 0.5f64, 64);
        let edge = (-r * r / (2.0 * s * s)).exp();
        let w = 2.0 * r / bins as f64;
        let (mut mass, mut second) = (0.0, 0.0);
        for i in 0..bins {
            let x = -r + w * (i as f64 + 0.5);
            let f = ((-x * x / (2.0 * s * s)).exp() - edge).max(0.0);
            mass += f * w;
            second += f * w * (x * x + w * w / 12.0);
        }
        for (f, radius, variance) in [
            (Filter::default(), 1.5, second / mass),
            (Filter::Tent { radius: 1.0 }, 1.0, 1.0 / 6.0),
            (Filter::Box { radius: 0.5 }, 0.5, 0.25 / 3.0),
        ] {
            // Midpoints of 512 strata per axis (64 leave the tails short).
            let n = 512;
            let (mut mean, mut sq) = (Vec2::ZERO, Vec2::ZERO);
            for i in 0..n {
                for j in 0..n {
                    let u = Vec2::new((i as f32 + 0.5) / n as f32, (j as f32 + 0.5) / n as f32);
                    let o = f.sample(u);
                    assert!(o.abs().max_element() <= radius + 1e-5, "{f:?}: {o}");
                    mean += o;
                    sq += o * o;
                }
            }
            let k = (n * n) as f32;
            assert!((mean / k).length() < 1e-3);
            let var = sq / k;
            for v in [var.x, var.y] {
                assert!(
                    (v as f64 / variance - 1.0).abs() < 0.01,
                    "{f:?}: variance {v} against {variance}"
                );
            }
        }
    }
}
