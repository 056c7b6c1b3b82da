//! Normal maps baked for coarse levels: the full level's shading normals
//! stored, per texel of the coarse level, in the coarse level's tangent
//! frame, so that a trunk of 3 sides shades as the one of 12 it replaces
//! while only its silhouette is simplified.
//!
//! # Charts
//! The map lives in its own texture space, a per-level atlas of one chart
//! per triangle, not in the mesh's UVs: the turtle's cylinder UVs repeat
//! around every branch (bark textures tile on them), and simplified meshes
//! carry no parametrisation at all. Each triangle is laid flat in its own
//! frame, `u` along its first edge and `v` along `cross(N, u)`, at one
//! texel size for the whole level, with a gutter of one texel (filled from
//! the triangle's nearest point) so bilinear lookups never read a
//! neighbour; the charts are packed on shelves, tallest first. Its
//! tangent is then the same at every point of a triangle, the direction of
//! its first edge: what MikkTSpace derives from these UVs (every triangle
//! a chart of its own), so the frame needs no storage.
//!
//! # Baking
//! For each texel, the coarse triangle's point under its centre casts a
//! ray along the interpolated coarse normal, both ways, to the full
//! level's part (its bark, or the mesh); the nearest hit within the cage
//! (twice the part's measured distance, full to coarse) that faces the
//! same way gives the full mesh's interpolated normal, encoded with
//! [`encode`] (RGB, 8 bits per channel). A texel whose rays miss takes
//! its neighbours' mean (the gutter on an open border), or, with none
//! near, the coarse normal itself. Texels are independent, so the map is the
//! same bit for bit whatever the thread count.
//!
//! # Size
//! The texel size comes from the coarse part's area: about
//! [`TEXELS_PER_TRIANGLE`] texels per full-level triangle of the part
//! (at least [`MIN_TEXELS`]), the atlas at most [`MAX_TEXELS`] (768 KiB);
//! a level whose charts cannot fit is left without a map.

use super::BakePart;
use crate::accel::{self, Hit, Ray};
use crate::geometry::Mesh;
use crate::geometry::tangent::{bend, encode, tangent_frame};
use glam::{Affine3A, Vec2, Vec3, Vec3A, Vec4};
use rayon::prelude::*;

/// Most texels of one level's map (3 bytes each).
pub const MAX_TEXELS: usize = 1 << 18;
/// Smallest texel budget of a level.
pub const MIN_TEXELS: usize = 1 << 12;
/// Texels aimed at per triangle of the full level's part.
pub const TEXELS_PER_TRIANGLE: usize = 8;
/// A map is kept only where it lowers the mean angle between the level's
/// shading normals and the full level's by at least this fraction...
pub const MIN_GAIN: f32 = 0.25;
/// ...and where that angle was at least this many degrees without it.
pub const MIN_ERROR_DEGREES: f32 = 0.5;

/// Texels around each chart, copied from its triangle's edge.
const GUTTER: u32 = 1;
/// Corners of a triangle without a chart.
const NO_CHART: [Vec2; 3] = [Vec2::NEG_ONE; 3];

/// One level's baked normal map.
#[derive(Clone, Debug, PartialEq)]
pub struct NormalAtlas {
    width: u32,
    height: u32,
    /// Row-major RGB, `(x, y, z) / 2 + 1/2` in the triangle's frame.
    texels: Vec<[u8; 3]>,
    /// Per triangle of the level: its corners in texel units ([`NO_CHART`]
    /// where the triangle is not in the baked part).
    corners: Vec<[Vec2; 3]>,
    pub stats: BakeStats,
}

/// What a bake measured, over the texels whose centre lies inside their
/// triangle and whose rays found the full level.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BakeStats {
    /// Mean angle between the coarse shading normal and the full one.
    pub error_without_degrees: f32,
    /// The same with the map (decoded from its 8-bit texels).
    pub error_with_degrees: f32,
    /// Fraction of those texels whose rays missed.
    pub missed: f32,
    /// Texel size in the mesh's units.
    pub texel_size: f32,
    /// The cage: farthest a ray looks, each way.
    pub cage: f32,
}

impl NormalAtlas {
    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    pub fn memory_bytes(&self) -> usize {
        self.texels.len() * 3 + self.corners.len() * std::mem::size_of::<[Vec2; 3]>()
    }

    /// Whether the map is worth its memory: the level's shading normals
    /// were at least [`MIN_ERROR_DEGREES`] off the full level's on average,
    /// and the map takes at least [`MIN_GAIN`] of that away.
    pub fn lowers_the_error(&self) -> bool {
        let s = &self.stats;
        s.error_without_degrees >= MIN_ERROR_DEGREES
            && s.error_with_degrees <= (1.0 - MIN_GAIN) * s.error_without_degrees
    }

    /// Whether triangle `tri` has a chart.
    #[inline]
    pub fn covers(&self, tri: usize) -> bool {
        self.corners.get(tri).is_some_and(|c| c[0].x >= 0.0)
    }

    /// The bilinear texel at barycentrics `(b1, b2)` of triangle `tri`
    /// (RGB, alpha 1), to decode with [`bend`] in the frame of the
    /// triangle's tangent ([`triangle_tangent`]) with sign +1; `None`
    /// where the triangle has no chart.
    #[inline]
    pub fn texel(&self, tri: usize, b1: f32, b2: f32) -> Option<Vec4> {
        let c = self.corners.get(tri).filter(|c| c[0].x >= 0.0)?;
        let p = c[0] * (1.0 - b1 - b2) + c[1] * b1 + c[2] * b2 - Vec2::splat(0.5);
        let (x0, y0) = (p.x.floor(), p.y.floor());
        let (fx, fy) = (p.x - x0, p.y - y0);
        let (w, h) = (self.width as i64, self.height as i64);
        let at = |x: i64, y: i64| {
            let [r, g, b] = self.texels[(y.clamp(0, h - 1) * w + x.clamp(0, w - 1)) as usize];
            Vec3::new(r as f32, g as f32, b as f32)
        };
        let (x, y) = (x0 as i64, y0 as i64);
        let top = at(x, y) * (1.0 - fx) + at(x + 1, y) * fx;
        let bottom = at(x, y + 1) * (1.0 - fx) + at(x + 1, y + 1) * fx;
        Some(((top * (1.0 - fy) + bottom * fy) / 255.0).extend(1.0))
    }

    /// The shading normal of `mesh` (the level this map was baked for) at
    /// barycentrics `(b1, b2)` of triangle `tri`, bent by the map, in the
    /// mesh's space; the interpolated normal where the triangle has no chart.
    pub fn shading_normal(&self, mesh: &Mesh, tri: usize, b1: f32, b2: f32) -> Vec3 {
        let n = interpolated_normal(mesh, tri, [1.0 - b1 - b2, b1, b2]);
        match self.texel(tri, b1, b2) {
            Some(texel) => bend(n, triangle_tangent(mesh, tri), 1.0, texel),
            None => n,
        }
    }

    /// The map's frame at barycentrics `(b1, b2)` of triangle `tri` of
    /// `mesh`: tangent, bitangent and normal.
    pub fn frame(mesh: &Mesh, tri: usize, b1: f32, b2: f32) -> Option<[Vec3; 3]> {
        let n = interpolated_normal(mesh, tri, [1.0 - b1 - b2, b1, b2]);
        tangent_frame(n, triangle_tangent(mesh, tri), 1.0).map(|(t, b)| [t, b, n])
    }
}

impl super::LodChain {
    /// Each level's baked normal map, levels in parallel: `None` for the
    /// finest and wherever [`bake`] finds no map worth keeping.
    pub fn bake_normal_maps(&self) -> Vec<Option<NormalAtlas>> {
        let Some(full) = self.levels.first().map(|l| &l.mesh) else {
            return Vec::new();
        };
        (0..self.levels.len())
            .into_par_iter()
            .map(|l| {
                let coarse = &self.levels[l].mesh;
                match &self.bake_part {
                    _ if l == 0 => None,
                    BakePart::Whole => bake(full, |_| true, coarse, |_| true),
                    BakePart::Slot(s) => bake(
                        full,
                        |t| full.slot(t) == *s,
                        coarse,
                        |t| coarse.slot(t) == *s,
                    ),
                    BakePart::Surfaces { full, counts } => {
                        let n = counts.get(l).copied().unwrap_or(0);
                        bake(full, |_| true, coarse, |t| t < n)
                    }
                }
            })
            .collect()
    }
}

/// The tangent of a baked map on triangle `tri`: its first edge, as the
/// chart lays it along `u` (not normalised; transform it as a vector).
#[inline]
pub fn triangle_tangent(mesh: &Mesh, tri: usize) -> Vec3 {
    let [p0, p1, _] = mesh.corners(tri);
    p1 - p0
}

/// The unit shading normal at barycentrics `b` of triangle `tri`: its
/// vertex normals interpolated, or its face normal (by winding) when the
/// mesh has none or they cancel.
fn interpolated_normal(mesh: &Mesh, tri: usize, b: [f32; 3]) -> Vec3 {
    let [p0, p1, p2] = mesh.corners(tri);
    let face = (p1 - p0).cross(p2 - p0).normalize_or_zero();
    if !mesh.has_normals() {
        return face;
    }
    let idx = mesh.triangles[tri].map(|i| i as usize);
    let n = mesh.normals[idx[0]] * b[0] + mesh.normals[idx[1]] * b[1] + mesh.normals[idx[2]] * b[2];
    if n.length_squared() > 1e-12 {
        n.normalize()
    } else {
        face
    }
}

/// The map [`bake_map`] bakes, where it lowers the error
/// ([`NormalAtlas::lowers_the_error`]).
pub fn bake(
    full: &Mesh,
    full_part: impl Fn(usize) -> bool,
    coarse: &Mesh,
    coarse_part: impl Fn(usize) -> bool,
) -> Option<NormalAtlas> {
    bake_map(full, full_part, coarse, coarse_part).filter(NormalAtlas::lowers_the_error)
}

/// Bakes the map of `coarse` from `full`, for the triangles `coarse_part`
/// keeps, against the triangles `full_part` keeps. `None` when no
/// triangle is kept or the charts do not fit in [`MAX_TEXELS`].
pub fn bake_map(
    full: &Mesh,
    full_part: impl Fn(usize) -> bool,
    coarse: &Mesh,
    coarse_part: impl Fn(usize) -> bool,
) -> Option<NormalAtlas> {
    let target = Target::new(full, &full_part)?;
    let tris: Vec<usize> = (0..coarse.triangles.len())
        .filter(|&t| coarse_part(t) && triangle_tangent(coarse, t).length_squared() > 0.0)
        .collect();
    let area: f64 = tris
        .iter()
        .map(|&t| {
            let [a, b, c] = coarse.corners(t);
            0.5 * (b - a).cross(c - a).length() as f64
        })
        .sum();
    if tris.is_empty() || area <= 0.0 || !area.is_finite() {
        return None;
    }
    let budget = (TEXELS_PER_TRIANGLE * target.triangles).clamp(MIN_TEXELS, MAX_TEXELS / 2);
    let mut texel_size = (area / budget as f64).sqrt() as f32;
    let mut layout = Layout::pack(coarse, &tris, texel_size);
    for _ in 0..8 {
        let n = layout.texel_count();
        if n <= MAX_TEXELS {
            break;
        }
        texel_size *= ((n as f64 / MAX_TEXELS as f64).sqrt() * 1.02) as f32;
        layout = Layout::pack(coarse, &tris, texel_size);
    }
    if layout.texel_count() > MAX_TEXELS {
        return None;
    }
    let cage = 2.0 * part_distance(full, &full_part, coarse, &coarse_part) + texel_size;
    Some(layout.bake(coarse, &target, cage, texel_size))
}

/// The farthest a sample of the full part lies from the coarse part.
fn part_distance(
    full: &Mesh,
    full_part: &impl Fn(usize) -> bool,
    coarse: &Mesh,
    coarse_part: &impl Fn(usize) -> bool,
) -> f32 {
    let pick = |m: &Mesh, keep: &dyn Fn(usize) -> bool| {
        let mut out = m.clone();
        let kept: Vec<usize> = (0..m.triangles.len()).filter(|&t| keep(t)).collect();
        out.triangles = kept.iter().map(|&t| m.triangles[t]).collect();
        out.material_slots.clear();
        out
    };
    let (f, c) = (pick(full, full_part), pick(coarse, coarse_part));
    let samples = super::measure::sample_points(&f, |_| true);
    let d =
        super::measure::max_distance(&samples, &super::measure::ClosestPoint::new(&c, |_| true));
    if d.is_finite() { d } else { 0.0 }
}

/// The full level's part, as rays see it.
struct Target<'a> {
    mesh: &'a Mesh,
    bvh: accel::TwoLevelBvh,
    /// Triangle of `mesh` of each BVH primitive.
    index: Vec<u32>,
    triangles: usize,
}

impl<'a> Target<'a> {
    fn new(mesh: &'a Mesh, part: &impl Fn(usize) -> bool) -> Option<Target<'a>> {
        let index: Vec<u32> = (0..mesh.triangles.len() as u32)
            .filter(|&t| part(t as usize))
            .collect();
        if index.is_empty() {
            return None;
        }
        let tris: Vec<[u32; 3]> = index.iter().map(|&t| mesh.triangles[t as usize]).collect();
        let blas = accel::Blas::build(&mesh.positions, &tris);
        let inst = accel::Instance::new(&Affine3A::IDENTITY, 0).ok()?;
        Some(Target {
            mesh,
            bvh: accel::TwoLevelBvh::build(vec![blas], vec![inst], vec![]),
            triangles: index.len(),
            index,
        })
    }

    /// The full normal seen from `p` along `n` or `-n` (unit): the nearer
    /// hit within `cage` whose normal faces along `n`.
    fn normal_seen(&self, p: Vec3, n: Vec3, cage: f32) -> Option<Vec3> {
        let mut best: Option<(f32, Vec3)> = None;
        for d in [n, -n] {
            let hit = self
                .bvh
                .intersect(&Ray::new(Vec3A::from(p), Vec3A::from(d), 0.0, cage));
            if !hit.is_hit() || best.is_some_and(|(t, _)| t <= hit.t) {
                continue;
            }
            if let Some(m) = self.normal_at(&hit, n) {
                best = Some((hit.t, m));
            }
        }
        best.map(|(_, m)| m)
    }

    fn normal_at(&self, hit: &Hit, n: Vec3) -> Option<Vec3> {
        let tri = self.index[hit.prim as usize] as usize;
        let m = interpolated_normal(self.mesh, tri, [1.0 - hit.u - hit.v, hit.u, hit.v]);
        // A face turned away (the far wall of a thin twig) is not the
        // surface this texel stands for.
        (m.dot(n) > 0.0).then_some(m)
    }
}

/// The charts of one level packed into an atlas.
struct Layout {
    width: u32,
    height: u32,
    /// Per chart: its triangle, its rectangle (x, y, w, h) in texels, and
    /// its corners in texel units.
    charts: Vec<(usize, [u32; 4], [Vec2; 3])>,
}

impl Layout {
    fn texel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Lays each triangle of `tris` flat (u along its first edge) at
    /// `texel_size`, and packs the charts on shelves, tallest first.
    fn pack(mesh: &Mesh, tris: &[usize], texel_size: f32) -> Layout {
        let mut charts: Vec<(usize, [u32; 4], [Vec2; 3])> = tris
            .iter()
            .map(|&t| {
                let flat = flatten(mesh, t).map(|c| c / texel_size);
                let lo = flat[0].min(flat[1]).min(flat[2]);
                let hi = flat[0].max(flat[1]).max(flat[2]);
                let size = ((hi - lo).ceil().max(Vec2::ONE)).min(Vec2::splat(1e6));
                let (w, h) = (size.x as u32 + 2 * GUTTER, size.y as u32 + 2 * GUTTER);
                let local = flat.map(|c| c - lo + Vec2::splat(GUTTER as f32));
                (t, [0, 0, w, h], local)
            })
            .collect();
        charts.sort_by(|a, b| b.1[3].cmp(&a.1[3]).then(a.0.cmp(&b.0)));
        let area: u64 = charts.iter().map(|c| c.1[2] as u64 * c.1[3] as u64).sum();
        let widest = charts.iter().map(|c| c.1[2]).max().unwrap_or(1);
        let width = ((area as f64).sqrt().ceil() as u32).max(widest);
        let (mut x, mut y, mut shelf) = (0u32, 0u32, 0u32);
        for c in &mut charts {
            let [_, _, w, h] = c.1;
            if x + w > width {
                (x, y, shelf) = (0, y + shelf, 0);
            }
            c.1[0] = x;
            c.1[1] = y;
            let o = Vec2::new(x as f32, y as f32);
            c.2 = c.2.map(|p| p + o);
            x += w;
            shelf = shelf.max(h);
        }
        Layout {
            width,
            height: (y + shelf).max(1),
            charts,
        }
    }

    /// Bakes every chart's texels (in parallel; each texel on its own).
    fn bake(self, coarse: &Mesh, target: &Target, cage: f32, texel_size: f32) -> NormalAtlas {
        let baked: Vec<(Vec<[u8; 3]>, Tally)> = self
            .charts
            .par_iter()
            .map(|c| bake_chart(coarse, target, cage, c))
            .collect();
        let mut texels = vec![[128u8, 128, 255]; self.texel_count()];
        let mut corners = vec![NO_CHART; coarse.triangles.len()];
        let mut tally = Tally::default();
        for ((tri, [x, y, w, h], c), (chart, t)) in self.charts.iter().zip(&baked) {
            corners[*tri] = *c;
            for row in 0..*h {
                let at = ((y + row) * self.width + x) as usize;
                let from = (row * w) as usize;
                texels[at..at + *w as usize].copy_from_slice(&chart[from..from + *w as usize]);
            }
            tally.add(t);
        }
        let seen = tally.hit + tally.missed;
        NormalAtlas {
            width: self.width,
            height: self.height,
            texels,
            corners,
            stats: BakeStats {
                error_without_degrees: (tally.without / tally.hit.max(1) as f64) as f32,
                error_with_degrees: (tally.with / tally.hit.max(1) as f64) as f32,
                missed: tally.missed as f32 / seen.max(1) as f32,
                texel_size,
                cage,
            },
        }
    }
}

/// Triangle `t`'s corners in its chart's frame (u along its first edge,
/// v along `cross(N, u)` with `N` its face normal turned to its vertex
/// normals), in the mesh's units.
fn flatten(mesh: &Mesh, t: usize) -> [Vec2; 3] {
    let [p0, p1, p2] = mesh.corners(t);
    let u = (p1 - p0).normalize_or_zero();
    let mut n = (p1 - p0).cross(p2 - p0).normalize_or_zero();
    if n.dot(interpolated_normal(mesh, t, [1.0 / 3.0; 3])) < 0.0 {
        n = -n;
    }
    let v = n.cross(u);
    [p0, p1, p2].map(|p| Vec2::new((p - p0).dot(u), (p - p0).dot(v)))
}

/// Angle sums over one chart's inside texels.
#[derive(Default)]
struct Tally {
    without: f64,
    with: f64,
    hit: u64,
    missed: u64,
}

impl Tally {
    fn add(&mut self, o: &Tally) {
        self.without += o.without;
        self.with += o.with;
        self.hit += o.hit;
        self.missed += o.missed;
    }
}

/// One chart's texels, row-major over its rectangle. A texel whose rays
/// miss (a gutter texel on the mesh's open border, a point with no full
/// surface within the cage) takes the mean of its neighbours that hit,
/// spreading up to [`DILATE`] texels; beyond that, the coarse normal.
fn bake_chart(
    coarse: &Mesh,
    target: &Target,
    cage: f32,
    (tri, [x, y, w, h], c): &(usize, [u32; 4], [Vec2; 3]),
) -> (Vec<[u8; 3]>, Tally) {
    let (tri, w, h) = (*tri, *w as usize, *h as usize);
    let tangent = triangle_tangent(coarse, tri);
    let corners = coarse.corners(tri);
    let mut rgb: Vec<Option<Vec3>> = Vec::with_capacity(w * h);
    let mut tally = Tally::default();
    let lo = Vec2::new(*x as f32, *y as f32);
    for j in 0..h {
        for i in 0..w {
            let centre = lo + Vec2::new(i as f32 + 0.5, j as f32 + 0.5);
            let (b, inside) = barycentrics(c, centre);
            let p = corners[0] * b[0] + corners[1] * b[1] + corners[2] * b[2];
            let n = interpolated_normal(coarse, tri, b);
            let seen = target.normal_seen(p, n, cage);
            let value = seen.and_then(|m| encode(n, tangent, 1.0, m));
            rgb.push(value.map(quantise));
            if inside {
                match (seen, value) {
                    (Some(m), Some(v)) => {
                        let decoded = bend(n, tangent, 1.0, quantise(v).extend(1.0));
                        tally.without += angle_degrees(n, m);
                        tally.with += angle_degrees(decoded, m);
                        tally.hit += 1;
                    }
                    _ => tally.missed += 1,
                }
            }
        }
    }
    dilate(&mut rgb, w, h);
    let flat = Vec3::new(0.5, 0.5, 1.0);
    let texels = rgb
        .iter()
        .map(|v| {
            let q = (v.unwrap_or(flat) * 255.0).round();
            [q.x as u8, q.y as u8, q.z as u8]
        })
        .collect();
    (texels, tally)
}

/// Texels a miss is filled from, at most.
const DILATE: usize = 3;

/// An encoded value as its 8-bit texel will decode it.
fn quantise(v: Vec3) -> Vec3 {
    (v.clamp(Vec3::ZERO, Vec3::ONE) * 255.0).round() / 255.0
}

/// Fills each empty texel with the mean of its filled 4-neighbours, in
/// [`DILATE`] passes (each pass reads the last one's values).
fn dilate(rgb: &mut [Option<Vec3>], w: usize, h: usize) {
    for _ in 0..DILATE {
        if rgb.iter().all(Option::is_some) {
            return;
        }
        let last = rgb.to_vec();
        for j in 0..h {
            for i in 0..w {
                if last[j * w + i].is_some() {
                    continue;
                }
                let mut sum = (Vec3::ZERO, 0u32);
                let mut take = |ii: usize, jj: usize| {
                    if let Some(v) = last[jj * w + ii] {
                        sum = (sum.0 + v, sum.1 + 1);
                    }
                };
                if i > 0 {
                    take(i - 1, j);
                }
                if i + 1 < w {
                    take(i + 1, j);
                }
                if j > 0 {
                    take(i, j - 1);
                }
                if j + 1 < h {
                    take(i, j + 1);
                }
                if sum.1 > 0 {
                    rgb[j * w + i] = Some(quantise(sum.0 / sum.1 as f32));
                }
            }
        }
    }
}

fn angle_degrees(a: Vec3, b: Vec3) -> f64 {
    (a.dot(b).clamp(-1.0, 1.0) as f64).acos().to_degrees()
}

/// Barycentrics of `p` in the 2D triangle `c`, clamped into it (negative
/// ones to zero, renormalised), and whether `p` was inside.
fn barycentrics(c: &[Vec2; 3], p: Vec2) -> ([f32; 3], bool) {
    let (e1, e2, d) = (c[1] - c[0], c[2] - c[0], p - c[0]);
    let det = e1.x * e2.y - e2.x * e1.y;
    if det.abs() < 1e-20 {
        return ([1.0 / 3.0; 3], false);
    }
    let b1 = (d.x * e2.y - e2.x * d.y) / det;
    let b2 = (e1.x * d.y - d.x * e1.y) / det;
    let b = [1.0 - b1 - b2, b1, b2];
    let inside = b.iter().all(|&x| x >= 0.0);
    let clamped = b.map(|x| x.max(0.0));
    let sum: f32 = clamped.iter().sum();
    (clamped.map(|x| x / sum), inside)
}
