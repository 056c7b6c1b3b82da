//! Ecological parameters of a species: the `[species.ecology]` table.
//!
//! Every `[[species]]` entry of an ecosystem file carries one. Only the size,
//! growth rate and lifespan are required; every other field has a default
//! that suits a generic plant.
//!
//! ```toml
//! [[species]]
//! name = "oak"
//! [species.ecology]
//! max_radius = 6.0          # m, crown radius when fully grown
//! max_height = 22.0         # m, height when fully grown (height grows with radius)
//! growth_curve = "richards" # "logistic" (default), "richards" or "linear"
//! growth_rate = 0.12        # per year (k of the curve; for "linear", the fraction of max_radius a year)
//! growth_shape = 0.6        # Richards shape parameter nu (> 0); 1 is the logistic curve
//! seedling_radius = 0.1     # m, radius of a new seedling (default 5% of max_radius)
//! lifespan = 250.0          # years; each plant draws its own in [0.75, 1.25] x lifespan
//! maturity_age = 20.0       # years before it seeds (default 10% of lifespan)
//! seeds_per_year = 3.0      # seedlings a mature plant at an ideal site produces each year
//! dispersal = 15.0          # m, standard deviation of the 2D Gaussian seed shadow
//! shade_tolerance = 0.2     # 0..1: survival and growth when overtopped by a taller plant
//! mortality = 0.002         # 0..1: background probability of dying each year
//! stress_mortality = 0.05   # 0..1: extra yearly death probability at a site with suitability 0
//! altitude = [0.0, 20.0, 200.0, 400.0]  # m: trapezoid [min, optimum low, optimum high, max]
//! slope = [0.0, 0.0, 20.0, 35.0]        # degrees
//! moisture = [0.1, 0.3, 1.0, 1.0]       # 0..1 (flow accumulation or painted map)
//! variants = 4              # prototypes to draw from (default: the species' `variants`, else 1)
//! min_distance = 8.0        # m, Poisson-disk spacing in direct placement (default 1.5 x max_radius)
//! density_map = "oak_density.png"  # greyscale image over the terrain, scales direct placement
//! max_tilt = 4.0            # degrees, largest random lean of an instance
//! ground_cover = false      # true: not simulated; Poisson-disk placed in the other species' gaps
//! ```
//!
//! The suitability of a site is the product of the three response curves
//! (a missing curve is 1 everywhere). It scales growth, seed production and
//! competitive vigour, and is the probability that a seed landing there
//! establishes: where it is 0 the species never grows.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::ValidationError;

/// The growth curve a plant's radius follows towards `max_radius`.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum GrowthCurve {
    /// `dr/dt = k r (1 - r/R)`: slow start, fastest at half size.
    #[default]
    Logistic,
    /// `dr/dt = (k/nu) r (1 - (r/R)^nu)`: `nu < 1` grows early (trees), `nu > 1` late.
    Richards,
    /// `dr/dt = k R` until `R`.
    Linear,
}

/// A trapezoid response `[min, opt_lo, opt_hi, max]`: 0 outside `[min, max]`,
/// 1 on `[opt_lo, opt_hi]`, linear in between.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq)]
#[serde(transparent)]
pub struct Trapezoid(pub [f32; 4]);

impl Trapezoid {
    /// The response at `v`, in [0, 1].
    #[inline]
    pub fn eval(&self, v: f32) -> f32 {
        let [a, b, c, d] = self.0;
        if !(v >= a && v <= d) {
            0.0
        } else if v < b {
            (v - a) / (b - a)
        } else if v > c {
            (d - v) / (d - c)
        } else {
            1.0
        }
    }

    fn validate(&self, field: &str) -> Result<(), ValidationError> {
        let [a, b, c, d] = self.0;
        if self.0.iter().any(|v| !v.is_finite()) {
            return Err(ValidationError::new(
                field,
                format!("entries must be finite, got {:?}", self.0),
            ));
        }
        if !(a <= b && b <= c && c <= d) {
            return Err(ValidationError::new(
                field,
                format!(
                    "must be non-decreasing [min, opt_lo, opt_hi, max], got {:?}",
                    self.0
                ),
            ));
        }
        Ok(())
    }
}

fn default_shape() -> f32 {
    1.0
}
fn default_stress() -> f32 {
    0.05
}
fn default_tilt() -> f32 {
    5.0
}

/// Ecological parameters of one species (see the module docs for the TOML form).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SpeciesEcology {
    /// Crown radius (m) when fully grown; the competition circle.
    pub max_radius: f32,
    /// Height (m) when fully grown; height is `max_height * r / max_radius`.
    pub max_height: f32,
    /// Shape of radius growth over time.
    #[serde(default)]
    pub growth_curve: GrowthCurve,
    /// Rate `k` of the growth curve (per year).
    pub growth_rate: f32,
    /// Richards shape parameter `nu` (> 0), ignored by the other curves.
    #[serde(default = "default_shape")]
    pub growth_shape: f32,
    /// Radius (m) of a new seedling; default 5% of `max_radius`.
    #[serde(default)]
    pub seedling_radius: Option<f32>,
    /// Mean lifespan (years).
    pub lifespan: f32,
    /// Age (years) from which a plant seeds; default 10% of `lifespan`.
    #[serde(default)]
    pub maturity_age: Option<f32>,
    /// Seedlings per year of a mature plant at an ideal, unshaded site.
    #[serde(default)]
    pub seeds_per_year: f32,
    /// Standard deviation (m) of the Gaussian seed shadow; default `2 * max_radius`.
    #[serde(default)]
    pub dispersal: Option<f32>,
    /// 0..1: probability of surviving a year, and growth factor, while overtopped.
    #[serde(default)]
    pub shade_tolerance: f32,
    /// 0..1: background yearly death probability.
    #[serde(default)]
    pub mortality: f32,
    /// 0..1: extra yearly death probability at a site of suitability 0 (scaled by `1 - suitability`).
    #[serde(default = "default_stress")]
    pub stress_mortality: f32,
    /// Response to altitude (m).
    #[serde(default)]
    pub altitude: Option<Trapezoid>,
    /// Response to slope (degrees).
    #[serde(default)]
    pub slope: Option<Trapezoid>,
    /// Response to moisture (0..1).
    #[serde(default)]
    pub moisture: Option<Trapezoid>,
    /// Number of prototypes (variants) to draw from.
    #[serde(default)]
    pub variants: Option<u16>,
    /// Poisson-disk spacing (m) for direct placement; default `1.5 * max_radius`.
    #[serde(default)]
    pub min_distance: Option<f32>,
    /// Greyscale density map scaling direct placement (relative to the ecosystem file).
    #[serde(default)]
    pub density_map: Option<PathBuf>,
    /// Largest random lean (degrees) of an instance.
    #[serde(default = "default_tilt")]
    pub max_tilt: f32,
    /// Ground cover (herbs, grasses): placed after the other species by
    /// Poisson-disk sampling with `min_distance`, in their gaps (under a
    /// crown a point is kept with probability `shade_tolerance`), instead
    /// of being simulated or placed with them (`placement::ground_cover`).
    #[serde(default)]
    pub ground_cover: bool,
}

impl SpeciesEcology {
    /// A minimal species: the required fields, defaults elsewhere.
    pub fn new(max_radius: f32, max_height: f32, growth_rate: f32, lifespan: f32) -> Self {
        Self {
            max_radius,
            max_height,
            growth_curve: GrowthCurve::Logistic,
            growth_rate,
            growth_shape: 1.0,
            seedling_radius: None,
            lifespan,
            maturity_age: None,
            seeds_per_year: 0.0,
            dispersal: None,
            shade_tolerance: 0.0,
            mortality: 0.0,
            stress_mortality: default_stress(),
            altitude: None,
            slope: None,
            moisture: None,
            variants: None,
            min_distance: None,
            density_map: None,
            max_tilt: default_tilt(),
            ground_cover: false,
        }
    }

    pub fn seedling_radius(&self) -> f32 {
        self.seedling_radius.unwrap_or(0.05 * self.max_radius)
    }
    pub fn maturity_age(&self) -> f32 {
        self.maturity_age.unwrap_or(0.1 * self.lifespan)
    }
    pub fn dispersal(&self) -> f32 {
        self.dispersal.unwrap_or(2.0 * self.max_radius)
    }
    pub fn min_distance(&self) -> f32 {
        self.min_distance.unwrap_or(1.5 * self.max_radius)
    }

    /// Suitability of a site: the product of the response curves.
    #[inline]
    pub fn suitability(&self, altitude: f32, slope: f32, moisture: f32) -> f32 {
        let a = self.altitude.map_or(1.0, |t| t.eval(altitude));
        let s = self.slope.map_or(1.0, |t| t.eval(slope));
        let m = self.moisture.map_or(1.0, |t| t.eval(moisture));
        a * s * m
    }

    /// Radius after growing for `years` at rate factor `k_scale` from `r`.
    /// Closed-form solutions of the curves, so a step never overshoots.
    #[inline]
    pub fn grow(&self, r: f32, years: f32, k_scale: f32) -> f32 {
        let big_r = self.max_radius;
        let k = self.growth_rate * k_scale * years;
        if r >= big_r || k <= 0.0 {
            return r.min(big_r);
        }
        match self.growth_curve {
            GrowthCurve::Linear => (r + k * big_r).min(big_r),
            GrowthCurve::Logistic => big_r / (1.0 + (big_r / r - 1.0) * (-k).exp()),
            GrowthCurve::Richards => {
                // u = (r/R)^-nu relaxes to 1 as exp(-k t).
                let nu = self.growth_shape;
                let u = (r / big_r).powf(-nu);
                let u = 1.0 + (u - 1.0) * (-k).exp();
                big_r * u.powf(-1.0 / nu)
            }
        }
    }

    /// Checks ranges; `field` is the path of this table (e.g. `species[0].ecology`).
    pub fn validate(&self, field: &str) -> Result<(), ValidationError> {
        let f = |name: &str| format!("{field}.{name}");
        positive(&f("max_radius"), self.max_radius)?;
        positive(&f("max_height"), self.max_height)?;
        positive(&f("growth_rate"), self.growth_rate)?;
        positive(&f("growth_shape"), self.growth_shape)?;
        positive(&f("lifespan"), self.lifespan)?;
        if let Some(r) = self.seedling_radius {
            positive(&f("seedling_radius"), r)?;
            if r > self.max_radius {
                return Err(ValidationError::new(
                    f("seedling_radius"),
                    format!("{r} exceeds max_radius {}", self.max_radius),
                ));
            }
        }
        if let Some(a) = self.maturity_age {
            non_negative(&f("maturity_age"), a)?;
        }
        non_negative(&f("seeds_per_year"), self.seeds_per_year)?;
        if self.seeds_per_year > 1.0e4 {
            return Err(ValidationError::new(
                f("seeds_per_year"),
                format!(
                    "{} is more than 10000 seedlings a year",
                    self.seeds_per_year
                ),
            ));
        }
        if let Some(d) = self.dispersal {
            non_negative(&f("dispersal"), d)?;
        }
        probability(&f("shade_tolerance"), self.shade_tolerance)?;
        probability(&f("mortality"), self.mortality)?;
        probability(&f("stress_mortality"), self.stress_mortality)?;
        for (name, curve) in [
            ("altitude", &self.altitude),
            ("slope", &self.slope),
            ("moisture", &self.moisture),
        ] {
            if let Some(c) = curve {
                c.validate(&f(name))?;
            }
        }
        if self.variants == Some(0) {
            return Err(ValidationError::new(f("variants"), "must be at least 1"));
        }
        if let Some(d) = self.min_distance {
            positive(&f("min_distance"), d)?;
        }
        if !(self.max_tilt.is_finite() && (0.0..=90.0).contains(&self.max_tilt)) {
            return Err(ValidationError::new(
                f("max_tilt"),
                format!("must be in [0, 90] degrees, got {}", self.max_tilt),
            ));
        }
        Ok(())
    }
}

pub(crate) fn positive(field: &str, v: f32) -> Result<(), ValidationError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ValidationError::new(
            field,
            format!("must be positive, got {v}"),
        ))
    }
}

pub(crate) fn non_negative(field: &str, v: f32) -> Result<(), ValidationError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(ValidationError::new(
            field,
            format!("must not be negative, got {v}"),
        ))
    }
}

pub(crate) fn probability(field: &str, v: f32) -> Result<(), ValidationError> {
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(ValidationError::new(
            field,
            format!("is a probability and must lie in [0, 1], got {v}"),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trapezoid_values() {
        let t = Trapezoid([0.0, 1.0, 2.0, 4.0]);
        assert_eq!(t.eval(-0.1), 0.0);
        assert_eq!(t.eval(0.5), 0.5);
        assert_eq!(t.eval(1.5), 1.0);
        assert_eq!(t.eval(3.0), 0.5);
        assert_eq!(t.eval(4.1), 0.0);
        assert_eq!(t.eval(f32::NAN), 0.0);
        // Degenerate edges are steps, not NaN.
        assert_eq!(Trapezoid([1.0, 1.0, 1.0, 1.0]).eval(1.0), 1.0);
    }

    #[test]
    fn growth_curves_match_their_odes() {
        // Integrate each ODE with tiny Euler steps and compare with the closed form.
        for curve in [
            GrowthCurve::Logistic,
            GrowthCurve::Richards,
            GrowthCurve::Linear,
        ] {
            let mut e = SpeciesEcology::new(2.0, 10.0, 0.3, 100.0);
            e.growth_curve = curve;
            e.growth_shape = 0.5;
            let (big_r, k, nu) = (2.0f64, 0.3f64, 0.5f64);
            let mut r = 0.1f64;
            let dt = 1e-4;
            let mut t = 0.0f64;
            // Before the linear curve saturates (at 2 years: 0.1 + 0.6 * 2
            // = 1.3 of R = 2) and after (5 years).
            for until in [1.0f64, 2.0, 5.0] {
                while t < until - dt / 2.0 {
                    let dr = match curve {
                        GrowthCurve::Logistic => k * r * (1.0 - r / big_r),
                        GrowthCurve::Richards => k / nu * r * (1.0 - (r / big_r).powf(nu)),
                        GrowthCurve::Linear => k * big_r,
                    };
                    r = (r + dr * dt).min(big_r);
                    t += dt;
                }
                let closed = e.grow(0.1, until as f32, 1.0) as f64;
                assert!(
                    (closed - r).abs() < 1e-3,
                    "{curve:?} at {until} years: {closed} vs {r}"
                );
            }
        }
    }

    #[test]
    fn validation_names_fields() {
        let mut e = SpeciesEcology::new(-1.0, 10.0, 0.3, 100.0);
        let err = e.validate("species[2].ecology").unwrap_err();
        assert_eq!(err.field, "species[2].ecology.max_radius");
        e.max_radius = 1.0;
        e.shade_tolerance = 1.5;
        let err = e.validate("s").unwrap_err();
        assert_eq!(err.field, "s.shade_tolerance");
        e.shade_tolerance = 0.5;
        e.altitude = Some(Trapezoid([3.0, 2.0, 4.0, 5.0]));
        assert_eq!(e.validate("s").unwrap_err().field, "s.altitude");
    }
}
