//! The terrain: a heightfield and the maps species respond to.
//!
//! The `[terrain]` table of an ecosystem file. The terrain spans
//! `x in [-size[0]/2, size[0]/2]`, `z in [-size[1]/2, size[1]/2]` (metres, y up).
//! Its height comes from seeded fractal noise, from a 16-bit greyscale PNG, or
//! is flat when neither is given.
//!
//! ```toml
//! [terrain]
//! size = [400.0, 400.0]     # x and z extent (m)
//! resolution = 257          # height samples per side (default 257; a heightmap is resampled to it)
//! material = "soil"         # material of the terrain mesh
//! moisture_map = "wet.png"  # optional greyscale map (white = wet) instead of flow accumulation
//!
//! [terrain.noise]           # either this ...
//! seed = 7
//! kind = "fbm"              # "fbm" or "ridged"
//! octaves = 6
//! lacunarity = 2.0          # frequency factor between octaves
//! gain = 0.5                # amplitude factor between octaves
//! frequency = 0.005         # cycles per metre of the first octave
//! height = 40.0             # m: the noise's [0, 1] maps to [0, height]
//!
//! # [terrain.heightmap]     # ... or this
//! # path = "height.png"     # 16-bit greyscale PNG; row 0 is z = -size[1]/2
//! # height = 120.0          # m for white (65535)
//! ```
//!
//! Images map over the whole extent: pixel column to x, row to z.
//!
//! Derived maps, sampled on the height grid and read bilinearly:
//! * altitude: the height (m);
//! * slope: the angle (degrees) between the surface normal and up;
//! * moisture: D8 flow accumulation (each sample drains to its steepest lower
//!   neighbour), as `ln(accumulation) / ln(max accumulation)` in [0, 1], so
//!   valleys are wet and crests dry; 0.5 everywhere on a terrain with no
//!   drainage at all (flat); or the painted `moisture_map`.

use std::path::{Path, PathBuf};

use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};

use super::horizon::HorizonDesc;
use super::noise::{Fractal, NoiseKind};
use super::species::{non_negative, positive};
use super::{EcosystemError, ValidationError};
use crate::geometry::Mesh;

/// Largest `resolution`: 16.8 million samples, about 300 MB with the maps.
/// Rendered, the ground mesh then has 33.5 million triangles: `sylva info`
/// on a flat terrain of this resolution peaked at 13.6 GiB (the BLAS
/// build); 2049 takes a quarter of that.
pub const MAX_RESOLUTION: usize = 4097;

/// Peak bytes per height sample of a rendered terrain (its maps, its mesh
/// and the mesh's BLAS build): 13.6 GiB at [`MAX_RESOLUTION`].
pub const BYTES_PER_TERRAIN_SAMPLE: u64 = 870;

/// Largest `moisture_spread`, in samples of the height grid.
pub const MAX_SPREAD_CELLS: usize = 64;

fn default_resolution() -> usize {
    257
}
fn default_material() -> String {
    "terrain".to_owned()
}
fn default_octaves() -> u32 {
    6
}
fn default_lacunarity() -> f32 {
    2.0
}
fn default_gain() -> f32 {
    0.5
}

/// Procedural height: `[terrain.noise]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct NoiseDesc {
    #[serde(default)]
    pub seed: u64,
    #[serde(default)]
    pub kind: NoiseKind,
    #[serde(default = "default_octaves")]
    pub octaves: u32,
    #[serde(default = "default_lacunarity")]
    pub lacunarity: f32,
    #[serde(default = "default_gain")]
    pub gain: f32,
    /// Cycles per metre of the first octave.
    pub frequency: f32,
    /// Height (m) of the noise's maximum.
    pub height: f32,
}

impl NoiseDesc {
    /// Checks the fields; `table` names the table in errors (`terrain.noise`).
    pub fn validate(&self, table: &str) -> Result<(), ValidationError> {
        if self.octaves == 0 || self.octaves > 16 {
            return Err(ValidationError::new(
                format!("{table}.octaves"),
                format!("must be in [1, 16], got {}", self.octaves),
            ));
        }
        positive(&format!("{table}.lacunarity"), self.lacunarity)?;
        non_negative(&format!("{table}.gain"), self.gain)?;
        positive(&format!("{table}.frequency"), self.frequency)?;
        non_negative(&format!("{table}.height"), self.height)
    }
}

/// The fractal sum a `[terrain.noise]` table describes (in [0, 1]).
pub(crate) fn fractal(n: &NoiseDesc) -> Fractal {
    Fractal {
        kind: n.kind,
        seed: n.seed,
        octaves: n.octaves,
        lacunarity: n.lacunarity,
        gain: n.gain,
        frequency: n.frequency,
    }
}

/// A heightmap image: `[terrain.heightmap]`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HeightmapDesc {
    /// 16-bit greyscale PNG.
    pub path: PathBuf,
    /// Height (m) of white.
    pub height: f32,
}

/// The `[terrain]` table.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TerrainDesc {
    /// x and z extent (m).
    #[serde(deserialize_with = "crate::input::exact")]
    pub size: [f32; 2],
    /// Height samples per side.
    #[serde(default = "default_resolution")]
    pub resolution: usize,
    /// Material name of the terrain mesh.
    #[serde(default = "default_material")]
    pub material: String,
    #[serde(default)]
    pub noise: Option<NoiseDesc>,
    #[serde(default)]
    pub heightmap: Option<HeightmapDesc>,
    /// Painted moisture (greyscale, white wet) replacing flow accumulation.
    #[serde(default)]
    pub moisture_map: Option<PathBuf>,
    /// Metres the flow lines' wetness spreads to their banks (see
    /// [`Terrain::spread_moisture`]); default 0, the D8 map as it is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub moisture_spread: Option<f32>,
    /// The coarse terrain around this one, out to the horizon
    /// (`[terrain.horizon]`, see [`super::horizon`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub horizon: Option<HorizonDesc>,
    /// Metres one repeat of a texture spans on the terrain (default: the
    /// whole extent, UVs over [0, 1]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub texture_tile: Option<f32>,
    /// Material rules over altitude, slope, moisture and plant density
    /// (`[[terrain.rule]]`, see `render::terrain_rules`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub rule: Vec<TerrainRuleDesc>,
    /// The rules' transition bands (`[terrain.blend]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub blend: Option<TerrainBlendDesc>,
}

/// One `[[terrain.rule]]`: a material where every bound it sets holds.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TerrainRuleDesc {
    pub material: String,
    /// Metres (the terrain's y).
    pub min_altitude: Option<f32>,
    pub max_altitude: Option<f32>,
    /// Degrees from horizontal, in [0, 90].
    pub min_slope: Option<f32>,
    pub max_slope: Option<f32>,
    /// In [0, 1].
    pub min_moisture: Option<f32>,
    pub max_moisture: Option<f32>,
    /// The fraction of the ground under plant crowns, in [0, 1].
    pub min_density: Option<f32>,
    pub max_density: Option<f32>,
}

/// `[terrain.blend]`: how wide the rules' transitions are and how the
/// noise breaks them.
#[derive(Clone, Debug, Default, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TerrainBlendDesc {
    /// Metres of altitude (default 40).
    pub altitude: Option<f32>,
    /// Degrees of slope (default 6).
    pub slope: Option<f32>,
    /// Moisture and density units (default 0.1).
    pub fraction: Option<f32>,
    /// Metres across the noise's largest features (default 20).
    pub noise_scale: Option<f32>,
    /// How far the noise moves a boundary, in band widths (default 1.5).
    pub noise: Option<f32>,
    pub seed: Option<u64>,
}

impl TerrainDesc {
    /// A flat terrain of the given extent.
    pub fn flat(size: [f32; 2], resolution: usize) -> Self {
        Self {
            size,
            resolution,
            material: default_material(),
            noise: None,
            heightmap: None,
            moisture_map: None,
            moisture_spread: None,
            horizon: None,
            texture_tile: None,
            rule: Vec::new(),
            blend: None,
        }
    }

    pub fn validate(&self) -> Result<(), ValidationError> {
        for (i, s) in self.size.iter().enumerate() {
            if !(s.is_finite() && *s > 0.0) {
                return Err(ValidationError::new(
                    format!("terrain.size[{i}]"),
                    format!(
                        "the terrain must have a positive area, got size {:?}",
                        self.size
                    ),
                ));
            }
        }
        if self.resolution < 2 || self.resolution > MAX_RESOLUTION {
            return Err(ValidationError::new(
                "terrain.resolution",
                format!(
                    "must be in [2, {MAX_RESOLUTION}] samples per side, got {}",
                    self.resolution
                ),
            ));
        }
        let need = (self.resolution as u64).pow(2) * BYTES_PER_TERRAIN_SAMPLE;
        if let Some(limit) = crate::sys::exceeds_memory_limit(need) {
            return Err(ValidationError::new(
                "terrain.resolution",
                format!(
                    "{} samples per side may need {:.1} GB to render, more than the {:.1} GB this run may plan for (75% of the memory it may use); lower the resolution",
                    self.resolution,
                    need as f64 / 1e9,
                    limit as f64 / 1e9
                ),
            ));
        }
        if self.noise.is_some() && self.heightmap.is_some() {
            return Err(ValidationError::new(
                "terrain",
                "give either [terrain.noise] or [terrain.heightmap], not both",
            ));
        }
        if let Some(n) = &self.noise {
            n.validate("terrain.noise")?;
        }
        if let Some(s) = self.moisture_spread {
            non_negative("terrain.moisture_spread", s)?;
            let cell = self.size[0].min(self.size[1]) / (self.resolution - 1) as f32;
            if s / cell > MAX_SPREAD_CELLS as f32 {
                return Err(ValidationError::new(
                    "terrain.moisture_spread",
                    format!(
                        "{s} m is {:.0} samples of {cell:.2} m; at most {MAX_SPREAD_CELLS} samples",
                        s / cell
                    ),
                ));
            }
        }
        if let Some(h) = &self.horizon {
            h.validate(self.size)?;
        }
        if let Some(h) = &self.heightmap {
            non_negative("terrain.heightmap.height", h.height)?;
        }
        if let Some(t) = self.texture_tile {
            positive("terrain.texture_tile", t)?;
        }
        self.validate_rules()
    }

    /// `[[terrain.rule]]` and `[terrain.blend]`: bounds in their domains,
    /// no empty range, at most 16 rules, no rule after one that covers
    /// everything (it could never apply).
    fn validate_rules(&self) -> Result<(), ValidationError> {
        const MAX_RULES: usize = 16;
        if self.rule.len() > MAX_RULES {
            return Err(ValidationError::new(
                format!("terrain.rule[{MAX_RULES}]"),
                format!("at most {MAX_RULES} rules, got {}", self.rule.len()),
            ));
        }
        for (i, r) in self.rule.iter().enumerate() {
            let pairs = [
                (
                    "altitude",
                    r.min_altitude,
                    r.max_altitude,
                    f32::MIN,
                    f32::MAX,
                ),
                ("slope", r.min_slope, r.max_slope, 0.0, 90.0),
                ("moisture", r.min_moisture, r.max_moisture, 0.0, 1.0),
                ("density", r.min_density, r.max_density, 0.0, 1.0),
            ];
            for (name, lo, hi, min, max) in pairs {
                for (end, v) in [("min", lo), ("max", hi)] {
                    let Some(v) = v else { continue };
                    if !v.is_finite() || v < min || v > max {
                        let domain = if name == "altitude" {
                            "a finite number of metres".to_string()
                        } else {
                            format!("in [{min}, {max}]")
                        };
                        return Err(ValidationError::new(
                            format!("terrain.rule[{i}].{end}_{name}"),
                            format!("must be {domain}, got {v}"),
                        ));
                    }
                }
                if let (Some(lo), Some(hi)) = (lo, hi)
                    && lo >= hi
                {
                    return Err(ValidationError::new(
                        format!("terrain.rule[{i}].max_{name}"),
                        format!("the range is empty: min_{name} {lo} is not below max_{name} {hi}"),
                    ));
                }
            }
            let unbounded = pairs
                .iter()
                .all(|(_, lo, hi, ..)| lo.is_none() && hi.is_none());
            if unbounded && i + 1 < self.rule.len() {
                return Err(ValidationError::new(
                    format!("terrain.rule[{}].material", i + 1),
                    format!(
                        "rule {i} sets no bound and covers the whole terrain: the rules after it would never apply"
                    ),
                ));
            }
        }
        if let Some(b) = &self.blend {
            for (name, v) in [
                ("altitude", b.altitude),
                ("slope", b.slope),
                ("fraction", b.fraction),
                ("noise", b.noise),
            ] {
                if let Some(v) = v {
                    non_negative(&format!("terrain.blend.{name}"), v)?;
                }
            }
            if let Some(v) = b.noise_scale {
                positive("terrain.blend.noise_scale", v)?;
            }
        }
        Ok(())
    }
}

/// A greyscale image read as values in [0, 1] over the terrain extent.
#[derive(Clone, Debug, PartialEq)]
pub struct GreyMap {
    pub width: usize,
    pub height: usize,
    pub values: Vec<f32>,
}

impl GreyMap {
    /// Loads any greyscale or colour PNG (colour is converted to luma).
    pub fn load(path: &Path) -> Result<Self, EcosystemError> {
        let img = open_image(path)?;
        let luma = img.to_luma32f();
        Ok(Self {
            width: luma.width() as usize,
            height: luma.height() as usize,
            values: luma.into_raw(),
        })
    }

    /// Bilinear value at normalised coordinates `(u, v)` in [0, 1]^2.
    #[inline]
    pub fn sample(&self, u: f32, v: f32) -> f32 {
        bilinear(&self.values, self.width, self.height, u, v)
    }
}

fn open_image(path: &Path) -> Result<image::DynamicImage, EcosystemError> {
    if !path.exists() {
        return Err(EcosystemError::Image {
            path: path.to_owned(),
            reason: "file not found".into(),
        });
    }
    image::open(path).map_err(|e| EcosystemError::Image {
        path: path.to_owned(),
        reason: e.to_string(),
    })
}

/// Bilinear lookup in a `w x h` row-major grid at normalised `(u, v)`.
#[inline]
fn bilinear(values: &[f32], w: usize, h: usize, u: f32, v: f32) -> f32 {
    let fx = (u.clamp(0.0, 1.0) * (w - 1) as f32).min((w - 1) as f32);
    let fz = (v.clamp(0.0, 1.0) * (h - 1) as f32).min((h - 1) as f32);
    let (x0, z0) = (fx as usize, fz as usize);
    let (x1, z1) = ((x0 + 1).min(w - 1), (z0 + 1).min(h - 1));
    let (tx, tz) = (fx - x0 as f32, fz - z0 as f32);
    let a = values[z0 * w + x0] + tx * (values[z0 * w + x1] - values[z0 * w + x0]);
    let b = values[z1 * w + x0] + tx * (values[z1 * w + x1] - values[z1 * w + x0]);
    a + tz * (b - a)
}

/// A heightfield with its derived maps, all `n x n` samples row-major (z rows).
#[derive(Clone, Debug, PartialEq)]
pub struct Terrain {
    /// x and z extent (m); the terrain is centred on the origin.
    pub size: Vec2,
    /// Samples per side.
    pub n: usize,
    pub heights: Vec<f32>,
    /// Slope in degrees per sample.
    pub slope: Vec<f32>,
    /// Moisture in [0, 1] per sample.
    pub moisture: Vec<f32>,
    pub material: String,
}

impl Terrain {
    /// Builds the terrain; relative paths resolve against `base_dir`.
    pub fn from_desc(desc: &TerrainDesc, base_dir: &Path) -> Result<Self, EcosystemError> {
        desc.validate()?;
        let n = desc.resolution;
        let size = Vec2::from(desc.size);
        let heights = if let Some(noise) = &desc.noise {
            let f = fractal(noise);
            let mut h = vec![0.0; n * n];
            use rayon::prelude::*;
            h.par_chunks_mut(n).enumerate().for_each(|(j, row)| {
                for (i, v) in row.iter_mut().enumerate() {
                    let p = sample_pos(size, n, i, j);
                    *v = noise.height * f.eval(p.x, p.y);
                }
            });
            h
        } else if let Some(hm) = &desc.heightmap {
            let path = base_dir.join(&hm.path);
            let map = load_heightmap(&path)?;
            let mut h = vec![0.0; n * n];
            for j in 0..n {
                for i in 0..n {
                    let (u, v) = (i as f32 / (n - 1) as f32, j as f32 / (n - 1) as f32);
                    h[j * n + i] = hm.height * map.sample(u, v);
                }
            }
            h
        } else {
            vec![0.0; n * n]
        };
        let mut t = Self::from_heights(size, n, heights)?;
        t.material = desc.material.clone();
        if let Some(m) = &desc.moisture_map {
            let map = GreyMap::load(&base_dir.join(m))?;
            for j in 0..n {
                for i in 0..n {
                    let (u, v) = (i as f32 / (n - 1) as f32, j as f32 / (n - 1) as f32);
                    t.moisture[j * n + i] = map.sample(u, v);
                }
            }
        }
        if let Some(spread) = desc.moisture_spread {
            t.spread_moisture(spread);
        }
        Ok(t)
    }

    /// A terrain from `n x n` heights (row-major, rows along z), deriving
    /// slope and moisture (flow accumulation).
    pub fn from_heights(size: Vec2, n: usize, heights: Vec<f32>) -> Result<Self, EcosystemError> {
        if !(size.x.is_finite() && size.y.is_finite() && size.x > 0.0 && size.y > 0.0) {
            return Err(ValidationError::new(
                "terrain.size",
                format!("the terrain must have a positive area, got {size}"),
            )
            .into());
        }
        if !(2..=MAX_RESOLUTION).contains(&n) || heights.len() != n * n {
            return Err(ValidationError::new(
                "terrain.resolution",
                format!(
                    "need n >= 2 and n*n heights, got n = {n} and {} heights",
                    heights.len()
                ),
            )
            .into());
        }
        if let Some(i) = heights.iter().position(|h| !h.is_finite()) {
            return Err(ValidationError::new(
                "terrain.heights",
                format!("sample {i} is not finite"),
            )
            .into());
        }
        let mut t = Self {
            size,
            n,
            slope: vec![0.0; n * n],
            moisture: vec![0.0; n * n],
            heights,
            material: default_material(),
        };
        t.slope = t.slope_map();
        t.moisture = t.flow_moisture();
        Ok(t)
    }

    /// Spacing of the samples along x and z.
    pub fn spacing(&self) -> Vec2 {
        self.size / (self.n - 1) as f32
    }

    /// The lower corner `(x, z)` of the extent.
    pub fn min_corner(&self) -> Vec2 {
        -0.5 * self.size
    }

    /// Whether `(x, z)` lies on the terrain.
    #[inline]
    pub fn contains(&self, x: f32, z: f32) -> bool {
        let h = 0.5 * self.size;
        x >= -h.x && x <= h.x && z >= -h.y && z <= h.y
    }

    /// Normalised map coordinates of `(x, z)`.
    #[inline]
    pub fn uv(&self, x: f32, z: f32) -> (f32, f32) {
        (x / self.size.x + 0.5, z / self.size.y + 0.5)
    }

    #[inline]
    fn lookup(&self, map: &[f32], x: f32, z: f32) -> f32 {
        let (u, v) = self.uv(x, z);
        bilinear(map, self.n, self.n, u, v)
    }

    /// Bilinear height at `(x, z)` (clamped to the extent).
    #[inline]
    pub fn height(&self, x: f32, z: f32) -> f32 {
        self.lookup(&self.heights, x, z)
    }
    /// Bilinear slope (degrees) at `(x, z)`.
    #[inline]
    pub fn slope_at(&self, x: f32, z: f32) -> f32 {
        self.lookup(&self.slope, x, z)
    }
    /// Bilinear moisture at `(x, z)`.
    #[inline]
    pub fn moisture_at(&self, x: f32, z: f32) -> f32 {
        self.lookup(&self.moisture, x, z)
    }

    /// Height, slope and moisture at `(x, z)`, sharing one set of bilinear weights.
    #[inline]
    pub fn site(&self, x: f32, z: f32) -> [f32; 3] {
        let n = self.n;
        let (u, v) = self.uv(x, z);
        let fx = (u.clamp(0.0, 1.0) * (n - 1) as f32).min((n - 1) as f32);
        let fz = (v.clamp(0.0, 1.0) * (n - 1) as f32).min((n - 1) as f32);
        let (x0, z0) = (fx as usize, fz as usize);
        let (x1, z1) = ((x0 + 1).min(n - 1), (z0 + 1).min(n - 1));
        let (tx, tz) = (fx - x0 as f32, fz - z0 as f32);
        let (i00, i10, i01, i11) = (z0 * n + x0, z0 * n + x1, z1 * n + x0, z1 * n + x1);
        let lerp = |m: &[f32]| {
            let a = m[i00] + tx * (m[i10] - m[i00]);
            let b = m[i01] + tx * (m[i11] - m[i01]);
            a + tz * (b - a)
        };
        [lerp(&self.heights), lerp(&self.slope), lerp(&self.moisture)]
    }

    /// Unit surface normal at `(x, z)` from central differences of `height`.
    pub fn normal(&self, x: f32, z: f32) -> Vec3 {
        let d = self.spacing();
        let dhdx = (self.height(x + 0.5 * d.x, z) - self.height(x - 0.5 * d.x, z)) / d.x;
        let dhdz = (self.height(x, z + 0.5 * d.y) - self.height(x, z - 0.5 * d.y)) / d.y;
        Vec3::new(-dhdx, 1.0, -dhdz).normalize()
    }

    fn grid_gradient(&self, i: usize, j: usize) -> Vec2 {
        let n = self.n;
        let d = self.spacing();
        let h = |i: usize, j: usize| self.heights[j * n + i];
        let (i0, i1) = (i.saturating_sub(1), (i + 1).min(n - 1));
        let (j0, j1) = (j.saturating_sub(1), (j + 1).min(n - 1));
        Vec2::new(
            (h(i1, j) - h(i0, j)) / ((i1 - i0) as f32 * d.x),
            (h(i, j1) - h(i, j0)) / ((j1 - j0) as f32 * d.y),
        )
    }

    fn slope_map(&self) -> Vec<f32> {
        let n = self.n;
        (0..n * n)
            .map(|k| {
                self.grid_gradient(k % n, k / n)
                    .length()
                    .atan()
                    .to_degrees()
            })
            .collect()
    }

    /// D8 flow accumulation, normalised logarithmically to [0, 1].
    fn flow_moisture(&self) -> Vec<f32> {
        let n = self.n;
        let d = self.spacing();
        let mut order: Vec<u32> = (0..(n * n) as u32).collect();
        // Highest first; ties by index keep it deterministic.
        order.sort_unstable_by(|&a, &b| {
            self.heights[b as usize]
                .total_cmp(&self.heights[a as usize])
                .then(a.cmp(&b))
        });
        let mut acc = vec![1.0f32; n * n];
        for &k in &order {
            let k = k as usize;
            let (i, j) = ((k % n) as isize, (k / n) as isize);
            let h = self.heights[k];
            let mut best = None;
            let mut best_drop = 0.0f32;
            for dj in -1..=1isize {
                for di in -1..=1isize {
                    let (ni, nj) = (i + di, j + dj);
                    if (di == 0 && dj == 0)
                        || ni < 0
                        || nj < 0
                        || ni >= n as isize
                        || nj >= n as isize
                    {
                        continue;
                    }
                    let m = nj as usize * n + ni as usize;
                    let dist = ((di as f32 * d.x).powi(2) + (dj as f32 * d.y).powi(2)).sqrt();
                    let drop = (h - self.heights[m]) / dist;
                    if drop > best_drop {
                        best_drop = drop;
                        best = Some(m);
                    }
                }
            }
            if let Some(m) = best {
                acc[m] += acc[k];
            }
        }
        let max = acc.iter().copied().fold(1.0f32, f32::max);
        if max <= 1.0 {
            return vec![0.5; n * n];
        }
        let l = max.ln();
        acc.iter().map(|a| a.ln() / l).collect()
    }

    /// Spreads the flow lines' wetness to their banks: each sample takes
    /// the largest `m * (1 - 0.5 * distance / spread)` over the samples `m`
    /// within `spread` metres (itself included), so a stream of moisture
    /// `m` wets a strip `2 * spread` wide, falling to `m / 2` at its edges,
    /// where the one-sample-wide D8 line would host no riparian plant.
    pub fn spread_moisture(&mut self, spread: f32) {
        let (n, d) = (self.n, self.spacing());
        if spread <= 0.0 {
            return;
        }
        let kx = ((spread / d.x) as usize).min(MAX_SPREAD_CELLS) as isize;
        let kz = ((spread / d.y) as usize).min(MAX_SPREAD_CELLS) as isize;
        let src = &self.moisture;
        let mut out = vec![0.0; n * n];
        use rayon::prelude::*;
        out.par_chunks_mut(n).enumerate().for_each(|(j, row)| {
            for (i, v) in row.iter_mut().enumerate() {
                let mut best = 0.0f32;
                for dj in -kz..=kz {
                    let jj = j as isize + dj;
                    if jj < 0 || jj >= n as isize {
                        continue;
                    }
                    for di in -kx..=kx {
                        let ii = i as isize + di;
                        if ii < 0 || ii >= n as isize {
                            continue;
                        }
                        let dist = Vec2::new(di as f32 * d.x, dj as f32 * d.y).length();
                        if dist <= spread {
                            let m = src[jj as usize * n + ii as usize];
                            best = best.max(m * (1.0 - 0.5 * dist / spread));
                        }
                    }
                }
                *v = best;
            }
        });
        self.moisture = out;
    }

    /// A triangle mesh of `resolution x resolution` vertices with normals,
    /// UVs over [0, 1]^2 and counter-clockwise triangles seen from above.
    pub fn mesh(&self, resolution: usize) -> Mesh {
        self.mesh_tiled(resolution, None)
    }

    /// [`Terrain::mesh`] with UVs of one unit per `tile` metres (from the
    /// extent's minimum corner) when `tile` is given.
    pub fn mesh_tiled(&self, resolution: usize, tile: Option<f32>) -> Mesh {
        let r = resolution.max(2);
        let mut m = Mesh::new();
        m.positions.reserve(r * r);
        for j in 0..r {
            for i in 0..r {
                let p = sample_pos(self.size, r, i, j);
                m.positions.push(Vec3::new(p.x, self.height(p.x, p.y), p.y));
                m.normals.push(self.normal(p.x, p.y));
                let unit = Vec2::new(i as f32 / (r - 1) as f32, j as f32 / (r - 1) as f32);
                m.uvs.push(match tile {
                    Some(t) => unit * self.size / t,
                    None => unit,
                });
            }
        }
        for j in 0..r - 1 {
            for i in 0..r - 1 {
                let a = (j * r + i) as u32;
                let (b, c) = (a + 1, a + r as u32);
                let d = c + 1;
                m.triangles.push([a, c, b]);
                m.triangles.push([b, c, d]);
            }
        }
        m
    }
}

impl Terrain {
    /// The fraction of the ground under plant crowns at each vertex of
    /// the `resolution x resolution` mesh: 1 at a vertex inside a crown
    /// (a disc of `radius(plant)` about its position), 0 outside,
    /// averaged over each vertex's 3 x 3 neighbourhood.
    pub fn crown_cover(
        &self,
        resolution: usize,
        crowns: impl Iterator<Item = (Vec2, f32)>,
    ) -> Vec<f32> {
        let r = resolution.max(2);
        let mut covered = vec![0u8; r * r];
        let step = self.size / (r - 1) as f32;
        let corner = -0.5 * self.size;
        for (c, radius) in crowns {
            let lo = ((c - corner - Vec2::splat(radius)) / step)
                .ceil()
                .max(Vec2::ZERO);
            let hi = ((c - corner + Vec2::splat(radius)) / step)
                .floor()
                .min(Vec2::splat((r - 1) as f32));
            for j in lo.y as usize..=hi.y.max(-1.0) as usize {
                for i in lo.x as usize..=hi.x.max(-1.0) as usize {
                    if i < r && j < r && sample_pos(self.size, r, i, j).distance(c) <= radius {
                        covered[j * r + i] = 1;
                    }
                }
            }
        }
        let mut cover = vec![0.0; r * r];
        for j in 0..r {
            for i in 0..r {
                let (mut sum, mut n) = (0u32, 0u32);
                for jj in j.saturating_sub(1)..(j + 2).min(r) {
                    for ii in i.saturating_sub(1)..(i + 2).min(r) {
                        sum += covered[jj * r + ii] as u32;
                        n += 1;
                    }
                }
                cover[j * r + i] = sum as f32 / n as f32;
            }
        }
        cover
    }
}

/// World `(x, z)` of sample `(i, j)` of an `n x n` grid over `size`.
fn sample_pos(size: Vec2, n: usize, i: usize, j: usize) -> Vec2 {
    Vec2::new(
        (i as f32 / (n - 1) as f32 - 0.5) * size.x,
        (j as f32 / (n - 1) as f32 - 0.5) * size.y,
    )
}

/// Reads a 16-bit greyscale PNG as heights in [0, 1].
pub fn load_heightmap(path: &Path) -> Result<GreyMap, EcosystemError> {
    let img = open_image(path).map_err(|e| match e {
        EcosystemError::Image { path, reason } => EcosystemError::Heightmap { path, reason },
        e => e,
    })?;
    let Some(luma) = img.as_luma16() else {
        return Err(EcosystemError::Heightmap {
            path: path.to_owned(),
            reason: format!(
                "is {:?}; a heightmap must be a 16-bit greyscale PNG (8 bits give visible terraces)",
                img.color()
            ),
        });
    };
    let (w, h) = (luma.width() as usize, luma.height() as usize);
    if w < 2 || h < 2 {
        return Err(EcosystemError::Heightmap {
            path: path.to_owned(),
            reason: format!("is {w}x{h}; need at least 2x2 pixels"),
        });
    }
    Ok(GreyMap {
        width: w,
        height: h,
        values: luma.as_raw().iter().map(|&v| v as f32 / 65535.0).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(n: usize, slope: f32) -> Terrain {
        let size = Vec2::new(100.0, 50.0);
        let h = (0..n * n)
            .map(|k| sample_pos(size, n, k % n, k / n).x * slope)
            .collect();
        Terrain::from_heights(size, n, h).unwrap()
    }

    #[test]
    fn plane_height_normal_slope() {
        let t = ramp(33, 0.5);
        assert!((t.height(10.3, 4.0) - 5.15).abs() < 1e-4);
        let n = t.normal(3.0, -2.0);
        let expect = Vec3::new(-0.5, 1.0, 0.0).normalize();
        assert!((n - expect).length() < 1e-4, "{n}");
        let deg = 0.5f32.atan().to_degrees();
        assert!((t.slope_at(1.0, 1.0) - deg).abs() < 1e-3);
    }

    #[test]
    fn site_matches_single_lookups() {
        let t = ramp(17, 0.3);
        for (x, z) in [(0.3, 0.1), (-49.0, 24.9), (12.7, -3.3), (80.0, 0.0)] {
            let [h, s, m] = t.site(x, z);
            assert_eq!(h, t.height(x, z));
            assert_eq!(s, t.slope_at(x, z));
            assert_eq!(m, t.moisture_at(x, z));
        }
    }

    #[test]
    fn flow_runs_downhill() {
        // A V-shaped valley along z = 0: moisture peaks in the valley floor.
        let n = 41;
        let size = Vec2::new(40.0, 40.0);
        let h = (0..n * n)
            .map(|k| {
                let p = sample_pos(size, n, k % n, k / n);
                p.y.abs() + 0.1 * p.x
            })
            .collect();
        let t = Terrain::from_heights(size, n, h).unwrap();
        assert!(t.moisture_at(-19.0, 0.0) > 0.9);
        assert!(t.moisture_at(0.0, 15.0) < 0.3);
    }

    #[test]
    fn mesh_faces_up() {
        let t = ramp(9, 0.2);
        let m = t.mesh(5);
        assert_eq!(m.positions.len(), 25);
        assert_eq!(m.triangles.len(), 32);
        for tri in 0..m.triangles.len() {
            let [a, b, c] = m.corners(tri);
            assert!((b - a).cross(c - a).y > 0.0);
        }
        assert!((m.area() - 100.0 * 50.0 * (1.0f64 + 0.04).sqrt()).abs() < 1e-1);
    }
}
