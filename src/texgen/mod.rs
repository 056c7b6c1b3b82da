//! Textures Sylva draws itself, deterministically from a seed: leaf,
//! twig, needle-twig, grass-blade and petal atlases (RGBA, the alpha a
//! cut-out of the shapes), bark with its tangent-space normal map (both
//! from one height field), and soil, grass, rock and snow ground textures
//! that tile seamlessly.
//!
//! `sylva texture KIND -o file.png` writes one; a scene's `[[texture]]`
//! table draws one in memory at load, the same bytes, under a name that
//! material fields use in place of a file:
//!
//! ```toml
//! [[texture]]
//! name = "oak_leaves"
//! procedural = "leaf"      # leaf twig needles grass-blades petals bark bark-normal soil grass rock snow
//! size = 512               # texels per side, 16..=8192 (default 512)
//! seed = 7                 # default 0
//! cells = 2                # atlases: cells per side (default: leaf, petals 2; grass-blades 2; twig, needles 1)
//! color = [0.08, 0.2, 0.04]   # base colour, linear RGB (default per kind)
//! ```
//!
//! A texture is a pure function of (kind, size, seed, parameters): every
//! texel is computed on its own (rows in parallel), so the bytes do not
//! depend on the thread count. Atlas cells hold one shape each, its base
//! at the cell's bottom centre and its tip toward the top (`v` up), so a
//! card's UVs span one cell.

mod bark;
mod grass;
mod grass_blade;
mod leaf;
mod needle;
pub mod noise;
mod petal;
mod rock;
mod snow;
mod soil;
mod twig;

use glam::{Vec3, Vec4};
use rayon::prelude::*;

/// Smallest and largest side of a drawn texture, in texels.
pub const MIN_SIZE: u32 = 16;
pub const MAX_SIZE: u32 = 8192;
/// Most cells per side of an atlas.
pub const MAX_CELLS: u32 = 16;

/// The closed set of textures Sylva draws.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kind {
    /// One leaf per cell: pointed, with midrib, lateral veins and a petiole.
    Leaf,
    /// A twig of eight leaves per cell (a card's worth of foliage).
    Twig,
    /// A conifer twig per cell: a stem with needles on both sides.
    Needles,
    /// Tufts of tapering, curved grass blades per cell.
    GrassBlades,
    /// One flower petal per cell, veined, lighter toward its rim.
    Petals,
    /// Bark colour: furrowed ridges, tileable.
    Bark,
    /// Bark's tangent-space normal map, from the same height field.
    BarkNormal,
    Soil,
    Grass,
    Rock,
    Snow,
}

const KINDS: [(&str, Kind); 11] = [
    ("leaf", Kind::Leaf),
    ("twig", Kind::Twig),
    ("needles", Kind::Needles),
    ("grass-blades", Kind::GrassBlades),
    ("petals", Kind::Petals),
    ("bark", Kind::Bark),
    ("bark-normal", Kind::BarkNormal),
    ("soil", Kind::Soil),
    ("grass", Kind::Grass),
    ("rock", Kind::Rock),
    ("snow", Kind::Snow),
];

impl Kind {
    /// The kind of a name (`leaf`, `bark-normal`, ...).
    pub fn from_name(name: &str) -> Result<Kind, TexgenError> {
        KINDS
            .iter()
            .find(|(n, _)| *n == name)
            .map(|&(_, k)| k)
            .ok_or_else(|| TexgenError::UnknownKind {
                kind: name.to_string(),
            })
    }

    pub fn name(self) -> &'static str {
        KINDS
            .iter()
            .find(|(_, k)| *k == self)
            .map_or("?", |(n, _)| n)
    }

    /// Every kind's name, comma-separated (for help and errors).
    pub fn names() -> String {
        KINDS.map(|(n, _)| n).join(", ")
    }

    /// Atlases: RGBA with the shapes' coverage in alpha.
    pub fn is_atlas(self) -> bool {
        matches!(
            self,
            Kind::Leaf | Kind::Twig | Kind::Needles | Kind::GrassBlades | Kind::Petals
        )
    }

    /// Data, not colour: stored linear (a normal map).
    pub fn is_data(self) -> bool {
        self == Kind::BarkNormal
    }

    fn default_cells(self) -> u32 {
        match self {
            Kind::Leaf | Kind::Petals | Kind::GrassBlades => 2,
            _ => 1,
        }
    }
}

/// Why a texture cannot be drawn.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TexgenError {
    #[error("unknown texture kind \"{kind}\" (expected one of {})", Kind::names())]
    UnknownKind { kind: String },
    #[error("size {size} is outside {}..={} texels per side", MIN_SIZE, MAX_SIZE)]
    Size { size: u64 },
    #[error(
        "cells {cells} is outside 1..={}, or leaves cells under 8 texels",
        MAX_CELLS
    )]
    Cells { cells: u32 },
    #[error("\"{param}\" is not used by kind \"{kind}\"")]
    UnusedParam {
        param: &'static str,
        kind: &'static str,
    },
    #[error("color {color:?} must be three values in [0, 1]")]
    Color { color: [f32; 3] },
}

/// What to draw: everything a texture is a function of.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Params {
    pub kind: Kind,
    /// Texels per side (textures are square).
    pub size: u32,
    pub seed: u64,
    /// Atlas cells per side (atlases only; default per kind).
    pub cells: Option<u32>,
    /// Base colour, linear RGB in [0, 1] (default per kind; not for the
    /// normal map).
    pub color: Option<[f32; 3]>,
}

impl Params {
    pub fn new(kind: Kind, size: u32, seed: u64) -> Params {
        Params {
            kind,
            size,
            seed,
            cells: None,
            color: None,
        }
    }

    /// Checks sizes and parameters; nothing is allocated before this.
    pub fn validate(&self) -> Result<(), TexgenError> {
        check_size(self.size as u64)?;
        if let Some(cells) = self.cells {
            if !self.kind.is_atlas() {
                return Err(self.unused("cells"));
            }
            if cells == 0 || cells > MAX_CELLS || self.size / cells < 8 {
                return Err(TexgenError::Cells { cells });
            }
        }
        if let Some(c) = self.color {
            if self.kind.is_data() {
                return Err(self.unused("color"));
            }
            if c.iter().any(|v| !(0.0..=1.0).contains(v)) {
                return Err(TexgenError::Color { color: c });
            }
        }
        Ok(())
    }

    fn unused(&self, param: &'static str) -> TexgenError {
        TexgenError::UnusedParam {
            param,
            kind: self.kind.name(),
        }
    }

    pub fn cells(&self) -> u32 {
        self.cells.unwrap_or(self.kind.default_cells())
    }

    /// The base colour, or `default`.
    fn color_or(&self, default: [f32; 3]) -> Vec3 {
        Vec3::from(self.color.unwrap_or(default))
    }
}

/// Checks a side length before anything is allocated.
pub fn check_size(size: u64) -> Result<(), TexgenError> {
    if !(MIN_SIZE as u64..=MAX_SIZE as u64).contains(&size) {
        return Err(TexgenError::Size { size });
    }
    Ok(())
}

/// A drawn texture: 8 bits a channel, rows top to bottom, RGB (ground,
/// bark, the normal map) or RGBA (atlases). Colours are sRGB-encoded, the
/// normal map linear, alpha linear: the bytes a PNG of it holds.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub channels: u8,
    pub data: Vec<u8>,
}

/// Draws a texture.
pub fn generate(p: &Params) -> Result<Image, TexgenError> {
    generate_with_progress(p, &|_| {})
}

/// [`generate`], calling `progress(rows)` as rows are finished (from the
/// worker threads, in any order).
pub fn generate_with_progress(
    p: &Params,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Image, TexgenError> {
    p.validate()?;
    let n = p.size as usize;
    let channels = if p.kind.is_atlas() { 4 } else { 3 };
    let mut data = vec![0u8; n * n * channels];
    data.par_chunks_mut(n * channels)
        .enumerate()
        .for_each(|(y, row)| {
            for (x, px) in row.chunks_exact_mut(channels).enumerate() {
                let c = texel(p, x as u32, y as u32);
                encode(p.kind, c, px);
            }
            progress(1);
        });
    Ok(Image {
        width: p.size,
        height: p.size,
        channels: channels as u8,
        data,
    })
}

/// One texel's linear RGBA: atlases average 4 x 4 samples (soft cut-out
/// edges), the rest sample the texel's centre.
fn texel(p: &Params, x: u32, y: u32) -> Vec4 {
    let n = p.size as f32;
    let at = |fx: f32, fy: f32| {
        let (u, v) = ((x as f32 + fx) / n, 1.0 - (y as f32 + fy) / n);
        sample(p, u, v)
    };
    if !p.kind.is_atlas() {
        return at(0.5, 0.5);
    }
    let mut sum = Vec4::ZERO;
    let mut colour_weight = 0.0;
    for j in 0..4 {
        for i in 0..4 {
            let s = at((i as f32 + 0.5) / 4.0, (j as f32 + 0.5) / 4.0);
            sum += Vec4::new(s.x * s.w, s.y * s.w, s.z * s.w, s.w);
            colour_weight += s.w;
        }
    }
    // Colour averaged over the covered samples only, so that edges do not
    // darken toward the transparent background.
    let rgb = if colour_weight > 0.0 {
        sum.truncate() / colour_weight
    } else {
        Vec3::ZERO
    };
    rgb.extend(sum.w / 16.0)
}

/// The texture's value at `(u, v)` (v up, both in [0, 1), periodic for
/// the tileable kinds): linear RGB and coverage.
pub fn sample(p: &Params, u: f32, v: f32) -> Vec4 {
    match p.kind {
        Kind::Leaf => leaf::sample(p, u, v),
        Kind::Twig => twig::sample(p, u, v),
        Kind::Needles => needle::sample(p, u, v),
        Kind::GrassBlades => grass_blade::sample(p, u, v),
        Kind::Petals => petal::sample(p, u, v),
        Kind::Bark => bark::colour(p, u, v).extend(1.0),
        Kind::BarkNormal => bark::normal(p, u, v).extend(1.0),
        Kind::Soil => soil::sample(p, u, v).extend(1.0),
        Kind::Grass => grass::sample(p, u, v).extend(1.0),
        Kind::Rock => rock::sample(p, u, v).extend(1.0),
        Kind::Snow => snow::sample(p, u, v).extend(1.0),
    }
}

/// 8-bit bytes of one texel: sRGB colour (linear for data), linear alpha.
fn encode(kind: Kind, c: Vec4, out: &mut [u8]) {
    let q = |x: f32| (x.clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
    for (k, o) in out.iter_mut().take(3).enumerate() {
        let lin = c[k].clamp(0.0, 1.0);
        *o = if kind.is_data() {
            q(lin)
        } else {
            q(crate::output::png::srgb_encode(lin))
        };
    }
    if out.len() == 4 {
        out[3] = q(c.w);
    }
}

/// An atlas cell: its index (row-major from the top left), and `(u, v)`
/// within it, both in [0, 1), v up.
fn cell(p: &Params, u: f32, v: f32) -> (u32, f32, f32) {
    let n = p.cells();
    let (fu, fv) = (
        u.clamp(0.0, 0.999_999) * n as f32,
        v.clamp(0.0, 0.999_999) * n as f32,
    );
    let (cx, cy) = (fu.floor(), fv.floor());
    let row_from_top = n - 1 - cy as u32;
    (row_from_top * n + cx as u32, fu - cx, fv - cy)
}

/// A per-cell (or per-shape) random number in [0, 1).
fn cell_random(p: &Params, cell: u32, salt: u64) -> f32 {
    noise::unit(noise::hash(&[p.seed, cell as u64, salt]))
}

/// Smooth step from 0 at `a` to 1 at `b`.
fn smoothstep(a: f32, b: f32, x: f32) -> f32 {
    let t = ((x - a) / (b - a)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

#[cfg(test)]
mod tests;
