//! The generators' output and its meshing: stems as generalized cylinders
//! with bark UVs, leaves and florets as cards (two triangles with UVs into
//! an atlas cell), at any [`Detail`].
//!
//! Coordinates are the scene's: +y up, the plant's base at the origin.
//! A stem is a polyline with a radius at each point; its rings are carried
//! along it by projection (a rotation-minimising frame, as the L-system
//! tessellator does), `u` runs around a ring (0..1 with a seam vertex) and
//! `v` along the stem in units of its circumference, so bark textures keep
//! their aspect ratio. A stem may carry lobes (the trunk's
//! `1 + lobe_depth sin(lobes * angle)` radius, Weber and Penn section 4.4).

use super::rng::keeps_card;
use crate::geometry::Mesh;
use crate::lsystem::Detail;
use crate::lsystem::tessellate::SLOT_BARK;
use glam::{Vec2, Vec3};

/// One stem of a skeleton: its points `points[start..end]` of
/// [`Skeleton::points`], and where it grew.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StemInfo {
    /// 0 for the trunk (or a base split of it), 1 for its branches, ...
    pub level: u8,
    pub start: u32,
    pub end: u32,
    /// Index of the stem it grew from (`u32::MAX` for a trunk).
    pub parent: u32,
    /// Distance along the parent from its base to this stem's base.
    pub offset: f32,
    /// The stem's length as grown (before any splits, its first clone's).
    pub length: f32,
    /// Radius at the base.
    pub radius: f32,
    /// Lobes around the ring and their depth (0: round).
    pub lobes: u32,
    pub lobe_depth: f32,
}

/// A leaf or floret: a rectangle from `base` along `axis`, `width` wide
/// across `side`, textured by the atlas cell `uv` = [u0, v0, u1, v1]
/// (`v0` at the base).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Card {
    pub base: Vec3,
    pub axis: Vec3,
    pub side: Vec3,
    pub length: f32,
    pub width: f32,
    pub uv: [f32; 4],
    pub slot: u16,
}

/// A grown plant before meshing.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Skeleton {
    pub stems: Vec<StemInfo>,
    pub points: Vec<Vec3>,
    pub radii: Vec<f32>,
    pub cards: Vec<Card>,
}

impl Skeleton {
    /// Width (twice the radius) of the thickest stem: the scale of the
    /// level-of-detail chain's stem pruning.
    pub fn max_width(&self) -> f32 {
        self.radii.iter().fold(0.0f32, |m, &r| m.max(2.0 * r))
    }

    /// Number of stems of each level (index = level).
    pub fn stems_per_level(&self) -> Vec<usize> {
        let mut n = Vec::new();
        for s in &self.stems {
            let l = s.level as usize;
            if n.len() <= l {
                n.resize(l + 1, 0);
            }
            n[l] += 1;
        }
        n
    }

    /// The mesh at `detail`: bark in slot 0, cards in their own slots.
    pub fn mesh(&self, detail: &Detail) -> Mesh {
        let mut m = Mesh::default();
        let ring = ring_table(detail.sides.clamp(3, 64));
        let mut kept = Vec::new();
        for s in &self.stems {
            if 2.0 * s.radius < detail.min_branch_width || s.end < s.start + 2 {
                continue;
            }
            kept_points(self, s, detail, &mut kept);
            stem_tube(self, s, &kept, &ring, detail.tip_caps, &mut m);
        }
        let scale = 1.0 / detail.leaf_keep.clamp(1e-6, 1.0).sqrt();
        for (i, c) in self.cards.iter().enumerate() {
            if keeps_card(i as u64, detail.leaf_keep) {
                card(c, if detail.leaf_keep >= 1.0 { 1.0 } else { scale }, &mut m);
            }
        }
        m
    }
}

/// (cos, sin) around a ring of `n` sides, with the seam repeated.
fn ring_table(n: u32) -> Vec<(f32, f32)> {
    (0..=n)
        .map(|k| {
            if k == n {
                return (1.0, 0.0);
            }
            let a = std::f32::consts::TAU * k as f32 / n as f32;
            (a.cos(), a.sin())
        })
        .collect()
}

/// The points of `s` that get a ring: the first and last, and any where
/// the stem bends more than `merge_angle` since the last kept one or
/// `max_merge` segments have passed.
fn kept_points(sk: &Skeleton, s: &StemInfo, d: &Detail, out: &mut Vec<u32>) {
    out.clear();
    out.push(s.start);
    let cos_merge = d.merge_angle.to_radians().cos();
    let dir = |i: u32| (sk.points[i as usize + 1] - sk.points[i as usize]).normalize_or_zero();
    let mut last = s.start;
    for i in s.start + 1..s.end - 1 {
        let bent = dir(last).dot(dir(i)) < cos_merge;
        if bent || i - last >= d.max_merge.max(1) {
            out.push(i);
            last = i;
        }
    }
    out.push(s.end - 1);
}

/// Emits the tube through the points `kept` of stem `s`.
fn stem_tube(
    sk: &Skeleton,
    s: &StemInfo,
    kept: &[u32],
    ring: &[(f32, f32)],
    caps: bool,
    m: &mut Mesh,
) {
    let sides = ring.len() as u32 - 1;
    let p = |i: u32| sk.points[i as usize];
    let first_dir = (p(kept[1]) - p(kept[0])).normalize_or_zero();
    let mut reference = first_dir.any_orthonormal_vector();
    let (mut v, mut prev_base) = (0.0f32, u32::MAX);
    for (k, &i) in kept.iter().enumerate() {
        let tangent = match (k.checked_sub(1).map(|j| kept[j]), kept.get(k + 1)) {
            (Some(a), Some(&b)) => {
                (p(i) - p(a)).normalize_or_zero() + (p(b) - p(i)).normalize_or_zero()
            }
            (None, Some(&b)) => p(b) - p(i),
            (Some(a), None) => p(i) - p(a),
            (None, None) => Vec3::Y,
        }
        .normalize_or(Vec3::Y);
        let r = sk.radii[i as usize].max(0.0);
        if k > 0 {
            let circumference = std::f32::consts::TAU * r.max(1e-6);
            v += p(i).distance(p(kept[k - 1])) / circumference;
        }
        let a = (reference - tangent * reference.dot(tangent))
            .normalize_or(tangent.any_orthonormal_vector());
        reference = a;
        let b = tangent.cross(a);
        let base = m.positions.len() as u32;
        for (j, &(c, sn)) in ring.iter().enumerate() {
            let dir = a * c + b * sn;
            let angle = std::f32::consts::TAU * j as f32 / sides as f32;
            let lobe = 1.0 + s.lobe_depth * (s.lobes as f32 * angle).sin();
            m.positions.push(p(i) + dir * (r * lobe));
            m.normals.push(dir);
            m.uvs.push(Vec2::new(j as f32 / sides as f32, v));
        }
        if prev_base != u32::MAX {
            for j in 0..sides {
                let (a0, a1, b0, b1) = (prev_base + j, prev_base + j + 1, base + j, base + j + 1);
                m.triangles.push([a0, a1, b1]);
                m.triangles.push([a0, b1, b0]);
            }
            m.material_slots.resize(m.triangles.len(), SLOT_BARK);
        }
        prev_base = base;
    }
    let (end, r) = (p(s.end - 1), sk.radii[s.end as usize - 1]);
    if caps && r > 0.0 {
        let h = (end - p(kept[kept.len() - 2])).normalize_or(Vec3::Y);
        let tip = m.positions.len() as u32;
        m.positions.push(end + h * (r * 0.5));
        m.normals.push(h);
        m.uvs.push(Vec2::new(0.5, v + 0.25));
        for j in 0..sides {
            m.triangles.push([prev_base + j, prev_base + j + 1, tip]);
        }
        m.material_slots.resize(m.triangles.len(), SLOT_BARK);
    }
}

/// Emits card `c` scaled by `scale` about its base: four corners, the
/// base's right corner first (level-of-detail area compensation scales a
/// card about its first vertex), two triangles.
fn card(c: &Card, scale: f32, m: &mut Mesh) {
    let (len, half) = (c.length * scale, 0.5 * c.width * scale);
    let n = c.side.cross(c.axis).normalize_or(Vec3::Y);
    let [u0, v0, u1, v1] = c.uv;
    let corners = [
        (c.base + c.side * half, Vec2::new(u1, v0)),
        (c.base + c.side * half + c.axis * len, Vec2::new(u1, v1)),
        (c.base - c.side * half + c.axis * len, Vec2::new(u0, v1)),
        (c.base - c.side * half, Vec2::new(u0, v0)),
    ];
    let base = m.positions.len() as u32;
    for (p, uv) in corners {
        m.positions.push(p);
        m.normals.push(n);
        m.uvs.push(uv);
    }
    m.triangles.push([base, base + 1, base + 2]);
    m.triangles.push([base, base + 2, base + 3]);
    m.material_slots.resize(m.triangles.len(), c.slot);
}
