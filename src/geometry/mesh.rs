//! The indexed triangle mesh every stage exchanges.
//!
//! Attributes live in parallel arrays (no per-triangle heap data): a triangle
//! is three indices into `positions` (and into `normals` / `uvs` when those
//! are present) plus a material slot.

use glam::{Affine3A, Vec2, Vec3};

/// An indexed triangle mesh.
///
/// * `normals` and `uvs` are either empty or as long as `positions`.
/// * `material_slots` is either empty (every triangle uses slot 0) or has one
///   entry per triangle. A slot is resolved to a named material by whoever
///   places the mesh (a `[[mesh]]` entry, a species: slot 0 bark, 1 leaf,
///   2 flower, by convention of the L-system turtle).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    pub uvs: Vec<Vec2>,
    pub triangles: Vec<[u32; 3]>,
    pub material_slots: Vec<u16>,
}

/// Counts a mesh reports about itself.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MeshStats {
    pub vertices: usize,
    pub triangles: usize,
}

impl Mesh {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn stats(&self) -> MeshStats {
        MeshStats {
            vertices: self.positions.len(),
            triangles: self.triangles.len(),
        }
    }

    pub fn has_normals(&self) -> bool {
        !self.normals.is_empty()
    }

    pub fn has_uvs(&self) -> bool {
        !self.uvs.is_empty()
    }

    /// Material slot of triangle `t` (0 when the mesh carries no slots).
    pub fn slot(&self, t: usize) -> u16 {
        self.material_slots.get(t).copied().unwrap_or(0)
    }

    /// Corner positions of triangle `t`.
    pub fn corners(&self, t: usize) -> [Vec3; 3] {
        let [a, b, c] = self.triangles[t];
        [
            self.positions[a as usize],
            self.positions[b as usize],
            self.positions[c as usize],
        ]
    }

    /// Appends `other`, offsetting its indices. An attribute present on one
    /// side only is padded on the other: a zero normal means "use the flat
    /// face normal", a missing UV becomes (0, 0), a missing slot 0.
    pub fn append(&mut self, other: &Mesh) {
        let base = self.positions.len();
        let tris = self.triangles.len();
        let normals = self.has_normals() || other.has_normals();
        let uvs = self.has_uvs() || other.has_uvs();
        let slots = !self.material_slots.is_empty() || !other.material_slots.is_empty();
        self.positions.extend_from_slice(&other.positions);
        if normals {
            self.normals.resize(base, Vec3::ZERO);
            self.normals.extend_from_slice(&other.normals);
            self.normals.resize(self.positions.len(), Vec3::ZERO);
        }
        if uvs {
            self.uvs.resize(base, Vec2::ZERO);
            self.uvs.extend_from_slice(&other.uvs);
            self.uvs.resize(self.positions.len(), Vec2::ZERO);
        }
        self.triangles
            .extend(other.triangles.iter().map(|t| t.map(|i| i + base as u32)));
        if slots {
            self.material_slots.resize(tris, 0);
            self.material_slots.extend_from_slice(&other.material_slots);
            self.material_slots.resize(self.triangles.len(), 0);
        }
    }

    /// Applies `world_from_object` to positions and (by the inverse
    /// transpose) to normals.
    pub fn transform(&mut self, world_from_object: &Affine3A) {
        for p in &mut self.positions {
            *p = world_from_object.transform_point3(*p);
        }
        if self.has_normals() {
            let n_from = world_from_object.matrix3.inverse().transpose();
            for n in &mut self.normals {
                *n = Vec3::from(n_from * glam::Vec3A::from(*n)).normalize_or_zero();
            }
        }
    }

    /// Sums the triangles' areas.
    pub fn area(&self) -> f64 {
        (0..self.triangles.len())
            .map(|t| {
                let [a, b, c] = self.corners(t);
                0.5 * (b - a).cross(c - a).length() as f64
            })
            .sum()
    }

    /// Area-weighted vertex normals from the faces (for meshes without any).
    pub fn compute_vertex_normals(&mut self) {
        let mut n = vec![Vec3::ZERO; self.positions.len()];
        for t in &self.triangles {
            let [a, b, c] = t.map(|i| self.positions[i as usize]);
            let f = (b - a).cross(c - a);
            for &i in t {
                n[i as usize] += f;
            }
        }
        for v in &mut n {
            *v = v.normalize_or_zero();
        }
        self.normals = n;
    }

    /// Axis-aligned bounds of the positions, or `None` for an empty mesh.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let first = *self.positions.first()?;
        Some(
            self.positions
                .iter()
                .fold((first, first), |(lo, hi), &p| (lo.min(p), hi.max(p))),
        )
    }
}
