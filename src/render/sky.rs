//! The sky: radiance arriving from infinitely far away, and how to sample it.
//!
//! World space is y-up. Radiance is linear sRGB in W/(m^2 sr), on the same
//! scale as the sun's irradiance in W/m^2 (a white sun of 1000 W/m^2 has
//! luminance-channel irradiance 1000, i.e. ~100 klx: we convert photometric
//! to radiometric units with the luminous efficacy of daylight,
//! [`DAYLIGHT_EFFICACY`] = 100 lm/W).
//!
//! Three kinds:
//!
//! * **constant**: one radiance in every direction, sampled uniformly over
//!   the sphere.
//! * **preetham**: the analytic clear sky of Preetham, Shirley and Smits,
//!   "A Practical Analytic Model for Daylight" (SIGGRAPH 1999): the Perez
//!   luminance distribution for Y, x and y, driven by the turbidity and the
//!   sun direction, converted xyY -> XYZ -> linear sRGB. The sun disk itself
//!   is not part of the sky (it is the separate sun light). With turbidity 3
//!   and the sun 45 degrees up, the sky gives a horizontal plane about
//!   290 W/m^2 (zenith radiance ~ (46, 74, 144)), against the sun's
//!   1000 W/m^2: a diffuse/direct ratio of 0.29, at the bright end of clear
//!   days (measured 0.1-0.3; Preetham's fit is known to run bright). Use
//!   `strength` to dim it; turbidity 8 doubles the diffuse light. The model
//!   is fit for the sun above the horizon; a lower sun is clamped to the
//!   horizon. Below the horizon the sky returns a constant: the radiance of
//!   a Lambertian ground of albedo [`GROUND_ALBEDO`] lit by the sky and by a
//!   nominal white sun of [`NOMINAL_SUN_IRRADIANCE`] * `strength` (about
//!   63 W/(m^2 sr) in the example above, a little darker than the horizon),
//!   so a scene whose ground plane ends shows no dark band beyond it.
//! * **envmap**: a latitude-longitude (equirectangular) linear EXR. Pixel
//!   column u in [0, 1) is the azimuth, row v in [0, 1) the polar angle from
//!   +y (v = 0 is the zenith); the image centre looks toward -z, u = 0.75
//!   toward +x. `rotation` turns the map about +y (degrees, counter-clockwise
//!   seen from above). Lookups are nearest-texel, so sampling is exactly
//!   proportional to the map's luminance.
//!
//! Preetham and envmap skies are tabulated into an equirectangular grid of
//! luminance * sin(theta) and importance-sampled with a [`Distribution2D`];
//! the solid-angle pdf is `pdf_uv / (2 pi^2 sin theta)`.
//!
//! ```toml
//! [sky]
//! type = "preetham"        # preetham | constant | envmap; when omitted:
//!                          # envmap if `file` is given, constant if `color`
//!                          # is, else preetham
//! turbidity = 3.0          # preetham: 1.7 (very clear) .. 10 (hazy), default 3
//! strength = 1.0           # all: radiance multiplier, default 1
//!
//! # [sky]
//! # type = "constant"
//! # color = [0.5, 0.6, 0.8]  # radiance, W/(m^2 sr), default [1, 1, 1]
//!
//! # [sky]
//! # type = "envmap"
//! # file = "sky.exr"         # relative to the scene file's folder
//! # rotation = 90.0          # degrees about +y, default 0
//! ```

use crate::render::material::luminance;
use crate::render::warp::{Distribution2D, UNIFORM_SPHERE_PDF, uniform_sphere};
use glam::{Vec2, Vec3};
use serde::Deserialize;
use std::f32::consts::PI;
use std::path::{Path, PathBuf};

/// Lumens per watt used to turn Preetham's photometric output into
/// radiometric radiance (the efficacy of daylight over the solar spectrum).
pub const DAYLIGHT_EFFICACY: f32 = 100.0;

/// Albedo of the implied ground under a Preetham sky.
pub const GROUND_ALBEDO: f32 = 0.2;

/// Sun irradiance (W/m^2, normal to the sun) assumed when lighting the
/// implied ground under a Preetham sky, times the sky's `strength`.
pub const NOMINAL_SUN_IRRADIANCE: f32 = 1000.0;

/// Resolution of the tabulated Preetham sky (azimuth x polar), used only to
/// importance-sample it (its radiance is evaluated exactly). 64 x 32 keeps
/// the sampling tables at 8 KB each, in the cache beside a forest's
/// traversal: against 256 x 128, 1.06-1.07x faster renders of the issue-5
/// forest with the same noise (docs/PERFORMANCE.md).
const PREETHAM_TABLE: (usize, usize) = (64, 32);

/// Largest environment map accepted, in pixels (keeps memory bounded).
pub const MAX_ENVMAP_PIXELS: usize = 1 << 25;

/// The closed set of skies.
#[derive(Clone, Debug)]
pub enum Sky {
    Constant(ConstantSky),
    Preetham(PreethamSky),
    Environment(EnvironmentSky),
}

#[derive(Clone, Debug)]
pub struct ConstantSky {
    pub radiance: Vec3,
}

/// Tabulated importance-sampling grid shared by the Preetham and envmap
/// skies, in equirect (u, v) coordinates of the sky's own frame.
#[derive(Clone, Debug)]
struct SkyTable {
    dist: Distribution2D,
    average: Vec3,
}

impl SkyTable {
    /// `values[v * nu + u]` is the radiance at texel centre (u, v).
    fn new(values: &[Vec3], nu: usize, nv: usize) -> Self {
        let mut func = Vec::with_capacity(nu * nv);
        let mut sum = Vec3::ZERO;
        for j in 0..nv {
            let sin_t = (PI * (j as f32 + 0.5) / nv as f32).sin();
            for i in 0..nu {
                let l = values[j * nu + i];
                func.push(luminance(l) * sin_t);
                sum += l * sin_t;
            }
        }
        // Each texel spans (2 pi / nu) (pi / nv) sin(theta) steradians.
        let average = sum * (2.0 * PI * PI / (nu * nv) as f32) / (4.0 * PI);
        SkyTable {
            dist: Distribution2D::new(&func, nu, nv),
            average,
        }
    }

    /// Returns (local direction, solid-angle pdf).
    fn sample(&self, u: Vec2) -> (Vec3, f32) {
        let (uv, pdf_uv) = self.dist.sample(u);
        let dir = dir_from_uv(uv);
        let sin_t = (1.0 - dir.y * dir.y).max(0.0).sqrt();
        if sin_t <= 0.0 || pdf_uv <= 0.0 {
            return (dir, 0.0);
        }
        (dir, pdf_uv / (2.0 * PI * PI * sin_t))
    }

    fn pdf(&self, local: Vec3) -> f32 {
        let sin_t = (1.0 - local.y * local.y).max(0.0).sqrt();
        if sin_t <= 0.0 {
            return 0.0;
        }
        self.dist.pdf(uv_from_dir(local)) / (2.0 * PI * PI * sin_t)
    }
}

/// Equirect coordinates of a unit direction (see the module docs).
pub fn uv_from_dir(d: Vec3) -> Vec2 {
    let u = 0.5 + d.x.atan2(-d.z) / (2.0 * PI);
    let v = d.y.clamp(-1.0, 1.0).acos() / PI;
    Vec2::new(
        u.rem_euclid(1.0).min(1.0 - f32::EPSILON),
        v.min(1.0 - f32::EPSILON),
    )
}

/// Inverse of [`uv_from_dir`].
pub fn dir_from_uv(uv: Vec2) -> Vec3 {
    let phi = (uv.x - 0.5) * 2.0 * PI;
    let theta = uv.y * PI;
    let (st, ct) = theta.sin_cos();
    Vec3::new(st * phi.sin(), ct, -st * phi.cos())
}

/// Perez et al. 1993 sky luminance distribution coefficients A..E.
#[derive(Clone, Copy, Debug)]
struct Perez([f32; 5]);

impl Perez {
    /// F(theta, gamma) from cos(theta) (view zenith angle) and gamma (angle
    /// to the sun).
    fn f(&self, cos_theta: f32, gamma: f32) -> f32 {
        let [a, b, c, d, e] = self.0;
        let cos_g = gamma.cos();
        (1.0 + a * (b / cos_theta.max(1e-3)).exp())
            * (1.0 + c * (d * gamma).exp() + e * cos_g * cos_g)
    }
}

/// Preetham et al. 1999 analytic clear sky.
#[derive(Clone, Debug)]
pub struct PreethamSky {
    pub turbidity: f32,
    /// Unit vector toward the sun (clamped to the horizon for the model).
    pub sun_direction: Vec3,
    pub strength: f32,
    /// Radiance returned below the horizon.
    pub ground: Vec3,
    perez: [Perez; 3],
    /// Zenith value of Y (kcd/m^2), x, y divided by F(0, theta_sun).
    zenith_over_f0: [f32; 3],
    table: SkyTable,
}

impl PreethamSky {
    pub fn new(turbidity: f32, sun_direction: Vec3, strength: f32) -> Self {
        let t = turbidity;
        let mut sun = if sun_direction.is_finite() {
            sun_direction.normalize_or(Vec3::Y)
        } else {
            Vec3::Y
        };
        if sun.y < 0.0 {
            // Clamp to the horizon: the fit is only valid for a sun above it.
            sun = Vec3::new(sun.x, 0.0, sun.z).normalize_or(Vec3::X);
        }
        let theta_s = sun.y.clamp(0.0, 1.0).acos();
        let perez = [
            Perez([
                0.1787 * t - 1.4630,
                -0.3554 * t + 0.4275,
                -0.0227 * t + 5.3251,
                0.1206 * t - 2.5771,
                -0.0670 * t + 0.3703,
            ]),
            Perez([
                -0.0193 * t - 0.2592,
                -0.0665 * t + 0.0008,
                -0.0004 * t + 0.2125,
                -0.0641 * t - 0.8989,
                -0.0033 * t + 0.0452,
            ]),
            Perez([
                -0.0167 * t - 0.2608,
                -0.0950 * t + 0.0092,
                -0.0079 * t + 0.2102,
                -0.0441 * t - 1.6537,
                -0.0109 * t + 0.0529,
            ]),
        ];
        // Zenith luminance (kcd/m^2) and chromaticity (Preetham appendix A.2).
        let chi = (4.0 / 9.0 - t / 120.0) * (PI - 2.0 * theta_s);
        let y_z = ((4.0453 * t - 4.9710) * chi.tan() - 0.2155 * t + 2.4192).max(0.0);
        let (t1, t2, t3) = (theta_s, theta_s * theta_s, theta_s * theta_s * theta_s);
        let x_z = t * t * (0.00166 * t3 - 0.00375 * t2 + 0.00209 * t1)
            + t * (-0.02903 * t3 + 0.06377 * t2 - 0.03202 * t1 + 0.00394)
            + (0.11693 * t3 - 0.21196 * t2 + 0.06052 * t1 + 0.25886);
        let y_zc = t * t * (0.00275 * t3 - 0.00610 * t2 + 0.00317 * t1)
            + t * (-0.04214 * t3 + 0.08970 * t2 - 0.04153 * t1 + 0.00516)
            + (0.15346 * t3 - 0.26756 * t2 + 0.06670 * t1 + 0.26688);
        let zenith = [y_z, x_z, y_zc];
        let mut zenith_over_f0 = [0.0; 3];
        for k in 0..3 {
            zenith_over_f0[k] = zenith[k] / perez[k].f(1.0, theta_s);
        }
        let mut sky = PreethamSky {
            turbidity,
            sun_direction: sun,
            strength,
            ground: Vec3::ZERO,
            perez,
            zenith_over_f0,
            table: SkyTable::new(&[Vec3::ZERO], 1, 1),
        };
        // Tabulate the upper hemisphere, light the implied ground with it
        // and the nominal sun, then build the sampling grid over the sphere.
        let (nu, nv) = PREETHAM_TABLE;
        let mut values = vec![Vec3::ZERO; nu * nv];
        let mut irradiance = Vec3::ZERO;
        for j in 0..nv / 2 {
            for i in 0..nu {
                let d = dir_from_uv(Vec2::new(
                    (i as f32 + 0.5) / nu as f32,
                    (j as f32 + 0.5) / nv as f32,
                ));
                let l = sky.sky_radiance(d);
                values[j * nu + i] = l;
                let sin_t = (1.0 - d.y * d.y).max(0.0).sqrt();
                irradiance += l * d.y * sin_t * (2.0 * PI * PI / (nu * nv) as f32);
            }
        }
        let sun_irradiance = NOMINAL_SUN_IRRADIANCE * strength * sun.y;
        sky.ground = (irradiance + Vec3::splat(sun_irradiance)) * (GROUND_ALBEDO / PI);
        for v in values.iter_mut().skip(nu * nv / 2) {
            *v = sky.ground;
        }
        sky.table = SkyTable::new(&values, nu, nv);
        sky
    }

    /// The Perez sky above the horizon (no ground), linear sRGB.
    fn sky_radiance(&self, dir: Vec3) -> Vec3 {
        let cos_theta = dir.y.max(0.0);
        let gamma = dir.dot(self.sun_direction).clamp(-1.0, 1.0).acos();
        let big_y = self.zenith_over_f0[0] * self.perez[0].f(cos_theta, gamma);
        let x = self.zenith_over_f0[1] * self.perez[1].f(cos_theta, gamma);
        let y = self.zenith_over_f0[2] * self.perez[2].f(cos_theta, gamma);
        // kcd/m^2 -> cd/m^2 -> W/(m^2 sr).
        let lum = big_y.max(0.0) * 1000.0 / DAYLIGHT_EFFICACY * self.strength;
        xyy_to_linear_srgb(x, y, lum)
    }

    pub fn radiance(&self, dir: Vec3) -> Vec3 {
        if dir.y < 0.0 {
            self.ground
        } else {
            self.sky_radiance(dir)
        }
    }
}

/// CIE xyY to linear sRGB (D65), negative channels clipped.
pub fn xyy_to_linear_srgb(x: f32, y: f32, big_y: f32) -> Vec3 {
    if y <= 0.0 {
        return Vec3::ZERO;
    }
    let big_x = x * big_y / y;
    let big_z = (1.0 - x - y) * big_y / y;
    Vec3::new(
        3.2406 * big_x - 1.5372 * big_y - 0.4986 * big_z,
        -0.9689 * big_x + 1.8758 * big_y + 0.0415 * big_z,
        0.0557 * big_x - 0.2040 * big_y + 1.0570 * big_z,
    )
    .max(Vec3::ZERO)
}

/// Latitude-longitude environment map.
#[derive(Clone, Debug)]
pub struct EnvironmentSky {
    pub width: usize,
    pub height: usize,
    /// Row-major, already multiplied by the strength.
    pixels: Vec<Vec3>,
    /// (cos, sin) of the rotation about +y.
    rotation: (f32, f32),
    table: SkyTable,
}

impl EnvironmentSky {
    /// From linear RGB pixels, row-major, `width * height` of them.
    /// Negative or non-finite values are replaced by zero.
    pub fn new(width: usize, height: usize, pixels: Vec<Vec3>, rotation_deg: f32) -> Self {
        assert_eq!(
            pixels.len(),
            width * height,
            "pixel count must be width * height"
        );
        let pixels: Vec<Vec3> = pixels
            .into_iter()
            .map(|p| {
                if p.is_finite() {
                    p.max(Vec3::ZERO)
                } else {
                    Vec3::ZERO
                }
            })
            .collect();
        let table = SkyTable::new(&pixels, width, height);
        let (s, c) = rotation_deg.to_radians().sin_cos();
        EnvironmentSky {
            width,
            height,
            pixels,
            rotation: (c, s),
            table,
        }
    }

    /// World direction -> map direction (undo the rotation about +y).
    fn to_map(&self, d: Vec3) -> Vec3 {
        let (c, s) = self.rotation;
        Vec3::new(c * d.x - s * d.z, d.y, s * d.x + c * d.z)
    }

    fn to_world(&self, d: Vec3) -> Vec3 {
        let (c, s) = self.rotation;
        Vec3::new(c * d.x + s * d.z, d.y, -s * d.x + c * d.z)
    }

    pub fn radiance(&self, dir: Vec3) -> Vec3 {
        let uv = uv_from_dir(self.to_map(dir));
        let i = ((uv.x * self.width as f32) as usize).min(self.width - 1);
        let j = ((uv.y * self.height as f32) as usize).min(self.height - 1);
        self.pixels[j * self.width + i]
    }
}

impl Sky {
    pub fn constant(radiance: Vec3) -> Self {
        Sky::Constant(ConstantSky { radiance })
    }

    /// Radiance arriving from direction `dir` (unit, world space, pointing
    /// away from the scene toward the sky).
    pub fn radiance(&self, dir: Vec3) -> Vec3 {
        match self {
            Sky::Constant(c) => c.radiance,
            Sky::Preetham(p) => p.radiance(dir),
            Sky::Environment(e) => e.radiance(dir),
        }
    }

    /// Importance-samples a direction: (dir, radiance(dir), solid-angle pdf).
    /// A zero pdf means "no sample" (the integrator skips it).
    pub fn sample(&self, u: Vec2) -> (Vec3, Vec3, f32) {
        let (d, pdf) = self.sample_direction(u);
        (d, self.radiance(d), pdf)
    }

    /// The direction and solid-angle pdf of [`Sky::sample`] without the
    /// radiance, so that a caller can skip the sky model's evaluation when
    /// the BSDF is zero in that direction.
    #[inline]
    pub fn sample_direction(&self, u: Vec2) -> (Vec3, f32) {
        match self {
            Sky::Constant(_) => (uniform_sphere(u), UNIFORM_SPHERE_PDF),
            Sky::Preetham(p) => p.table.sample(u),
            Sky::Environment(e) => {
                let (d, pdf) = e.table.sample(u);
                (e.to_world(d), pdf)
            }
        }
    }

    /// Solid-angle pdf with which `sample` returns `dir`.
    pub fn pdf(&self, dir: Vec3) -> f32 {
        match self {
            Sky::Constant(_) => UNIFORM_SPHERE_PDF,
            Sky::Preetham(p) => p.table.pdf(dir),
            Sky::Environment(e) => e.table.pdf(e.to_map(dir)),
        }
    }

    /// Mean radiance over the whole sphere (Whitted's ambient term).
    pub fn average(&self) -> Vec3 {
        match self {
            Sky::Constant(c) => c.radiance,
            Sky::Preetham(p) => p.table.average,
            Sky::Environment(e) => e.table.average,
        }
    }
}

// ---------------------------------------------------------------------------
// Scene description

/// The `[sky]` table (see the module docs).
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SkyDesc {
    /// `None`: "envmap" if `file` is given, "constant" if `color` is, else
    /// "preetham".
    #[serde(rename = "type")]
    pub kind: Option<String>,
    pub turbidity: Option<f32>,
    #[serde(default, deserialize_with = "crate::input::exact_opt")]
    pub color: Option<[f32; 3]>,
    pub strength: Option<f32>,
    pub file: Option<String>,
    pub rotation: Option<f32>,
}

/// Why a [`SkyDesc`] does not build. Messages carry no "sky:" prefix: the
/// scene loader adds the table name and line.
#[derive(Debug, thiserror::Error)]
pub enum SkyError {
    #[error("unknown type \"{kind}\" (expected preetham, constant or envmap)")]
    UnknownType { kind: String },
    #[error("field \"{field}\" is not used by type \"{kind}\"")]
    UnusedField { field: &'static str, kind: String },
    #[error("field \"{field}\" {reason}")]
    InvalidField { field: &'static str, reason: String },
    #[error("environment map \"{}\" not found", path.display())]
    MissingFile { path: PathBuf },
    #[error("cannot read environment map \"{}\": {message}", path.display())]
    Exr { path: PathBuf, message: String },
}

impl SkyError {
    /// The offending field, so the scene loader can point at its line.
    pub fn field(&self) -> &'static str {
        match self {
            SkyError::UnknownType { .. } => "type",
            SkyError::UnusedField { field, .. } | SkyError::InvalidField { field, .. } => field,
            SkyError::MissingFile { .. } | SkyError::Exr { .. } => "file",
        }
    }
}

const SKY_TYPES: [(&str, &[&str]); 3] = [
    ("preetham", &["turbidity", "strength"]),
    ("constant", &["color", "strength"]),
    ("envmap", &["file", "strength", "rotation"]),
];

impl SkyDesc {
    /// The sky type, explicit or inferred from the fields given.
    pub fn kind(&self) -> &str {
        match &self.kind {
            Some(k) => k,
            None if self.file.is_some() => "envmap",
            None if self.color.is_some() => "constant",
            None => "preetham",
        }
    }

    /// Builds the sky. `sun_direction` points from the scene toward the sun
    /// (world, y-up; need not be normalised); relative `file`s resolve
    /// against `base_dir`.
    pub fn build(&self, sun_direction: Vec3, base_dir: &Path) -> Result<Sky, SkyError> {
        let Some((kind, allowed)) = SKY_TYPES.iter().find(|(t, _)| *t == self.kind()) else {
            return Err(SkyError::UnknownType {
                kind: self.kind().to_string(),
            });
        };
        let set = [
            ("turbidity", self.turbidity.is_some()),
            ("color", self.color.is_some()),
            ("strength", self.strength.is_some()),
            ("file", self.file.is_some()),
            ("rotation", self.rotation.is_some()),
        ];
        if let Some((field, _)) = set.iter().find(|(f, s)| *s && !allowed.contains(f)) {
            return Err(SkyError::UnusedField {
                field,
                kind: kind.to_string(),
            });
        }
        let strength = self.strength.unwrap_or(1.0);
        if !(strength.is_finite() && strength >= 0.0) {
            return Err(SkyError::InvalidField {
                field: "strength",
                reason: format!("must be finite and >= 0, got {strength}"),
            });
        }
        match *kind {
            "preetham" => {
                let t = self.turbidity.unwrap_or(3.0);
                if !(1.7..=10.0).contains(&t) {
                    return Err(SkyError::InvalidField {
                        field: "turbidity",
                        reason: format!("must be in [1.7, 10] (the model's fitted range), got {t}"),
                    });
                }
                Ok(Sky::Preetham(PreethamSky::new(t, sun_direction, strength)))
            }
            "constant" => {
                let c = self.color.unwrap_or([1.0; 3]);
                if !c.iter().all(|x| x.is_finite() && *x >= 0.0) {
                    return Err(SkyError::InvalidField {
                        field: "color",
                        reason: format!("must be finite and >= 0, got {c:?}"),
                    });
                }
                Ok(Sky::constant(Vec3::from(c) * strength))
            }
            "envmap" => {
                let Some(file) = &self.file else {
                    return Err(SkyError::InvalidField {
                        field: "file",
                        reason: "is required by type \"envmap\"".to_string(),
                    });
                };
                let rotation = self.rotation.unwrap_or(0.0);
                if !rotation.is_finite() {
                    return Err(SkyError::InvalidField {
                        field: "rotation",
                        reason: format!("must be finite, got {rotation}"),
                    });
                }
                let path = base_dir.join(file);
                if !path
                    .extension()
                    .is_some_and(|e| e.eq_ignore_ascii_case("exr"))
                {
                    return Err(SkyError::InvalidField {
                        field: "file",
                        reason: format!(
                            "{}: an environment map must be a linear EXR (.exr)",
                            path.display()
                        ),
                    });
                }
                let (w, h, mut pixels) = load_exr(&path)?;
                for p in &mut pixels {
                    *p *= strength;
                }
                Ok(Sky::Environment(EnvironmentSky::new(
                    w, h, pixels, rotation,
                )))
            }
            _ => unreachable!("SKY_TYPES and this match list the same names"),
        }
    }
}

/// Reads the first RGBA layer of an EXR as linear RGB (alpha ignored).
pub fn load_exr(path: &Path) -> Result<(usize, usize, Vec<Vec3>), SkyError> {
    if !path.is_file() {
        return Err(SkyError::MissingFile {
            path: path.to_path_buf(),
        });
    }
    // The exr crate allocates what the header declares: check it against
    // the file's size first.
    crate::output::exr::check_exr_file(path).map_err(|message| SkyError::Exr {
        path: path.to_path_buf(),
        message,
    })?;
    struct Pixels {
        width: usize,
        height: usize,
        data: Vec<Vec3>,
    }
    let image = exr::prelude::read_first_rgba_layer_from_file(
        path,
        |res, _| {
            let (width, height) = (res.width(), res.height());
            // Refuse to allocate absurd sizes; reported after reading.
            let ok = width
                .checked_mul(height)
                .is_some_and(|n| n <= MAX_ENVMAP_PIXELS);
            Pixels {
                width,
                height,
                data: if ok {
                    vec![Vec3::ZERO; width * height]
                } else {
                    Vec::new()
                },
            }
        },
        |px: &mut Pixels, pos, (r, g, b, _a): (f32, f32, f32, f32)| {
            if let Some(p) = px.data.get_mut(pos.y() * px.width + pos.x()) {
                *p = Vec3::new(r, g, b);
            }
        },
    )
    .map_err(|e| SkyError::Exr {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let px = image.layer_data.channel_data.pixels;
    if px.width == 0 || px.height == 0 {
        return Err(SkyError::Exr {
            path: path.to_path_buf(),
            message: "image is empty".to_string(),
        });
    }
    if px.data.len() != px.width * px.height {
        return Err(SkyError::Exr {
            path: path.to_path_buf(),
            message: format!(
                "{}x{} pixels exceeds the limit of {MAX_ENVMAP_PIXELS}",
                px.width, px.height
            ),
        });
    }
    Ok((px.width, px.height, px.data))
}
