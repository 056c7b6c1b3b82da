//! Tessellation: generalized cylinders for branches, triangulated polygons
//! and predefined surfaces for leaves and petals, at a [`Detail`] level.
//!
//! A branch (a run of `F` with no `f`, no branch end between) is one tube:
//! a ring of `sides` vertices at its base, one ring per joint shared by the
//! two segments meeting there and oriented by their averaged heading, and a
//! domed cap at its tip. Ring frames are carried from ring to ring by
//! projection (a rotation-minimising frame), so tubes do not twist. Radius
//! is half the turtle width: a segment tapers from its own width to the
//! next segment's. `u` runs around a ring (0..1, with a seam vertex),
//! `v` along the branch in units of its circumference, so bark textures keep
//! their aspect ratio.
//!
//! Detail is a closed set of knobs so a LOD chain can re-mesh one derived
//! string coarser: fewer sides, joints dropped where the branch bends less
//! than `merge_angle` (at most `max_merge` segments per span), branches
//! thinner than `min_branch_width` left out, and a fraction `leaf_keep` of
//! the leaves kept, chosen by a hash of the leaf's index and enlarged by
//! `1/sqrt(leaf_keep)` so the total leaf area is preserved (Cook, Halstead,
//! Planck & Ryu 2007, "Stochastic simplification of aggregate detail").

use super::expr::{mix64, unit_from_hash};
use super::turtle::Stats;
use crate::geometry::Mesh;
use glam::{Vec2, Vec3};

/// Material slot of bark (tubes).
pub const SLOT_BARK: u16 = 0;
/// Material slot of leaves (polygons, `~(leaf)`).
pub const SLOT_LEAF: u16 = 1;
/// Material slot of flowers (`~(petal)`).
pub const SLOT_FLOWER: u16 = 2;

/// Names of the predefined surfaces for `~(name, scale)`.
pub const SURFACE_NAMES: [&str; 2] = ["leaf", "petal"];

/// How finely a derived string is tessellated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Detail {
    /// Vertices around a branch ring, 3..=64.
    pub sides: u32,
    /// At most this many consecutive segments share one span (1: a ring at
    /// every joint).
    pub max_merge: u32,
    /// Joints bending less than this many degrees may be merged.
    pub merge_angle: f32,
    /// Segments thinner than this (turtle width) are left out.
    pub min_branch_width: f32,
    /// Fraction of leaves and petals kept, in (0, 1].
    pub leaf_keep: f32,
    /// Close branch tips with a domed cap.
    pub tip_caps: bool,
}

impl Default for Detail {
    fn default() -> Self {
        Detail::full()
    }
}

impl Detail {
    /// Every joint a ring, 12 sides: close-ups.
    pub fn full() -> Self {
        Detail {
            sides: 12,
            max_merge: 1,
            merge_angle: 0.0,
            min_branch_width: 0.0,
            leaf_keep: 1.0,
            tip_caps: true,
        }
    }

    /// 8 sides, nearly straight joints merged in pairs.
    pub fn high() -> Self {
        Detail {
            sides: 8,
            max_merge: 2,
            merge_angle: 5.0,
            ..Detail::full()
        }
    }

    /// 6 sides, spans of up to 4 segments, 70% of the leaves.
    pub fn medium() -> Self {
        Detail {
            sides: 6,
            max_merge: 4,
            merge_angle: 12.0,
            leaf_keep: 0.7,
            ..Detail::full()
        }
    }

    /// 4 sides, spans of up to 8, 40% of the leaves.
    pub fn low() -> Self {
        Detail {
            sides: 4,
            max_merge: 8,
            merge_angle: 20.0,
            leaf_keep: 0.4,
            tip_caps: false,
            ..Detail::full()
        }
    }

    /// 3 sides, spans of up to 16, 15% of the leaves: distant plants.
    pub fn lowest() -> Self {
        Detail {
            sides: 3,
            max_merge: 16,
            merge_angle: 35.0,
            leaf_keep: 0.15,
            tip_caps: false,
            ..Detail::full()
        }
    }

    /// Preset `level` from 0 (full) to 4 (lowest); higher clamps to 4.
    pub fn level(level: u32) -> Self {
        match level {
            0 => Detail::full(),
            1 => Detail::high(),
            2 => Detail::medium(),
            3 => Detail::low(),
            _ => Detail::lowest(),
        }
    }

    /// A preset by name (`full high medium low lowest`) or level number.
    pub fn preset(name: &str) -> Option<Self> {
        Some(match name {
            "full" => Detail::full(),
            "high" => Detail::high(),
            "medium" => Detail::medium(),
            "low" => Detail::low(),
            "lowest" => Detail::lowest(),
            _ => Detail::level(name.parse().ok().filter(|&l: &u32| l <= 4)?),
        })
    }

    /// Checks the ranges; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        if !(3..=64).contains(&self.sides) {
            return Err(format!("detail.sides = {} must be 3..=64", self.sides));
        }
        if self.max_merge == 0 {
            return Err("detail.max_merge must be at least 1".into());
        }
        if !(self.merge_angle >= 0.0 && self.merge_angle < 180.0) {
            return Err(format!(
                "detail.merge_angle = {} must be in [0, 180)",
                self.merge_angle
            ));
        }
        if !(self.min_branch_width >= 0.0 && self.min_branch_width.is_finite()) {
            return Err("detail.min_branch_width must be finite and >= 0".into());
        }
        if !(self.leaf_keep > 0.0 && self.leaf_keep <= 1.0) {
            return Err(format!(
                "detail.leaf_keep = {} must be in (0, 1]",
                self.leaf_keep
            ));
        }
        Ok(())
    }
}

const NONE: u32 = u32::MAX;

/// A tube being built: its last emitted ring and its pending end node.
#[derive(Clone, Copy, Debug)]
struct Tube {
    ring: u32,
    ring_pos: Vec3,
    ring_ref: Vec3,
    v: f32,
    end: Vec3,
    end_h: Vec3,
    end_w: f32,
    merged: u32,
    material: u16,
}

/// A small mesh in the (right, heading, up) frame of the turtle.
struct Surface {
    positions: Vec<Vec3>,
    normals: Vec<Vec3>,
    uvs: Vec<Vec2>,
    triangles: Vec<[u32; 3]>,
    slot: u16,
}

/// Accumulates the mesh while the turtle walks.
pub(crate) struct Builder {
    pub mesh: Mesh,
    pub stats: Stats,
    detail: Detail,
    ring: Vec<(f32, f32)>,
    tubes: Vec<Tube>,
    free: Vec<u32>,
    cos_merge: f32,
    leaf_index: u64,
    leaf_scale: f32,
    surfaces: Vec<Surface>,
    // Polygon triangulation scratch.
    poly2: Vec<Vec2>,
    idx: Vec<u32>,
}

impl Builder {
    pub fn new(detail: &Detail) -> Self {
        let n = detail.sides;
        let ring = (0..=n)
            .map(|k| {
                let a = std::f32::consts::TAU * k as f32 / n as f32;
                if k == n {
                    (1.0, 0.0)
                } else {
                    (a.cos(), a.sin())
                }
            })
            .collect();
        Builder {
            mesh: Mesh::default(),
            stats: Stats::default(),
            detail: *detail,
            ring,
            tubes: Vec::new(),
            free: Vec::new(),
            cos_merge: detail.merge_angle.to_radians().cos(),
            leaf_index: 0,
            leaf_scale: 1.0 / detail.leaf_keep.sqrt(),
            surfaces: vec![leaf_surface(), petal_surface()],
            poly2: Vec::new(),
            idx: Vec::new(),
        }
    }

    pub fn min_width(&self) -> f32 {
        self.detail.min_branch_width
    }

    /// Emits a ring and returns its first vertex; updates the carried frame.
    fn ring(
        &mut self,
        center: Vec3,
        tangent: Vec3,
        reference: &mut Vec3,
        radius: f32,
        v: f32,
    ) -> u32 {
        let mut a = *reference - tangent * reference.dot(tangent);
        if a.length_squared() < 1e-12 {
            a = tangent.any_orthonormal_vector();
        }
        let a = a.normalize();
        *reference = a;
        let b = tangent.cross(a);
        let base = self.mesh.positions.len() as u32;
        let n = self.detail.sides as f32;
        for (k, &(c, s)) in self.ring.iter().enumerate() {
            let dir = a * c + b * s;
            self.mesh.positions.push(center + dir * radius);
            self.mesh.normals.push(dir);
            self.mesh.uvs.push(Vec2::new(k as f32 / n, v));
        }
        base
    }

    fn connect(&mut self, a: u32, b: u32, material: u16) {
        let n = self.detail.sides;
        for k in 0..n {
            let (a0, a1, b0, b1) = (a + k, a + k + 1, b + k, b + k + 1);
            self.mesh.triangles.push([a0, a1, b1]);
            self.mesh.triangles.push([a0, b1, b0]);
        }
        let m = &mut self.mesh.material_slots;
        m.resize(m.len() + 2 * n as usize, material);
    }

    /// Adds the segment `from -> from + dir * len` of width `w` to `tube`
    /// (a new tube if `NONE`); returns the tube id.
    #[allow(clippy::too_many_arguments)]
    pub fn segment(
        &mut self,
        tube: u32,
        from: Vec3,
        dir: Vec3,
        len: f32,
        w: f32,
        left: Vec3,
        material: u16,
    ) -> u32 {
        let r = (w * 0.5).max(0.0);
        let to = from + dir * len;
        self.stats.segments += 1;
        if tube == NONE {
            let mut reference = left;
            let ring = self.ring(from, dir, &mut reference, r, 0.0);
            let t = Tube {
                ring,
                ring_pos: from,
                ring_ref: reference,
                v: 0.0,
                end: to,
                end_h: dir,
                end_w: w,
                merged: 1,
                material,
            };
            self.stats.branches += 1;
            return match self.free.pop() {
                Some(id) => {
                    self.tubes[id as usize] = t;
                    id
                }
                None => {
                    self.tubes.push(t);
                    (self.tubes.len() - 1) as u32
                }
            };
        }
        let mut t = self.tubes[tube as usize];
        let straight = t.end_h.dot(dir) >= self.cos_merge;
        if t.merged < self.detail.max_merge && straight && t.material == material {
            t.end = to;
            t.end_h = dir;
            t.end_w = w;
            t.merged += 1;
        } else {
            let mut tangent = t.end_h + dir;
            tangent = if tangent.length_squared() > 1e-8 {
                tangent.normalize()
            } else {
                dir
            };
            t = self.advance(t, tangent, r);
            t.end = to;
            t.end_h = dir;
            t.end_w = w;
            t.merged = 1;
            t.material = material;
        }
        self.tubes[tube as usize] = t;
        tube
    }

    /// Emits the ring at `t.end` and the span from the previous ring.
    fn advance(&mut self, mut t: Tube, tangent: Vec3, radius: f32) -> Tube {
        let d = t.end.distance(t.ring_pos);
        let circumference = std::f32::consts::TAU * radius.max(t.end_w * 0.5).max(1e-6);
        t.v += d / circumference;
        let mut reference = t.ring_ref;
        let ring = self.ring(t.end, tangent, &mut reference, radius, t.v);
        self.connect(t.ring, ring, t.material);
        t.ring = ring;
        t.ring_pos = t.end;
        t.ring_ref = reference;
        t
    }

    /// Closes `tube`: its tip ring and cap.
    pub fn end_tube(&mut self, tube: u32) {
        if tube == NONE {
            return;
        }
        let t = self.tubes[tube as usize];
        let r = t.end_w * 0.5;
        let t = self.advance(t, t.end_h, r);
        if self.detail.tip_caps && r > 0.0 {
            let tip = self.mesh.positions.len() as u32;
            self.mesh.positions.push(t.end + t.end_h * (r * 0.5));
            self.mesh.normals.push(t.end_h);
            self.mesh.uvs.push(Vec2::new(0.5, t.v + 0.25));
            for k in 0..self.detail.sides {
                self.mesh.triangles.push([t.ring + k, t.ring + k + 1, tip]);
                self.mesh.material_slots.push(t.material);
            }
        }
        self.free.push(tube);
    }

    /// Decides whether the next leaf is kept; returns its scale if so.
    pub fn next_leaf(&mut self) -> Option<f32> {
        let k = self.leaf_index;
        self.leaf_index += 1;
        if self.detail.leaf_keep >= 1.0 {
            return Some(1.0);
        }
        if unit_from_hash(mix64(k ^ 0x6c65_6166)) < self.detail.leaf_keep as f64 {
            Some(self.leaf_scale)
        } else {
            self.stats.leaves_pruned += 1;
            None
        }
    }

    fn count_leaf(&mut self, slot: u16) {
        if slot == SLOT_FLOWER {
            self.stats.flowers += 1;
        } else {
            self.stats.leaves += 1;
        }
    }

    /// Places predefined surface `id` at `pos` in the frame (right, h, u).
    #[allow(clippy::too_many_arguments)]
    pub fn surface(
        &mut self,
        id: usize,
        pos: Vec3,
        right: Vec3,
        h: Vec3,
        u: Vec3,
        scale: f32,
        material: Option<u16>,
    ) {
        let s = &self.surfaces[id.min(self.surfaces.len() - 1)];
        let slot = material.unwrap_or(s.slot);
        let base = self.mesh.positions.len() as u32;
        let m = &mut self.mesh;
        for (p, n) in s.positions.iter().zip(&s.normals) {
            m.positions
                .push(pos + (right * p.x + h * p.y + u * p.z) * scale);
            m.normals
                .push((right * n.x + h * n.y + u * n.z).normalize_or_zero());
        }
        m.uvs.extend_from_slice(&s.uvs);
        m.triangles
            .extend(s.triangles.iter().map(|t| t.map(|i| i + base)));
        let len = m.material_slots.len() + s.triangles.len();
        m.material_slots.resize(len, slot);
        self.count_leaf(slot);
    }

    /// A leaf card: a quad `size` long along `h` (from `pos`) and `size`
    /// wide along `right`, facing `u`, its UVs one cell of a `cells x
    /// cells` atlas (cell chosen by a hash of the leaf's index; `v` from
    /// the base to the tip, as the atlas draws its leaves).
    pub fn card(&mut self, pos: Vec3, [right, h, u]: [Vec3; 3], size: f32, cells: u32, slot: u16) {
        let n = cells.max(1);
        let k = (mix64(self.leaf_index ^ 0x6361_7264) % (n as u64 * n as u64)) as u32;
        let (cx, row) = ((k % n) as f32, (k / n) as f32);
        let (u0, u1) = (cx / n as f32, (cx + 1.0) / n as f32);
        let (v0, v1) = (1.0 - (row + 1.0) / n as f32, 1.0 - row / n as f32);
        let base = self.mesh.positions.len() as u32;
        let half = right * (0.5 * size);
        let tip = h * size;
        let m = &mut self.mesh;
        m.positions
            .extend([pos - half, pos + half, pos + half + tip, pos - half + tip]);
        m.normals.extend([u.normalize_or_zero(); 4]);
        m.uvs.extend([
            Vec2::new(u0, v0),
            Vec2::new(u1, v0),
            Vec2::new(u1, v1),
            Vec2::new(u0, v1),
        ]);
        m.triangles
            .extend([[base, base + 1, base + 2], [base, base + 2, base + 3]]);
        m.material_slots.extend([slot; 2]);
        self.count_leaf(slot);
    }

    /// Triangulates a polygon (ear clipping in its best-fit plane), scaled
    /// by `scale` about its first vertex.
    pub fn polygon(&mut self, verts: &[Vec3], scale: f32, slot: u16) {
        if verts.len() < 3 {
            return;
        }
        // Newell's normal: robust for non-planar, non-convex outlines.
        let mut n = Vec3::ZERO;
        for (i, &a) in verts.iter().enumerate() {
            let b = verts[(i + 1) % verts.len()];
            n += Vec3::new(
                (a.y - b.y) * (a.z + b.z),
                (a.z - b.z) * (a.x + b.x),
                (a.x - b.x) * (a.y + b.y),
            );
        }
        if n.length_squared() < 1e-20 {
            return;
        }
        let n = n.normalize();
        let e1 = n.any_orthonormal_vector();
        let e2 = n.cross(e1);
        let origin = verts[0];
        self.poly2.clear();
        self.poly2.extend(
            verts
                .iter()
                .map(|&p| Vec2::new((p - origin).dot(e1), (p - origin).dot(e2))),
        );
        let (lo, hi) = self
            .poly2
            .iter()
            .fold((Vec2::MAX, Vec2::MIN), |(lo, hi), &p| {
                (lo.min(p), hi.max(p))
            });
        let extent = (hi - lo).max(Vec2::splat(1e-12));
        let base = self.mesh.positions.len() as u32;
        for (k, &p) in verts.iter().enumerate() {
            self.mesh.positions.push(origin + (p - origin) * scale);
            self.mesh.normals.push(n);
            self.mesh.uvs.push((self.poly2[k] - lo) / extent);
        }
        let before = self.mesh.triangles.len();
        ear_clip(&self.poly2, verts, &mut self.idx, |a, b, c| {
            self.mesh.triangles.push([base + a, base + b, base + c]);
        });
        let added = self.mesh.triangles.len() - before;
        let len = self.mesh.material_slots.len() + added;
        self.mesh.material_slots.resize(len, slot);
        self.count_leaf(slot);
    }
}

/// Ear clipping of a counter-clockwise simple polygon `p` (the 2D
/// projection of `q`); falls back to a fan when no ear is found
/// (self-intersecting outlines). Of all ears it clips the one with the
/// shortest diagonal in 3D, so strips such as bent grass blades are cut
/// across, not fanned along (a fan's long chords would cut corners of the
/// bend).
fn ear_clip(p: &[Vec2], q: &[Vec3], idx: &mut Vec<u32>, mut emit: impl FnMut(u32, u32, u32)) {
    let cross = |a: Vec2, b: Vec2, c: Vec2| (b - a).perp_dot(c - a);
    idx.clear();
    idx.extend(0..p.len() as u32);
    // Drop repeated consecutive points (F and `.` may record the same one).
    idx.dedup_by(|a, b| q[*a as usize].distance_squared(q[*b as usize]) < 1e-14);
    while idx.len() > 1
        && q[idx[0] as usize].distance_squared(q[*idx.last().unwrap() as usize]) < 1e-14
    {
        idx.pop();
    }
    if idx.len() > 256 {
        for k in 1..idx.len().saturating_sub(1) {
            emit(idx[0], idx[k], idx[k + 1]);
        }
        return;
    }
    while idx.len() > 3 {
        let m = idx.len();
        let mut best: Option<(usize, f32)> = None;
        for k in 0..m {
            let (ia, ib, ic) = (idx[(k + m - 1) % m], idx[k], idx[(k + 1) % m]);
            let (a, b, c) = (p[ia as usize], p[ib as usize], p[ic as usize]);
            if cross(a, b, c) <= 0.0 {
                continue;
            }
            let diagonal = q[ia as usize].distance_squared(q[ic as usize]);
            if best.is_some_and(|(_, d)| d <= diagonal) {
                continue;
            }
            let inside = idx.iter().any(|&j| {
                if j == ia || j == ib || j == ic {
                    return false;
                }
                let v = p[j as usize];
                cross(a, b, v) >= 0.0 && cross(b, c, v) >= 0.0 && cross(c, a, v) >= 0.0
            });
            if !inside {
                best = Some((k, diagonal));
            }
        }
        let Some((k, _)) = best else { break };
        let m = idx.len();
        emit(idx[(k + m - 1) % m], idx[k], idx[(k + 1) % m]);
        idx.remove(k);
    }
    for k in 1..idx.len().saturating_sub(1) {
        if cross(
            p[idx[0] as usize],
            p[idx[k] as usize],
            p[idx[k + 1] as usize],
        )
        .abs()
            > 0.0
        {
            emit(idx[0], idx[k], idx[k + 1]);
        }
    }
}

/// A surface from an outline: rows across the length `y` in 0..1 with a
/// half width and a height per row; vertices left, middle, right.
fn ribbon(
    rows: usize,
    half_width: impl Fn(f32) -> f32,
    height: impl Fn(f32, f32) -> f32,
    slot: u16,
) -> Surface {
    let mut s = Surface {
        positions: vec![Vec3::ZERO],
        normals: Vec::new(),
        uvs: vec![Vec2::new(0.5, 0.0)],
        triangles: Vec::new(),
        slot,
    };
    for i in 1..rows {
        let y = i as f32 / rows as f32;
        let w = half_width(y);
        for x in [-w, 0.0, w] {
            s.positions.push(Vec3::new(x, y, height(x, y)));
            s.uvs
                .push(Vec2::new(0.5 + x / (2.0 * w.max(1e-6)) * 0.5 + 0.0, y));
        }
    }
    s.positions.push(Vec3::new(0.0, 1.0, height(0.0, 1.0)));
    s.uvs.push(Vec2::new(0.5, 1.0));
    let row = |i: usize, c: u32| (1 + 3 * (i - 1)) as u32 + c;
    let tip = (s.positions.len() - 1) as u32;
    s.triangles.push([0, row(1, 1), row(1, 0)]);
    s.triangles.push([0, row(1, 2), row(1, 1)]);
    for i in 1..rows - 1 {
        for c in 0..2 {
            let (a, b, cc, d) = (row(i, c), row(i, c + 1), row(i + 1, c), row(i + 1, c + 1));
            s.triangles.push([a, b, d]);
            s.triangles.push([a, d, cc]);
        }
    }
    s.triangles.push([row(rows - 1, 0), row(rows - 1, 1), tip]);
    s.triangles.push([row(rows - 1, 1), row(rows - 1, 2), tip]);
    // Wind every triangle to face +z (the turtle's up), then smooth normals.
    for t in &mut s.triangles {
        let [a, b, c] = t.map(|i| s.positions[i as usize]);
        if (b - a).cross(c - a).z < 0.0 {
            t.swap(1, 2);
        }
    }
    let mut normals = vec![Vec3::ZERO; s.positions.len()];
    for t in &s.triangles {
        let [a, b, c] = t.map(|i| s.positions[i as usize]);
        let f = (b - a).cross(c - a);
        for &i in t {
            normals[i as usize] += f;
        }
    }
    s.normals = normals
        .into_iter()
        .map(|n| n.normalize_or(Vec3::Z))
        .collect();
    s
}

/// A pointed leaf one unit long, 0.36 wide, folded along its midrib.
fn leaf_surface() -> Surface {
    ribbon(
        8,
        |y| 0.18 * (std::f32::consts::PI * y).sin().powf(0.8),
        |x, y| -0.25 * x.abs() - 0.05 * y * y,
        SLOT_LEAF,
    )
}

/// A rounded petal one unit long, cupped upwards.
fn petal_surface() -> Surface {
    ribbon(
        6,
        |y| {
            0.3 * (std::f32::consts::PI * (0.15 + 0.85 * y))
                .sin()
                .max(0.05)
                .powf(0.6)
        },
        |x, y| 0.15 * y * y + 0.3 * x * x,
        SLOT_FLOWER,
    )
}
