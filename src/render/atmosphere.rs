//! Aerial perspective: the air between the camera and what it sees.
//!
//! The medium is a sum of components, each with RGB scattering and
//! absorption coefficients at a reference altitude, a density that falls
//! off exponentially with altitude (or stays constant), and a phase
//! function:
//!
//! * **Rayleigh** scattering by the air's molecules: coefficients
//!   (5.802, 13.558, 33.1) x 10^-6 per metre at sea level, scale height
//!   8 km, Rayleigh phase (Bruneton and Neyret 2008, Hillaire 2020);
//! * **Mie** scattering and absorption by aerosols: 3.996 x 10^-6 and
//!   0.444 x 10^-6 per metre at sea level, scale height 1.2 km,
//!   Henyey-Greenstein phase with g = 0.8; `visibility` sets its density
//!   from the meteorological range instead (Koschmieder: extinction
//!   3.912 / range at 550 nm);
//! * **fog**: a homogeneous (or exponential, with `fog_height`) haze of
//!   given extinction and single-scattering albedo.
//!
//! Altitude is the world's `y` plus `altitude`, in metres, taken in f64 from
//! the file's coordinates, so the medium does not move when the render's
//! origin does. Along a ray the optical depth of every component has a
//! closed form, so transmittance is exact (no ray marching) and free
//! flights are sampled by inverting it: each component's flight is drawn
//! analytically and the nearest wins, which samples their sum exactly.
//! Colour is handled as in pbrt-v4's chromatic media: one channel chosen
//! uniformly drives the sampling, and the estimate is divided by the
//! average of the three channels' densities (one-sample spectral MIS).
//!
//! **What the medium covers.** Segments that end on a surface cross the
//! medium; rays that leave the scene see the sky model unchanged, since a
//! sky model (Preetham's, a captured environment) already is the light of
//! the whole atmosphere along that direction, and the sun's irradiance is
//! the one measured at the ground. So near objects keep their contrast,
//! distant forests fade toward the colour of the lit air, and the sky is
//! not counted twice. The path tracer scatters, with next-event estimation
//! through the medium (shadowed shafts of light) and multiple scattering;
//! the Whitted tracer attenuates every segment and adds the single
//! scattering of the sun and of the sky's average radiance, without
//! shadows in the air.
//!
//! # Scene file
//!
//! ```toml
//! [atmosphere]
//! altitude = 600.0        # metres above sea level of the file's y = 0
//! visibility = 20000.0    # metres (optional; else the sea-level aerosols)
//! rayleigh = 1.0          # multiplier on the molecular density
//! mie = 1.0               # multiplier on the aerosol density
//! mie_g = 0.8             # aerosol phase asymmetry, -1 < g < 1
//! fog = 0.0               # extinction of a ground fog, per metre
//! fog_albedo = 0.9        # its single-scattering albedo
//! fog_height = 50.0       # its scale height in metres (omit: homogeneous)
//! fog_g = 0.0             # its phase asymmetry
//! ```
//!
//! `type = "fog"` keeps only the fog (no air), for studio-like haze.

use std::f32::consts::PI;

use glam::{DVec3, Vec3};
use serde::Deserialize;

use super::warp::Frame;

/// Rayleigh scattering at sea level, per metre (RGB at 680, 550, 440 nm).
pub const RAYLEIGH_SEA_LEVEL: Vec3 = Vec3::new(5.802e-6, 13.558e-6, 33.1e-6);
/// Rayleigh scale height, metres.
pub const RAYLEIGH_HEIGHT: f64 = 8000.0;
/// Aerosol scattering and absorption at sea level, per metre.
pub const MIE_SCATTERING: f32 = 3.996e-6;
pub const MIE_ABSORPTION: f32 = 0.444e-6;
/// Aerosol scale height, metres.
pub const MIE_HEIGHT: f64 = 1200.0;

/// How a component scatters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Phase {
    Rayleigh,
    /// Henyey-Greenstein with asymmetry `g`.
    HenyeyGreenstein(f32),
}

impl Phase {
    /// Density per steradian at the cosine `mu` between the light's and the
    /// scattered light's directions of travel.
    pub fn eval(self, mu: f32) -> f32 {
        match self {
            Phase::Rayleigh => 3.0 / (16.0 * PI) * (1.0 + mu * mu),
            Phase::HenyeyGreenstein(g) => {
                let d = (1.0 + g * g - 2.0 * g * mu).max(1e-12);
                (1.0 - g * g) / (4.0 * PI * d * d.sqrt())
            }
        }
    }

    /// A cosine `mu` drawn with density `eval(mu) * 2 pi`.
    pub fn sample_mu(self, u: f32) -> f32 {
        match self {
            Phase::Rayleigh => {
                // The CDF's inverse: mu^3 + 3 mu + (4 - 8u) = 0 (Cardano).
                let a = 4.0 * u - 2.0;
                let b = (a * a + 1.0).sqrt();
                ((a + b).cbrt() + (a - b).cbrt()).clamp(-1.0, 1.0)
            }
            Phase::HenyeyGreenstein(g) if g.abs() < 1e-3 => 1.0 - 2.0 * u,
            Phase::HenyeyGreenstein(g) => {
                let s = (1.0 - g * g) / (1.0 - g + 2.0 * g * u);
                ((1.0 + g * g - s * s) / (2.0 * g)).clamp(-1.0, 1.0)
            }
        }
    }
}

/// One constituent of the medium.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Component {
    /// Scattering and absorption per metre at `base` altitude.
    pub scattering: Vec3,
    pub absorption: Vec3,
    /// Altitude (metres) where the coefficients hold.
    pub base: f64,
    /// Metres over which the density falls by e; infinite: homogeneous.
    pub scale_height: f64,
    pub phase: Phase,
}

impl Component {
    fn extinction(&self) -> Vec3 {
        self.scattering + self.absorption
    }

    /// Density relative to `base` at altitude `h`.
    fn density(&self, h: f64) -> f64 {
        if self.scale_height.is_finite() {
            (-(h - self.base) / self.scale_height).exp()
        } else {
            1.0
        }
    }

    /// Integral of the relative density over `[0, t]` of a ray that starts
    /// at altitude `h0` and climbs `dy` metres per metre.
    fn column(&self, h0: f64, dy: f64, t: f64) -> f64 {
        let rho0 = self.density(h0);
        if !self.scale_height.is_finite() {
            return rho0 * t;
        }
        let x = dy * t / self.scale_height;
        let phi = if x.abs() < 1e-7 {
            1.0 - 0.5 * x
        } else {
            -(-x).exp_m1() / x
        };
        (rho0 * t * phi).min(1e30)
    }

    /// The distance at which the column reaches `q`, or infinity when it
    /// never does (a ray climbing out of a thinning component).
    fn distance_to_column(&self, h0: f64, dy: f64, q: f64) -> f64 {
        let rho0 = self.density(h0);
        if rho0 <= 0.0 {
            return f64::INFINITY;
        }
        let k = if self.scale_height.is_finite() {
            dy / self.scale_height
        } else {
            0.0
        };
        if k.abs() < 1e-12 {
            return q / rho0;
        }
        let a = q * k / rho0;
        if a >= 1.0 {
            return f64::INFINITY;
        }
        -(-a).ln_1p() / k
    }
}

/// The medium of a scene, in the render's frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Atmosphere {
    pub components: Vec<Component>,
    /// Altitude of the render frame's `y = 0`.
    pub altitude_of_origin: f64,
}

/// Where a free flight along a segment ended.
#[derive(Clone, Copy, Debug)]
pub enum Flight {
    /// Scattered at distance `t`; multiply the path's throughput by `weight`.
    Scattered { t: f32, weight: Vec3 },
    /// Reached the segment's end; multiply by `weight`.
    Passed { weight: Vec3 },
}

/// Sums over components at one point.
#[derive(Clone, Copy, Debug)]
pub struct MediumPoint {
    pub scattering: Vec3,
    pub extinction: Vec3,
    altitude: f64,
}

impl Atmosphere {
    fn altitude(&self, y: f32) -> f64 {
        self.altitude_of_origin + y as f64
    }

    /// Optical depth per channel along `origin + s d`, `s` in `[0, t]`
    /// (`d` need not be unit length; `t` is in its units).
    pub fn optical_depth(&self, origin: Vec3, d: Vec3, t: f32) -> Vec3 {
        let len = d.length() as f64;
        if !(t > 0.0) || len == 0.0 {
            return Vec3::ZERO;
        }
        let (h0, dy, dist) = (self.altitude(origin.y), d.y as f64 / len, t as f64 * len);
        let mut tau = DVec3::ZERO;
        for c in &self.components {
            let column = c.column(h0, dy, dist);
            tau += c.extinction().as_dvec3() * column;
        }
        tau.as_vec3()
    }

    /// Transmittance `exp(-optical depth)` per channel.
    pub fn transmittance(&self, origin: Vec3, d: Vec3, t: f32) -> Vec3 {
        let tau = self.optical_depth(origin, d, t);
        Vec3::new((-tau.x).exp(), (-tau.y).exp(), (-tau.z).exp())
    }

    /// The coefficients at point `p`.
    pub fn at(&self, p: Vec3) -> MediumPoint {
        let h = self.altitude(p.y);
        let (mut s, mut e) = (DVec3::ZERO, DVec3::ZERO);
        for c in &self.components {
            let rho = c.density(h);
            s += c.scattering.as_dvec3() * rho;
            e += c.extinction().as_dvec3() * rho;
        }
        MediumPoint {
            scattering: s.as_vec3(),
            extinction: e.as_vec3(),
            altitude: h,
        }
    }

    /// A free flight along the unit direction `d` from `origin`, over a
    /// segment of length `t_end` (finite: see the module docs). `u_channel`
    /// picks the channel that drives the sampling; `u` holds one number per
    /// component (at most [`MAX_COMPONENTS`]).
    pub fn sample_flight(
        &self,
        origin: Vec3,
        d: Vec3,
        t_end: f32,
        u_channel: f32,
        u: &[f32],
    ) -> Flight {
        let channel = ((u_channel * 3.0) as usize).min(2);
        let (h0, dy) = (self.altitude(origin.y), d.y as f64);
        let mut t = f64::INFINITY;
        for (c, &uc) in self.components.iter().zip(u) {
            let sigma = c.extinction()[channel] as f64;
            if sigma <= 0.0 {
                continue;
            }
            let q = -(1.0 - uc as f64).ln() / sigma;
            t = t.min(c.distance_to_column(h0, dy, q));
        }
        if t < t_end as f64 {
            let t = t as f32;
            let tr = self.transmittance(origin, d, t);
            let m = self.at(origin + t * d);
            let pdf = (m.extinction * tr).dot(Vec3::ONE) / 3.0;
            if pdf > 0.0 {
                return Flight::Scattered {
                    t,
                    weight: tr * m.scattering / pdf,
                };
            }
        }
        let tr = self.transmittance(origin, d, t_end);
        let p = tr.dot(Vec3::ONE) / 3.0;
        Flight::Passed {
            weight: if p > 0.0 { tr / p } else { Vec3::ZERO },
        }
    }

    /// The phase function at `m` for light arriving from `wi` (unit, toward
    /// where it comes from) and leaving along `-dir` (`dir`: the direction
    /// the path travelled to reach `m`): value per channel, and the density
    /// with which [`Atmosphere::sample_phase`] draws `wi`.
    pub fn phase(&self, m: &MediumPoint, dir: Vec3, wi: Vec3) -> (Vec3, f32) {
        let mu = wi.dot(dir);
        let (mut f, mut pdf) = (Vec3::ZERO, 0.0);
        let weights = self.phase_choice(m);
        for (c, w) in self.components.iter().zip(weights) {
            let p = c.phase.eval(mu);
            f += c.scattering * c.density(m.altitude) as f32 * p;
            pdf += w * p;
        }
        let f = Vec3::new(
            ratio(f.x, m.scattering.x),
            ratio(f.y, m.scattering.y),
            ratio(f.z, m.scattering.z),
        );
        (f, pdf)
    }

    /// A direction `wi` drawn from the phase functions' mixture at `m`.
    pub fn sample_phase(&self, m: &MediumPoint, dir: Vec3, u_choice: f32, u: glam::Vec2) -> Vec3 {
        let weights = self.phase_choice(m);
        let mut k = 0;
        let mut acc = 0.0;
        for (i, w) in weights.iter().enumerate().take(self.components.len()) {
            acc += w;
            k = i;
            if u_choice < acc {
                break;
            }
        }
        let mu = self.components[k].phase.sample_mu(u.x);
        let sin = (1.0 - mu * mu).max(0.0).sqrt();
        let phi = 2.0 * PI * u.y;
        Frame::from_z(dir).to_world(Vec3::new(sin * phi.cos(), sin * phi.sin(), mu))
    }

    /// Probability of choosing each component's phase: by the luminance of
    /// its scattering at `m`.
    fn phase_choice(&self, m: &MediumPoint) -> [f32; MAX_COMPONENTS] {
        let mut w = [0.0f32; MAX_COMPONENTS];
        let mut sum = 0.0;
        for (wk, c) in w.iter_mut().zip(&self.components) {
            *wk = (c.scattering * c.density(m.altitude) as f32).dot(Vec3::ONE);
            sum += *wk;
        }
        for wk in &mut w {
            *wk = if sum > 0.0 { *wk / sum } else { 0.0 };
        }
        w
    }

    /// Single scattering along a segment of length `t_end` (unit `d`) of a
    /// distant light of irradiance `irradiance` from `to_light` and of an
    /// ambient radiance `ambient` from every direction, without shadows in
    /// the air: the Whitted tracer's in-scattering. 16-point Gauss-Legendre
    /// quadrature over the segment; the integrand is smooth.
    pub fn single_scattering(
        &self,
        origin: Vec3,
        d: Vec3,
        t_end: f32,
        distant: &[(Vec3, Vec3)],
        ambient: Vec3,
    ) -> Vec3 {
        let mut sum = Vec3::ZERO;
        let half = 0.5 * t_end;
        for (x, w) in GAUSS_LEGENDRE_16 {
            let t = half * (1.0 + x);
            let p = origin + t * d;
            let m = self.at(p);
            let mut l = ambient * m.scattering;
            for &(to_light, irradiance) in distant {
                let (f, _) = self.phase(&m, d, to_light);
                l += f * m.scattering * irradiance;
            }
            sum += w * self.transmittance(origin, d, t) * l;
        }
        sum * half
    }
}

/// Most components a medium holds (air's two and a fog).
pub const MAX_COMPONENTS: usize = 3;

fn ratio(a: f32, b: f32) -> f32 {
    if b > 0.0 { a / b } else { 0.0 }
}

/// Nodes and weights of 16-point Gauss-Legendre quadrature on [-1, 1].
const GAUSS_LEGENDRE_16: [(f32, f32); 16] = [
    (-0.989_400_9, 0.027_152_46),
    (-0.944_575_0, 0.062_253_52),
    (-0.865_631_2, 0.095_158_51),
    (-0.755_404_4, 0.124_628_97),
    (-0.617_876_2, 0.149_595_99),
    (-0.458_016_8, 0.169_156_52),
    (-0.281_603_6, 0.182_603_42),
    (-0.095_012_51, 0.189_450_61),
    (0.095_012_51, 0.189_450_61),
    (0.281_603_6, 0.182_603_42),
    (0.458_016_8, 0.169_156_52),
    (0.617_876_2, 0.149_595_99),
    (0.755_404_4, 0.124_628_97),
    (0.865_631_2, 0.095_158_51),
    (0.944_575_0, 0.062_253_52),
    (0.989_400_9, 0.027_152_46),
];

// ---------------------------------------------------------------------------
// Scene description

/// The `[atmosphere]` table (see the module docs).
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AtmosphereDesc {
    /// "earth" (default: air and aerosols, plus any fog) or "fog".
    #[serde(rename = "type")]
    pub kind: Option<String>,
    pub altitude: Option<f64>,
    pub visibility: Option<f64>,
    pub rayleigh: Option<f32>,
    pub mie: Option<f32>,
    pub mie_g: Option<f32>,
    pub fog: Option<f32>,
    pub fog_albedo: Option<f32>,
    pub fog_height: Option<f64>,
    pub fog_g: Option<f32>,
}

/// Why an [`AtmosphereDesc`] does not build. Messages carry no table
/// prefix: the scene loader adds the table name and line.
#[derive(Debug, thiserror::Error)]
pub enum AtmosphereError {
    #[error("field \"type\" = \"{0}\" is not a medium (expected earth or fog)")]
    UnknownType(String),
    #[error("field \"{field}\" {reason}")]
    InvalidField { field: &'static str, reason: String },
}

impl AtmosphereError {
    /// The offending field, so the scene loader can point at its line.
    pub fn field(&self) -> &'static str {
        match self {
            AtmosphereError::UnknownType(_) => "type",
            AtmosphereError::InvalidField { field, .. } => field,
        }
    }
}

fn invalid(field: &'static str, reason: &str) -> AtmosphereError {
    AtmosphereError::InvalidField {
        field,
        reason: reason.to_string(),
    }
}

/// `Some(v)` checked to lie in `range`, or the default.
fn field_in<T: PartialOrd + Copy + std::fmt::Display>(
    v: Option<T>,
    default: T,
    field: &'static str,
    ok: impl Fn(T) -> bool,
    expected: &str,
) -> Result<T, AtmosphereError> {
    match v {
        None => Ok(default),
        Some(x) if ok(x) => Ok(x),
        Some(x) => Err(invalid(field, &format!("= {x} must be {expected}"))),
    }
}

impl AtmosphereDesc {
    /// The medium, with the render frame's `y = 0` at the file's
    /// `origin_y`.
    pub fn build(&self, origin_y: f64) -> Result<Atmosphere, AtmosphereError> {
        let air = match self.kind.as_deref().unwrap_or("earth") {
            "earth" => true,
            "fog" => false,
            other => return Err(AtmosphereError::UnknownType(other.to_string())),
        };
        if !air {
            for (field, set) in [
                ("visibility", self.visibility.is_some()),
                ("rayleigh", self.rayleigh.is_some()),
                ("mie", self.mie.is_some()),
                ("mie_g", self.mie_g.is_some()),
            ] {
                if set {
                    return Err(invalid(field, "is not used by type \"fog\""));
                }
            }
        }
        let altitude = field_in(
            self.altitude,
            0.0,
            "altitude",
            |a: f64| a.is_finite() && a.abs() <= 1e5,
            "finite, within 100 km",
        )?;
        let mut components = Vec::with_capacity(MAX_COMPONENTS);
        if air {
            components.extend(self.air()?);
        }
        if let Some(fog) = self.fog_component(altitude)? {
            components.push(fog);
        }
        if components.is_empty() {
            return Err(invalid(
                "fog",
                "is needed by type \"fog\" (extinction per metre, > 0)",
            ));
        }
        Ok(Atmosphere {
            components,
            altitude_of_origin: altitude + origin_y,
        })
    }

    fn air(&self) -> Result<[Component; 2], AtmosphereError> {
        let unit = |v: f32| v.is_finite() && (0.0..=1000.0).contains(&v);
        let rayleigh = field_in(self.rayleigh, 1.0, "rayleigh", unit, "in 0..=1000")?;
        let g = field_in(
            self.mie_g,
            0.8,
            "mie_g",
            |g: f32| g.abs() < 1.0,
            "in (-1, 1)",
        )?;
        let mut mie = field_in(self.mie, 1.0, "mie", unit, "in 0..=1000")?;
        if let Some(v) = self.visibility {
            if self.mie.is_some() {
                return Err(invalid(
                    "visibility",
                    "and \"mie\" both set the aerosols' density: give one",
                ));
            }
            if !(v.is_finite() && (10.0..=1e6).contains(&v)) {
                return Err(invalid(
                    "visibility",
                    &format!("= {v} must be in 10..=1000000 metres"),
                ));
            }
            // Koschmieder at 550 nm, less the air's own share.
            let total = 3.912 / v as f32;
            let aerosol = total - RAYLEIGH_SEA_LEVEL.y * rayleigh;
            if aerosol <= 0.0 {
                return Err(invalid(
                    "visibility",
                    &format!(
                        "= {v} m is clearer than the air alone allows (at most {:.0} m)",
                        3.912 / (RAYLEIGH_SEA_LEVEL.y * rayleigh)
                    ),
                ));
            }
            mie = aerosol / (MIE_SCATTERING + MIE_ABSORPTION);
        }
        Ok([
            Component {
                scattering: RAYLEIGH_SEA_LEVEL * rayleigh,
                absorption: Vec3::ZERO,
                base: 0.0,
                scale_height: RAYLEIGH_HEIGHT,
                phase: Phase::Rayleigh,
            },
            Component {
                scattering: Vec3::splat(MIE_SCATTERING * mie),
                absorption: Vec3::splat(MIE_ABSORPTION * mie),
                base: 0.0,
                scale_height: MIE_HEIGHT,
                phase: Phase::HenyeyGreenstein(g),
            },
        ])
    }

    /// The fog, whose `fog` extinction holds at the file's `y = 0`
    /// (altitude `base`).
    fn fog_component(&self, base: f64) -> Result<Option<Component>, AtmosphereError> {
        let density = field_in(
            self.fog,
            0.0,
            "fog",
            |f: f32| f.is_finite() && (0.0..=100.0).contains(&f),
            "in 0..=100 per metre",
        )?;
        let albedo = field_in(
            self.fog_albedo,
            0.9,
            "fog_albedo",
            |a: f32| (0.0..=1.0).contains(&a),
            "in 0..=1",
        )?;
        let height = field_in(
            self.fog_height,
            f64::INFINITY,
            "fog_height",
            |h: f64| h > 0.0 && !h.is_nan(),
            "> 0 metres",
        )?;
        let g = field_in(
            self.fog_g,
            0.0,
            "fog_g",
            |g: f32| g.abs() < 1.0,
            "in (-1, 1)",
        )?;
        if density == 0.0 {
            for (field, set) in [
                ("fog_albedo", self.fog_albedo.is_some()),
                ("fog_height", self.fog_height.is_some()),
                ("fog_g", self.fog_g.is_some()),
            ] {
                if set {
                    return Err(invalid(field, "needs \"fog\" (its extinction per metre)"));
                }
            }
            return Ok(None);
        }
        Ok(Some(Component {
            scattering: Vec3::splat(density * albedo),
            absorption: Vec3::splat(density * (1.0 - albedo)),
            base,
            scale_height: height,
            phase: Phase::HenyeyGreenstein(g),
        }))
    }
}
