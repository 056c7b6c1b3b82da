//! The whole world: a TLAS over instance world bounds, the BLAS list and the
//! analytic primitives.

use std::time::Duration;

use glam::Vec3A;
use obvhs::{
    BvhBuildParams, aabb::Aabb, bvh2::Bvh2, bvh2::builder::build_bvh2, ray::Ray, ray::RayHit,
};
use rayon::prelude::*;

use super::{Blas, Hit, Instance};
use crate::geometry::primitives::Analytic;

/// Bytes and counts of a built [`Scene`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MemoryReport {
    /// Instance records (52 bytes each).
    pub instance_bytes: usize,
    /// TLAS nodes and its instance-index array.
    pub tlas_bytes: usize,
    /// BLAS nodes, summed over BLAS.
    pub blas_node_bytes: usize,
    /// BLAS triangle data (positions / edges and triangle ids).
    pub blas_triangle_bytes: usize,
    /// Analytic primitives.
    pub analytic_bytes: usize,
    pub instances: usize,
    /// Triangles over all BLAS, each counted once.
    pub unique_triangles: u64,
    /// Triangles summed over instances.
    pub effective_triangles: u64,
}

impl MemoryReport {
    pub fn total_bytes(&self) -> usize {
        self.instance_bytes
            + self.tlas_bytes
            + self.blas_node_bytes
            + self.blas_triangle_bytes
            + self.analytic_bytes
    }

    /// Instance record plus TLAS share, per instance.
    pub fn bytes_per_instance(&self) -> f64 {
        (self.instance_bytes + self.tlas_bytes) as f64 / self.instances.max(1) as f64
    }
}

/// Instanced meshes plus analytic primitives.
///
/// Instances whose BLAS index is out of range or whose BLAS holds no
/// triangle are kept in [`Scene::instances`] but are not in the TLAS (they
/// can never be hit); [`Scene::skipped_instances`] counts them.
pub struct Scene {
    blas: Vec<Blas>,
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

impl Scene {
    pub fn build(blas: Vec<Blas>, instances: Vec<Instance>, analytic: Vec<Analytic>) -> Scene {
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
        Scene {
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

    pub fn blas(&self, i: u32) -> &Blas {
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

    pub fn memory(&self) -> MemoryReport {
        let mut effective = 0u64;
        for inst in &self.instances {
            if let Some(b) = self.blas.get(inst.blas() as usize) {
                effective += b.triangle_count() as u64;
            }
        }
        MemoryReport {
            instance_bytes: self.instances.len() * std::mem::size_of::<Instance>(),
            tlas_bytes: self.tlas.nodes.len() * std::mem::size_of::<obvhs::bvh2::node::Bvh2Node>()
                + self.tlas_ids.len() * 4
                + self.tlas_boxes.len() * std::mem::size_of::<Aabb>(),
            blas_node_bytes: self.blas.iter().map(|b| b.node_bytes()).sum(),
            blas_triangle_bytes: self.blas.iter().map(|b| b.triangle_bytes()).sum(),
            analytic_bytes: self.analytic.len()
                * (std::mem::size_of::<Analytic>() + std::mem::size_of::<Aabb>()),
            instances: self.instances.len(),
            unique_triangles: self.blas.iter().map(|b| b.triangle_count() as u64).sum(),
            effective_triangles: effective,
        }
    }
}

/// The ray in instance space; direction not normalised, so t carries across.
#[inline(always)]
pub(crate) fn local_ray(inst: &Instance, r: &Ray) -> Ray {
    Ray::new(
        inst.point_to_instance(r.origin),
        inst.vector_to_instance(r.direction),
        r.tmin,
        r.tmax,
    )
}

/// World AABB of an instance-space box: its 8 corners through world_from_instance.
pub(crate) fn world_box(inst: &Instance, b: &Aabb) -> Aabb {
    let m = inst.world_from_instance();
    let mut out = Aabb::INVALID;
    for c in 0..8 {
        let p = Vec3A::new(
            if c & 1 == 0 { b.min.x } else { b.max.x },
            if c & 2 == 0 { b.min.y } else { b.max.y },
            if c & 4 == 0 { b.min.z } else { b.max.z },
        );
        out.extend(m.transform_point3a(p));
    }
    out
}
