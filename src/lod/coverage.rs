//! Coverage: the fraction of parallel rays a mesh stops, averaged over a
//! fixed set of view directions. It is what a distant, sub-pixel-detailed
//! object shows of itself (how much sky or ground shows through a crown),
//! so coarse levels of aggregate foliage are made to keep it (Cook,
//! Halstead, Planck and Ryu 2007: pruning must preserve the object's
//! appearance, not only its shape).

use crate::accel::{Blas, Instance, Ray, TwoLevelBvh};
use crate::geometry::Mesh;
use glam::{Affine3A, Vec3, Vec3A};
use obvhs::BvhBuildParams;
use rayon::prelude::*;

/// Rays per side of the grid cast per direction.
const GRID: usize = 48;

/// View directions (unit, pointing from the viewer): 8 azimuths 5 and 25
/// degrees above the horizon (the views of a landscape), 8 at 55 degrees
/// (the sun's and aerial views' elevations) and one from straight above.
pub fn directions() -> Vec<Vec3> {
    let ring = |count: usize, elevation: f32, phase: f32| {
        (0..count).map(move |i| {
            let az = phase + i as f32 * std::f32::consts::TAU / count as f32;
            let (se, ce) = elevation.to_radians().sin_cos();
            -Vec3::new(ce * az.cos(), se, ce * az.sin())
        })
    };
    ring(8, 5.0, 0.0)
        .chain(ring(8, 25.0, 0.2))
        .chain(ring(8, 55.0, 0.4))
        .chain(std::iter::once(Vec3::NEG_Y))
        .collect()
}

/// A mesh's coverage measured on a fixed grid of rays per direction, the
/// grid spanning the bounding box `bounds` seen from that direction (pass
/// the finest level's box so every level is measured on the same rays).
/// Returns the fraction of rays that hit per direction of [`directions`].
pub fn coverage(mesh: &Mesh, bounds: (Vec3, Vec3)) -> Coverage {
    let none = Coverage(vec![0.0; directions().len()]);
    if mesh.triangles.is_empty() {
        return none;
    }
    // A quick build: the BVH serves one measurement of 53,000 rays.
    let params = BvhBuildParams {
        max_prims_per_leaf: 8,
        ..BvhBuildParams::fastest_build()
    };
    let blas = Blas::build_with(&mesh.positions, &mesh.triangles, params);
    let Ok(inst) = Instance::new(&Affine3A::IDENTITY, 0) else {
        return none;
    };
    let scene = TwoLevelBvh::build(vec![blas], vec![inst], vec![]);
    let dirs = directions();
    // Collected in order and summed in order: the same value for any
    // thread count.
    Coverage(
        dirs.par_iter()
            .map(|&d| coverage_along(&scene, bounds, d))
            .collect(),
    )
}

/// Fractions of rays stopped, one per direction of [`directions`].
#[derive(Clone, Debug, PartialEq)]
pub struct Coverage(pub Vec<f64>);

impl Coverage {
    /// The mean over directions (summed in order: the same for any thread
    /// count).
    pub fn mean(&self) -> f64 {
        self.0.iter().sum::<f64>() / self.0.len().max(1) as f64
    }

    /// Means over the rings of directions that differ only in azimuth (5,
    /// 25 and 55 degrees up): what a forest of randomly turned instances
    /// shows from each elevation.
    pub fn by_elevation(&self) -> [f64; 3] {
        let mean = |r: std::ops::Range<usize>| {
            let n = r.len() as f64;
            self.0.get(r).map_or(0.0, |v| v.iter().sum::<f64>() / n)
        };
        [mean(0..8), mean(8..16), mean(16..24)]
    }

    /// The middle of the range of this coverage's ratios to `full` over the
    /// elevations: 1 where the largest excess and the largest shortfall are
    /// equal, which is where [`Coverage::error_against`] is least for a
    /// family of levels whose coverage grows at every elevation together.
    pub fn midrange_ratio(&self, full: &Coverage) -> f64 {
        let ratios = self
            .by_elevation()
            .into_iter()
            .zip(full.by_elevation())
            .filter(|&(_, f)| f > 0.0)
            .map(|(c, f)| c / f);
        let (lo, hi) = ratios.fold((f64::INFINITY, 0.0f64), |(lo, hi), r| {
            (lo.min(r), hi.max(r))
        });
        if lo.is_finite() { 0.5 * (lo + hi) } else { 1.0 }
    }

    /// The largest relative difference from `full` over the elevations
    /// ([`Coverage::by_elevation`]), the 55-degree ring's counted at half:
    /// a landscape is seen from near the horizon, while what the steep ring
    /// stands for (shadows cast by the sun, aerial views) is the sum of
    /// many instances turned every way, and the limit is stated for the
    /// views.
    pub fn error_against(&self, full: &Coverage) -> f64 {
        const WEIGHT: [f64; 3] = [1.0, 1.0, 0.5];
        self.by_elevation()
            .iter()
            .zip(full.by_elevation())
            .zip(WEIGHT)
            .filter(|&((_, f), _)| f > 0.0)
            .map(|((&c, f), w)| w * (c - f).abs() / f)
            .fold(0.0, f64::max)
    }
}

/// Fraction of a `GRID` x `GRID` grid of rays along `d` over the box's
/// projection that hits `scene`.
fn coverage_along(scene: &TwoLevelBvh, (lo, hi): (Vec3, Vec3), d: Vec3) -> f64 {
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

    fn scene_of(mesh: &Mesh) -> TwoLevelBvh {
        let blas = Blas::build(&mesh.positions, &mesh.triangles);
        let inst = Instance::new(&Affine3A::IDENTITY, 0).unwrap();
        TwoLevelBvh::build(vec![blas], vec![inst], vec![])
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
        let all = coverage(&mesh, bounds).mean();
        assert!(all > 0.1 && all <= 0.25 + 2.0 / GRID as f64, "{all}");
    }
}
