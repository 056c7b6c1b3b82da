//! Coverage: the fraction of parallel rays a mesh stops, averaged over a
//! fixed set of view directions. It is what a distant, sub-pixel-detailed
//! object shows of itself (how much sky or ground shows through a crown),
//! so coarse levels of aggregate foliage are made to keep it (Cook,
//! Halstead, Planck and Ryu 2007: pruning must preserve the object's
//! appearance, not only its shape).

use crate::accel::{Blas, Instance, Ray, Scene};
use crate::geometry::Mesh;
use glam::{Affine3A, Vec3, Vec3A};
use obvhs::BvhBuildParams;
use rayon::prelude::*;

/// Rays per side of the grid cast per direction.
const GRID: usize = 64;

/// View directions (unit, pointing from the viewer): 8 azimuths 15 degrees
/// above the horizon (the views of a landscape), 4 at 50 degrees (the sun's
/// and aerial views' elevations) and one from straight above.
pub fn directions() -> Vec<Vec3> {
    let ring = |count: usize, elevation: f32, phase: f32| {
        (0..count).map(move |i| {
            let az = phase + i as f32 * std::f32::consts::TAU / count as f32;
            let (se, ce) = elevation.to_radians().sin_cos();
            -Vec3::new(ce * az.cos(), se, ce * az.sin())
        })
    };
    ring(8, 15.0, 0.0)
        .chain(ring(4, 50.0, 0.4))
        .chain(std::iter::once(Vec3::NEG_Y))
        .collect()
}

/// A mesh's coverage measured on a fixed grid of rays per direction, the
/// grid spanning the bounding box `bounds` seen from that direction (pass
/// the finest level's box so every level is measured on the same rays).
/// Returns the mean over [`directions`] of the fraction of rays that hit.
pub fn coverage(mesh: &Mesh, bounds: (Vec3, Vec3)) -> f64 {
    if mesh.triangles.is_empty() {
        return 0.0;
    }
    // A quick build: the BVH serves one measurement of 53,000 rays.
    let params = BvhBuildParams {
        max_prims_per_leaf: 8,
        ..BvhBuildParams::fastest_build()
    };
    let blas = Blas::build_with(&mesh.positions, &mesh.triangles, params);
    let Ok(inst) = Instance::new(&Affine3A::IDENTITY, 0) else {
        return 0.0;
    };
    let scene = Scene::build(vec![blas], vec![inst], vec![]);
    let dirs = directions();
    // Collected in order and summed in order: the same value for any
    // thread count.
    let per_direction: Vec<f64> = dirs
        .par_iter()
        .map(|&d| coverage_along(&scene, bounds, d))
        .collect();
    let total: f64 = per_direction.iter().sum();
    total / dirs.len() as f64
}

/// Fraction of a `GRID` x `GRID` grid of rays along `d` over the box's
/// projection that hits `scene`.
fn coverage_along(scene: &Scene, (lo, hi): (Vec3, Vec3), d: Vec3) -> f64 {
    let c = 0.5 * (lo + hi);
    let radius = 0.5 * (hi - lo).length();
    let u = d.any_orthonormal_vector();
    let v = d.cross(u);
    let corners = (0..8).map(|i| {
        Vec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        ) - c
    });
    let (mut umin, mut umax, mut vmin, mut vmax) = (0f32, 0f32, 0f32, 0f32);
    for p in corners {
        (umin, umax) = (umin.min(p.dot(u)), umax.max(p.dot(u)));
        (vmin, vmax) = (vmin.min(p.dot(v)), vmax.max(p.dot(v)));
    }
    let start = c - d * (2.0 * radius + 1.0);
    let mut hits = 0usize;
    for j in 0..GRID {
        let y = vmin + (vmax - vmin) * (j as f32 + 0.5) / GRID as f32;
        for i in 0..GRID {
            let x = umin + (umax - umin) * (i as f32 + 0.5) / GRID as f32;
            let o = start + u * x + v * y;
            let ray = Ray::new(Vec3A::from(o), Vec3A::from(d), 0.0, f32::INFINITY);
            hits += scene.occluded(&ray) as usize;
        }
    }
    hits as f64 / (GRID * GRID) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene_of(mesh: &Mesh) -> Scene {
        let blas = Blas::build(&mesh.positions, &mesh.triangles);
        let inst = Instance::new(&Affine3A::IDENTITY, 0).unwrap();
        Scene::build(vec![blas], vec![inst], vec![])
    }

    /// A unit square in the y = 0 plane, inside a 2 x 2 box: from above it
    /// stops a quarter of the grid (to the grid's resolution); tilted to
    /// elevation e, its projection shrinks by sin(e) and so does its share
    /// of the box's (flat) projection, which shrinks alike.
    #[test]
    fn a_square_covers_its_projected_fraction() {
        let mesh = Mesh {
            positions: vec![
                Vec3::new(0.0, 0.0, 0.0),
                Vec3::new(1.0, 0.0, 0.0),
                Vec3::new(1.0, 0.0, 1.0),
                Vec3::new(0.0, 0.0, 1.0),
            ],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            ..Mesh::default()
        };
        let bounds = (Vec3::new(-1.0, 0.0, -1.0), Vec3::new(1.0, 0.0, 1.0));
        let scene = scene_of(&mesh);
        let top = coverage_along(&scene, bounds, Vec3::NEG_Y);
        assert!((top - 0.25).abs() <= 2.0 / GRID as f64, "{top}");
        // Seen along the horizon the square is edge-on: nothing is hit.
        let edge = coverage_along(&scene, bounds, Vec3::NEG_X);
        assert_eq!(edge, 0.0);
        // From any direction the square is a quarter of the flat box, whose
        // projection fits inside the grid's rectangle: at most a quarter.
        let all = coverage(&mesh, bounds);
        assert!(all > 0.1 && all <= 0.25 + 2.0 / GRID as f64, "{all}");
    }
}
