//! The baseline: obvhs's own closure traversal (Bvh2 TLAS over instance
//! world boxes, CwBvh BLAS, precomputed-edge Möller–Trumbore), as measured
//! in OBVHS.md section 8. Kept for benches and as a second opinion in
//! tests; renderers use `sylva::accel::TwoLevelBvh`.
//!
//! Shared by tests/, benches/ and examples/ through `#[path]`; each uses a
//! part of it.
#![allow(dead_code)]

use std::time::Duration;

use glam::{Vec3, Vec3A};
use rayon::prelude::*;

use obvhs::{
    BvhBuildParams, aabb::Aabb, bvh2::Bvh2, bvh2::builder::build_bvh2, cwbvh::CwBvh,
    cwbvh::builder::build_cwbvh, ray::Ray, ray::RayHit,
};
use sylva::accel::{Hit, Instance, local_ray, triangle_corners, world_box};
use sylva::geometry::primitives::Analytic;

/// A triangle with precomputed edges, corners in the mesh's order.
#[derive(Clone, Copy, Debug)]
pub struct Tri {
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
pub struct RefBlas {
    bvh: CwBvh,
    /// Triangles in BVH slot order.
    tris: Vec<Tri>,
    /// Original triangle index per slot.
    ids: Vec<u32>,
    bounds: Aabb,
    triangle_count: usize,
}

impl RefBlas {
    pub fn build(positions: &[Vec3], triangles: &[[u32; 3]]) -> RefBlas {
        let mut tris = Vec::with_capacity(triangles.len());
        let mut ids = Vec::with_capacity(triangles.len());
        let mut boxes = Vec::with_capacity(triangles.len());
        for (i, t) in triangles.iter().enumerate() {
            let Some(c) = triangle_corners(positions, t) else {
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
        RefBlas {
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

    /// Triangles given to [`RefBlas::build`].
    pub fn triangle_count(&self) -> usize {
        self.triangle_count
    }

    /// Bytes held: nodes plus triangle data.
    pub fn memory_bytes(&self) -> usize {
        self.node_bytes() + self.triangle_bytes()
    }

    pub fn node_bytes(&self) -> usize {
        self.bvh.nodes.len() * std::mem::size_of::<obvhs::cwbvh::node::CwBvhNode>()
    }

    pub fn triangle_bytes(&self) -> usize {
        self.tris.len() * std::mem::size_of::<Tri>() + self.ids.len() * 4
    }

    pub fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }

    /// Closest hit in instance space: `(t, u, v, original prim)`.
    #[inline]
    pub fn intersect(&self, ray: &Ray) -> Option<(f32, f32, f32, u32)> {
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
    pub fn occluded(&self, ray: &Ray) -> bool {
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

/// Instanced meshes plus analytic primitives.
///
/// Instances whose BLAS index is out of range or whose BLAS holds no
/// triangle are kept in [`RefScene::instances`] but are not in the TLAS (they
/// can never be hit); [`RefScene::skipped_instances`] counts them.
pub struct RefScene {
    blas: Vec<RefBlas>,
    instances: Vec<Instance>,
    analytic: Vec<Analytic>,
    analytic_boxes: Vec<Aabb>,
    tlas: Bvh2,
    /// World box per TLAS primitive slot.
    tlas_boxes: Vec<Aabb>,
    /// Instance index per TLAS primitive slot.
    tlas_ids: Vec<u32>,
    bounds: Aabb,
    skipped: usize,
}

impl RefScene {
    pub fn build(
        blas: Vec<RefBlas>,
        instances: Vec<Instance>,
        analytic: Vec<Analytic>,
    ) -> RefScene {
        let boxes: Vec<Option<Aabb>> = instances
            .par_iter()
            .map(|inst| {
                let b = blas.get(inst.blas() as usize)?;
                if b.is_empty() {
                    return None;
                }
                Some(world_box(inst, &b.bounds()))
            })
            .collect();
        let skipped = boxes.iter().filter(|b| b.is_none()).count();
        let (ids, aabbs): (Vec<u32>, Vec<Aabb>) = boxes
            .iter()
            .enumerate()
            .filter_map(|(i, b)| b.map(|b| (i as u32, b)))
            .unzip();
        let tlas = if aabbs.is_empty() {
            Bvh2::default()
        } else {
            build_bvh2(
                &aabbs,
                BvhBuildParams::medium_build(),
                &mut Duration::default(),
            )
        };
        let tlas_boxes = tlas
            .primitive_indices
            .iter()
            .map(|&i| aabbs[i as usize])
            .collect();
        let tlas_ids = tlas
            .primitive_indices
            .iter()
            .map(|&i| ids[i as usize])
            .collect();
        let analytic_boxes: Vec<Aabb> = analytic.iter().map(|a| a.aabb()).collect();
        let bounds = aabbs
            .iter()
            .chain(analytic_boxes.iter())
            .fold(Aabb::INVALID, |a, b| a.union(b));
        RefScene {
            blas,
            instances,
            analytic,
            analytic_boxes,
            tlas,
            tlas_boxes,
            tlas_ids,
            bounds,
            skipped,
        }
    }

    /// Closest hit in `[ray.tmin, ray.tmax]`; on a miss `!is_hit()` and
    /// `t == ray.tmax`.
    pub fn intersect(&self, ray: &Ray) -> Hit {
        let mut hit = Hit::none(ray.tmax);
        let mut r = *ray;
        for (i, a) in self.analytic.iter().enumerate() {
            if self.analytic_boxes[i].intersect_ray(&r) > r.tmax {
                continue;
            }
            if let Some((t, uv)) = a.intersect(&r)
                && t >= r.tmin
                && t < r.tmax
            {
                r.tmax = t;
                hit = Hit {
                    t,
                    u: uv.x,
                    v: uv.y,
                    instance: Hit::ANALYTIC,
                    prim: i as u32,
                    path: Hit::NO_PATH,
                };
            }
        }
        if self.tlas_ids.is_empty() {
            return hit;
        }
        let mut rh = RayHit::none();
        self.tlas.ray_traverse(r, &mut rh, |r, slot| {
            if self.tlas_boxes[slot].intersect_ray(r) >= r.tmax {
                return f32::INFINITY;
            }
            let id = self.tlas_ids[slot];
            let inst = &self.instances[id as usize];
            let lr = local_ray(inst, r);
            match self.blas[inst.blas() as usize].intersect(&lr) {
                Some((t, u, v, prim)) if t < r.tmax => {
                    hit = Hit {
                        t,
                        u,
                        v,
                        instance: id,
                        prim,
                        path: Hit::NO_PATH,
                    };
                    t
                }
                _ => f32::INFINITY,
            }
        });
        hit
    }

    /// Whether anything is hit in `[ray.tmin, ray.tmax)`; stops at the first hit.
    pub fn occluded(&self, ray: &Ray) -> bool {
        for (i, a) in self.analytic.iter().enumerate() {
            if self.analytic_boxes[i].intersect_ray(ray) > ray.tmax {
                continue;
            }
            if let Some((t, _)) = a.intersect(ray)
                && t >= ray.tmin
                && t < ray.tmax
            {
                return true;
            }
        }
        if self.tlas_ids.is_empty() {
            return false;
        }
        !self.tlas.ray_traverse_miss(*ray, |r, slot| {
            if self.tlas_boxes[slot].intersect_ray(r) >= r.tmax {
                return f32::INFINITY;
            }
            let inst = &self.instances[self.tlas_ids[slot] as usize];
            if self.blas[inst.blas() as usize].occluded(&local_ray(inst, r)) {
                r.tmin
            } else {
                f32::INFINITY
            }
        })
    }

    pub fn instances(&self) -> &[Instance] {
        &self.instances
    }

    pub fn blas(&self, i: u32) -> &RefBlas {
        &self.blas[i as usize]
    }

    pub fn blas_count(&self) -> usize {
        self.blas.len()
    }

    pub fn analytic(&self) -> &[Analytic] {
        &self.analytic
    }

    /// Instances left out of the TLAS (bad BLAS index or empty BLAS).
    pub fn skipped_instances(&self) -> usize {
        self.skipped
    }

    /// World bounds of everything that can be hit.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }
}
