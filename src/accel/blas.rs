//! Bottom-level BVH over one mesh's triangles.

use std::time::Duration;

use glam::{Vec3, Vec3A};
use obvhs::{
    BvhBuildParams, aabb::Aabb, cwbvh::CwBvh, cwbvh::builder::build_cwbvh, ray::Ray, ray::RayHit,
};

/// A triangle with precomputed edges, corners in the mesh's order.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Tri {
    pub v0: Vec3A,
    pub e1: Vec3A,
    pub e2: Vec3A,
}

impl Tri {
    pub fn new(p0: Vec3, p1: Vec3, p2: Vec3) -> Tri {
        Tri {
            v0: p0.into(),
            e1: (p1 - p0).into(),
            e2: (p2 - p0).into(),
        }
    }

    /// Möller–Trumbore, two-sided: `(t, u, v)` with `t` in `[tmin, tmax]`.
    #[inline]
    pub fn intersect(&self, ray: &Ray) -> Option<(f32, f32, f32)> {
        let p = ray.direction.cross(self.e2);
        let det = self.e1.dot(p);
        if det == 0.0 {
            return None;
        }
        let inv = 1.0 / det;
        let s = ray.origin - self.v0;
        let u = s.dot(p) * inv;
        let q = s.cross(self.e1);
        let v = ray.direction.dot(q) * inv;
        let t = self.e2.dot(q) * inv;
        // Written so that NaN fails every test.
        if u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t >= ray.tmin && t <= ray.tmax {
            Some((t, u, v))
        } else {
            None
        }
    }
}

/// Bottom-level BVH over one mesh. Triangles with an index out of range or a
/// non-finite corner are left out (they can never be hit); zero-area
/// triangles are kept and never hit.
pub struct Blas {
    bvh: CwBvh,
    /// Triangles in BVH slot order.
    tris: Vec<Tri>,
    /// Original triangle index per slot.
    ids: Vec<u32>,
    bounds: Aabb,
    triangle_count: usize,
}

impl Blas {
    pub fn build(positions: &[Vec3], triangles: &[[u32; 3]]) -> Blas {
        let mut tris = Vec::with_capacity(triangles.len());
        let mut ids = Vec::with_capacity(triangles.len());
        let mut boxes = Vec::with_capacity(triangles.len());
        for (i, t) in triangles.iter().enumerate() {
            let Some(c) = corners(positions, t) else {
                continue;
            };
            let mut b = Aabb::from_point(c[0].into());
            b.extend(c[1].into());
            b.extend(c[2].into());
            tris.push(Tri::new(c[0], c[1], c[2]));
            ids.push(i as u32);
            boxes.push(b);
        }
        let bounds = boxes.iter().fold(Aabb::INVALID, |a, b| a.union(b));
        let bvh = if boxes.is_empty() {
            CwBvh::default()
        } else {
            build_cwbvh(
                &boxes,
                BvhBuildParams::medium_build(),
                &mut Duration::default(),
            )
        };
        let tris: Vec<Tri> = bvh
            .primitive_indices
            .iter()
            .map(|&i| tris[i as usize])
            .collect();
        let ids: Vec<u32> = bvh
            .primitive_indices
            .iter()
            .map(|&i| ids[i as usize])
            .collect();
        Blas {
            bvh,
            tris,
            ids,
            bounds,
            triangle_count: triangles.len(),
        }
    }

    /// Bounds of the triangles that can be hit (`Aabb::INVALID` when none).
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// Triangles given to [`Blas::build`].
    pub fn triangle_count(&self) -> usize {
        self.triangle_count
    }

    /// Bytes held: nodes plus triangle data.
    pub fn memory_bytes(&self) -> usize {
        self.node_bytes() + self.triangle_bytes()
    }

    pub(crate) fn node_bytes(&self) -> usize {
        self.bvh.nodes.len() * std::mem::size_of::<obvhs::cwbvh::node::CwBvhNode>()
    }

    pub(crate) fn triangle_bytes(&self) -> usize {
        self.tris.len() * std::mem::size_of::<Tri>() + self.ids.len() * 4
    }

    pub(crate) fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }

    /// Closest hit in instance space: `(t, u, v, original prim)`.
    #[inline]
    pub(crate) fn intersect(&self, ray: &Ray) -> Option<(f32, f32, f32, u32)> {
        if self.tris.is_empty() {
            return None;
        }
        let mut rh = RayHit::none();
        let mut best = None;
        self.bvh.ray_traverse(*ray, &mut rh, |r, slot| {
            match self.tris[slot].intersect(r) {
                Some((t, u, v)) if t < r.tmax => {
                    best = Some((t, u, v, self.ids[slot]));
                    t
                }
                _ => f32::INFINITY,
            }
        });
        best
    }

    /// Any hit in instance space.
    #[inline]
    pub(crate) fn occluded(&self, ray: &Ray) -> bool {
        if self.tris.is_empty() {
            return false;
        }
        !self
            .bvh
            .ray_traverse_miss(*ray, |r, slot| match self.tris[slot].intersect(r) {
                Some((t, _, _)) => t,
                None => f32::INFINITY,
            })
    }
}

/// The three corners of a triangle, or None if an index is out of range or a
/// corner is not finite.
pub(crate) fn corners(positions: &[Vec3], t: &[u32; 3]) -> Option<[Vec3; 3]> {
    let c = [
        *positions.get(t[0] as usize)?,
        *positions.get(t[1] as usize)?,
        *positions.get(t[2] as usize)?,
    ];
    c.iter().all(|p| p.is_finite()).then_some(c)
}
