//! The horizon: a coarse terrain around the detailed one, out to where the
//! land meets the sky.
//!
//! The detailed terrain (`[terrain]`) is where plants grow, a few hundred
//! metres to a few kilometres across; beyond its border the world would
//! end at an edge. `[terrain.horizon]` surrounds it with a much larger,
//! low-resolution heightfield whose relief grows with the distance from
//! the border, so mountains rise behind the forest:
//!
//! ```toml
//! [terrain.horizon]
//! size = [40000.0, 40000.0]  # x and z extent (m), centred like [terrain]; required
//! resolution = 513           # samples per side, 3..4097 (default 513)
//! rise = 4000.0              # m from the border over which the relief grows to its full height
//!                            # (default a quarter of the smaller extent)
//! [terrain.horizon.noise]    # the relief added beyond the border: the fields of [terrain.noise]
//! kind = "ridged"
//! frequency = 0.00025
//! height = 2200.0
//! ```
//!
//! **Heights.** At a point `d` metres outside the detailed extent the
//! horizon's height is the detailed terrain continued (its own noise
//! evaluated there; a heightmap or flat terrain extended from its nearest
//! border sample) plus `smoothstep(d / rise)` times the horizon's noise.
//! Inside the extent it is the detailed terrain itself, which only the
//! horizon's slope and flow accumulation read.
//!
//! **The seam.** The horizon's grid cells that come within half a cell of
//! the detailed extent are left out (the hole), and the ring between the
//! hole's edge and the detailed terrain's border is closed by a strip of
//! triangles whose inner corners *are* the detailed mesh's border vertices
//! (the same indices in one mesh): heights agree along the border exactly,
//! there is no gap, and no horizon triangle lies over the detailed terrain.
//! Each side of the ring is zipped in order along the side, so the strip's
//! triangles never overlap one another.
//!
//! The horizon is part of the terrain prototype (one mesh, one material):
//! `[[terrain.rule]]` colours it as it colours the detailed terrain, from
//! its own altitude, slope and flow-accumulation moisture, so rock and
//! snow show on the far mountains. No plant grows on it.

use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};

use super::noise::Fractal;
use super::species::positive;
use super::terrain::{MAX_RESOLUTION, NoiseDesc, TerrainDesc, fractal};
use super::{EcosystemError, Terrain, ValidationError};
use crate::geometry::Mesh;

fn default_resolution() -> usize {
    513
}

/// The `[terrain.horizon]` table.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HorizonDesc {
    /// x and z extent (m), centred on the origin.
    #[serde(deserialize_with = "crate::input::exact")]
    pub size: [f32; 2],
    /// Samples per side.
    #[serde(default = "default_resolution")]
    pub resolution: usize,
    /// Metres from the border over which the relief reaches full height.
    #[serde(default)]
    pub rise: Option<f32>,
    /// The relief beyond the border.
    #[serde(default)]
    pub noise: Option<NoiseDesc>,
}

/// Grid cells of the horizon that the hole leaves out: `lo..hi` in x and z.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Hole {
    x: (usize, usize),
    z: (usize, usize),
}

impl HorizonDesc {
    /// Checks the table against the detailed terrain's extent `detail`.
    pub fn validate(&self, detail: [f32; 2]) -> Result<(), ValidationError> {
        if self.resolution < 3 || self.resolution > MAX_RESOLUTION {
            return Err(ValidationError::new(
                "terrain.horizon.resolution",
                format!(
                    "must be in [3, {MAX_RESOLUTION}] samples per side, got {}",
                    self.resolution
                ),
            ));
        }
        for (i, s) in self.size.iter().enumerate() {
            if !(s.is_finite() && *s > 0.0) {
                return Err(ValidationError::new(
                    format!("terrain.horizon.size[{i}]"),
                    format!("must be a positive number of metres, got {s}"),
                ));
            }
        }
        if let Some(r) = self.rise {
            positive("terrain.horizon.rise", r)?;
        }
        if let Some(n) = &self.noise {
            n.validate("terrain.horizon.noise")?;
        }
        if self.hole(detail).is_none() {
            let cell = self.cell();
            return Err(ValidationError::new(
                "terrain.horizon.size",
                format!(
                    "{:?} m at {} samples (cells of {:.1} x {:.1} m) leaves no ring of horizon \
                     cells around the terrain's {:?} m: make it at least two cells larger than \
                     the terrain on every side",
                    self.size, self.resolution, cell.x, cell.y, detail
                ),
            ));
        }
        Ok(())
    }

    fn cell(&self) -> Vec2 {
        Vec2::from(self.size) / (self.resolution - 1) as f32
    }

    /// The cells within half a cell of the detailed extent, or `None` when
    /// they would reach the horizon's own edge.
    fn hole(&self, detail: [f32; 2]) -> Option<Hole> {
        let n = self.resolution;
        let (cell, size) = (self.cell(), Vec2::from(self.size));
        let span = |axis: usize| {
            let half = 0.5 * detail[axis] + 0.5 * cell[axis];
            let lo = ((0.5 * size[axis] - half) / cell[axis]).floor();
            let hi = ((0.5 * size[axis] + half) / cell[axis]).ceil();
            (lo >= 1.0 && hi <= (n - 2) as f32).then_some((lo as usize, hi as usize))
        };
        Some(Hole {
            x: span(0)?,
            z: span(1)?,
        })
    }
}

/// A built horizon: its heightfield over the whole extent (with the
/// detailed terrain inside) and the cells the detailed terrain replaces.
#[derive(Clone, Debug)]
pub struct Horizon {
    /// The whole extent; slope and moisture derived as for any terrain.
    pub terrain: Terrain,
    hole: Hole,
}

/// `smoothstep(0, 1, t)`.
fn smoothstep(t: f32) -> f32 {
    let t = t.clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Distance (m) from `p` to the rectangle `[-half, half]`, 0 inside.
fn outside_distance(p: Vec2, half: Vec2) -> f32 {
    (p.abs() - half).max(Vec2::ZERO).length()
}

/// The horizon's height function (see the module docs).
struct HeightField<'a> {
    detail: &'a Terrain,
    /// The detailed terrain's noise and its height scale, if it has one.
    base: Option<(Fractal, f32)>,
    relief: Option<(Fractal, f32)>,
    rise: f32,
}

impl HeightField<'_> {
    fn at(&self, p: Vec2) -> f32 {
        let d = outside_distance(p, 0.5 * self.detail.size);
        if d <= 0.0 {
            return self.detail.height(p.x, p.y);
        }
        let base = match &self.base {
            Some((f, h)) => h * f.eval(p.x, p.y),
            None => self.detail.height(p.x, p.y),
        };
        let relief = self
            .relief
            .as_ref()
            .map_or(0.0, |(f, h)| h * f.eval(p.x, p.y));
        base + smoothstep(d / self.rise) * relief
    }
}

impl Horizon {
    /// The horizon of `detail`, built from the `[terrain]` table `desc`
    /// that holds it (the detailed terrain's noise continues beyond the
    /// border). `Ok(None)` when the table has no `[terrain.horizon]`.
    pub fn build(desc: &TerrainDesc, detail: &Terrain) -> Result<Option<Self>, EcosystemError> {
        let Some(h) = &desc.horizon else {
            return Ok(None);
        };
        h.validate(desc.size)?;
        let hole = h.hole(desc.size).expect("validated");
        let size = Vec2::from(h.size);
        let field = HeightField {
            detail,
            base: desc.noise.as_ref().map(|n| (fractal(n), n.height)),
            relief: h.noise.as_ref().map(|n| (fractal(n), n.height)),
            rise: h.rise.unwrap_or(0.25 * size.min_element()),
        };
        let n = h.resolution;
        let mut heights = vec![0.0; n * n];
        use rayon::prelude::*;
        heights.par_chunks_mut(n).enumerate().for_each(|(j, row)| {
            for (i, v) in row.iter_mut().enumerate() {
                *v = field.at(grid_pos(size, n, i, j));
            }
        });
        let terrain = Terrain::from_heights(size, n, heights)?;
        Ok(Some(Self { terrain, hole }))
    }

    /// Whether vertex `(i, j)` of the horizon grid lies strictly inside the
    /// hole (no kept cell uses it).
    fn unused(&self, i: usize, j: usize) -> bool {
        let h = self.hole;
        i > h.x.0 && i < h.x.1 && j > h.z.0 && j < h.z.1
    }

    fn in_hole(&self, ci: usize, cj: usize) -> bool {
        let h = self.hole;
        ci >= h.x.0 && ci < h.x.1 && cj >= h.z.0 && cj < h.z.1
    }

    /// Appends the horizon to `mesh`, which holds the detailed terrain's
    /// `r x r` grid (vertex `j * r + i`, as `Terrain::mesh_tiled` makes it);
    /// `uv_of` gives a position's texture
    /// coordinates, as the detailed mesh has them. Returns the moisture of
    /// every appended vertex, in order.
    pub fn append_to(&self, mesh: &mut Mesh, r: usize, uv_of: impl Fn(Vec2) -> Vec2) -> Vec<f32> {
        let t = &self.terrain;
        let n = t.n;
        let first = mesh.positions.len() as u32;
        let mut index = vec![u32::MAX; n * n];
        let mut moisture = Vec::new();
        for j in 0..n {
            for i in 0..n {
                if self.unused(i, j) {
                    continue;
                }
                let k = j * n + i;
                let p = grid_pos(t.size, n, i, j);
                index[k] = first + moisture.len() as u32;
                mesh.positions.push(Vec3::new(p.x, t.heights[k], p.y));
                mesh.normals.push(t.normal(p.x, p.y));
                mesh.uvs.push(uv_of(p));
                moisture.push(t.moisture[k]);
            }
        }
        let start = mesh.triangles.len();
        for cj in 0..n - 1 {
            for ci in 0..n - 1 {
                if self.in_hole(ci, cj) {
                    continue;
                }
                let a = index[cj * n + ci];
                let (b, c, d) = (
                    index[cj * n + ci + 1],
                    index[(cj + 1) * n + ci],
                    index[(cj + 1) * n + ci + 1],
                );
                mesh.triangles.push([a, c, b]);
                mesh.triangles.push([b, c, d]);
            }
        }
        self.stitch(mesh, &index, r);
        if !mesh.material_slots.is_empty() {
            let added = mesh.triangles.len() - start;
            mesh.material_slots.extend(std::iter::repeat_n(0, added));
        }
        moisture
    }

    /// The ring between the hole's edge (horizon vertices) and the detailed
    /// border (the mesh's own vertices), side by side.
    fn stitch(&self, mesh: &mut Mesh, index: &[u32], r: usize) {
        let n = self.terrain.n;
        let h = self.hole;
        let outer = |i: usize, j: usize| index[j * n + i];
        let inner = |i: usize, j: usize| (j * r + i) as u32;
        let row = |lo: usize, hi: usize, f: &dyn Fn(usize) -> u32| -> Vec<u32> {
            (lo..=hi).map(f).collect()
        };
        let last = r - 1;
        // Each side runs between its two corners; the axis along it orders the zip.
        let sides: [(Vec<u32>, Vec<u32>, usize); 4] = [
            (
                row(h.x.0, h.x.1, &|i| outer(i, h.z.0)),
                row(0, last, &|i| inner(i, 0)),
                0,
            ),
            (
                row(h.x.0, h.x.1, &|i| outer(i, h.z.1)),
                row(0, last, &|i| inner(i, last)),
                0,
            ),
            (
                row(h.z.0, h.z.1, &|j| outer(h.x.0, j)),
                row(0, last, &|j| inner(0, j)),
                2,
            ),
            (
                row(h.z.0, h.z.1, &|j| outer(h.x.1, j)),
                row(0, last, &|j| inner(last, j)),
                2,
            ),
        ];
        for (a, b, axis) in sides {
            zip(mesh, &a, &b, axis);
        }
    }
}

/// Triangulates the strip between two parallel polylines `a` and `b`
/// (vertex indices, both in increasing order along `axis` of the
/// positions, sharing no vertex), every triangle facing up.
fn zip(mesh: &mut Mesh, a: &[u32], b: &[u32], axis: usize) {
    let at = |v: u32| mesh.positions[v as usize][axis];
    let (mut i, mut j) = (0, 0);
    let mut out = Vec::with_capacity(a.len() + b.len());
    while i + 1 < a.len() || j + 1 < b.len() {
        let advance_a = j + 1 >= b.len() || (i + 1 < a.len() && at(a[i + 1]) <= at(b[j + 1]));
        let tri = if advance_a {
            i += 1;
            [a[i - 1], a[i], b[j]]
        } else {
            j += 1;
            [a[i], b[j], b[j - 1]]
        };
        out.push(tri);
    }
    for mut tri in out {
        let [p, q, s] = tri.map(|v| mesh.positions[v as usize]);
        if (q - p).cross(s - p).y < 0.0 {
            tri.swap(1, 2);
        }
        mesh.triangles.push(tri);
    }
}

/// World `(x, z)` of sample `(i, j)` of an `n x n` grid over `size`.
fn grid_pos(size: Vec2, n: usize, i: usize, j: usize) -> Vec2 {
    Vec2::new(
        (i as f32 / (n - 1) as f32 - 0.5) * size.x,
        (j as f32 / (n - 1) as f32 - 0.5) * size.y,
    )
}
