//! A synthetic forest for benches, stress tests and examples: procedural
//! tree prototypes (a trunk cylinder plus a cloud of leaf quads), instances
//! with random yaw and scale over a square, a ground quad, and pinhole
//! camera rays. Deterministic: everything is keyed by (seed, index).
//!
//! ```
//! use sylva::bench::forest;
//! let tree = forest::tree(1, 6000);
//! assert!((tree.triangles.len() as i64 - 6000).abs() <= 2);
//! let inst = forest::instances(7, 10, 100.0, 3);
//! assert_eq!(inst.len(), 10);
//! ```

use glam::{Affine3A, Quat, Vec3, Vec3A};
use rand::RngExt;
use rand_pcg::Pcg64Mcg;
use rayon::prelude::*;

use crate::accel::{Instance, Ray};

/// Positions and triangles of one mesh.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    pub positions: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
}

fn rng(seed: u64, index: u64) -> Pcg64Mcg {
    Pcg64Mcg::new(((seed as u128) << 64) | index as u128 | 1)
}

/// A tree of about `triangles` triangles: a 12-sided trunk of 8 rings and
/// leaf quads (0.3 m) scattered in an ellipsoidal crown. Height about 10 m.
pub fn tree(seed: u64, triangles: usize) -> Mesh {
    let mut r = rng(seed, u64::MAX);
    let mut m = Mesh::default();
    let (sides, rings) = (12u32, 8u32);
    let height = r.random_range(8.0..11.0f32);
    let radius = 0.2f32;
    for ring in 0..=rings {
        let y = height * 0.75 * ring as f32 / rings as f32;
        let rr = radius * (1.0 - 0.6 * ring as f32 / rings as f32);
        for s in 0..sides {
            let a = std::f32::consts::TAU * s as f32 / sides as f32;
            m.positions.push(Vec3::new(rr * a.cos(), y, rr * a.sin()));
        }
    }
    for ring in 0..rings {
        for s in 0..sides {
            let a = ring * sides + s;
            let b = ring * sides + (s + 1) % sides;
            m.triangles.push([a, b + sides, b]);
            m.triangles.push([a, a + sides, b + sides]);
        }
    }
    let crown_c = Vec3::new(0.0, height * 0.65, 0.0);
    let crown_r = Vec3::new(2.0, height * 0.35, 2.0);
    let leaves = triangles.saturating_sub(m.triangles.len()) / 2;
    for _ in 0..leaves {
        // uniform in the unit ball, then stretched
        let p = loop {
            let p = Vec3::new(
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
                r.random_range(-1.0..1.0),
            );
            if p.length_squared() <= 1.0 {
                break p;
            }
        };
        let c = crown_c + p * crown_r;
        let q = Quat::from_euler(
            glam::EulerRot::YXZ,
            r.random_range(0.0..std::f32::consts::TAU),
            r.random_range(-1.2..1.2),
            r.random_range(-0.5..0.5),
        );
        let (u, v) = (q * Vec3::X * 0.15, q * Vec3::Z * 0.15);
        let base = m.positions.len() as u32;
        m.positions
            .extend([c - u - v, c + u - v, c + u + v, c - u + v]);
        m.triangles.push([base, base + 1, base + 2]);
        m.triangles.push([base, base + 2, base + 3]);
    }
    m
}

/// A horizontal square `[0, side]^2` at y = 0, two triangles.
pub fn ground(side: f32) -> Mesh {
    Mesh {
        positions: vec![
            Vec3::ZERO,
            Vec3::new(side, 0.0, 0.0),
            Vec3::new(side, 0.0, side),
            Vec3::new(0.0, 0.0, side),
        ],
        triangles: vec![[0, 2, 1], [0, 3, 2]],
    }
}

/// `n` instances of BLAS `0..prototypes` at random positions in
/// `[0, side]^2`, random yaw, uniform scale 0.7..1.3 (parallel, keyed by index).
pub fn instances(seed: u64, n: usize, side: f32, prototypes: u32) -> Vec<Instance> {
    (0..n as u64)
        .into_par_iter()
        .map(|i| {
            let mut r = rng(seed, i);
            let p = Vec3::new(r.random_range(0.0..side), 0.0, r.random_range(0.0..side));
            let yaw = r.random_range(0.0..std::f32::consts::TAU);
            let s = r.random_range(0.7..1.3f32);
            let m = Affine3A::from_scale_rotation_translation(
                Vec3::splat(s),
                Quat::from_rotation_y(yaw),
                p,
            );
            Instance::new(&m, r.random_range(0..prototypes.max(1)))
                .expect("a scaled rotation is invertible")
        })
        .collect()
}

/// Pinhole camera rays in scanline order: `width x height`, vertical fov in
/// degrees, from `eye` towards `target` with y up. Directions are unit length.
pub fn camera_rays(width: u32, height: u32, eye: Vec3, target: Vec3, vfov_deg: f32) -> Vec<Ray> {
    let fwd = (target - eye).normalize();
    let right = fwd.cross(Vec3::Y).normalize();
    let up = right.cross(fwd);
    let h = (vfov_deg.to_radians() * 0.5).tan();
    let w = h * width as f32 / height as f32;
    let mut rays = Vec::with_capacity((width * height) as usize);
    for y in 0..height {
        for x in 0..width {
            let sx = (2.0 * (x as f32 + 0.5) / width as f32 - 1.0) * w;
            let sy = (1.0 - 2.0 * (y as f32 + 0.5) / height as f32) * h;
            let d = (fwd + right * sx + up * sy).normalize();
            rays.push(Ray::new(
                Vec3A::from(eye),
                Vec3A::from(d),
                0.0,
                f32::INFINITY,
            ));
        }
    }
    rays
}

/// The same rays in a random order (Fisher–Yates with a fixed seed).
pub fn shuffled(rays: &[Ray], seed: u64) -> Vec<Ray> {
    let mut out = rays.to_vec();
    let mut r = rng(seed, 0);
    for i in (1..out.len()).rev() {
        let j = r.random_range(0..=i);
        out.swap(i, j);
    }
    out
}

/// The issue-5 traversal forest: the three trees of 6.0k, 11.7k and 17.8k
/// triangles, `n` instances at 0.1 per m^2 (random yaw and scale, seed 42)
/// on a square of side `sqrt(n / 0.1)`, and a ground quad as the last
/// instance. The probe, the criterion bench and the Embree dump all use it,
/// so their figures are on the same scene.
pub struct BenchForest {
    pub side: f32,
    /// Tree meshes, then the ground.
    pub meshes: Vec<Mesh>,
    pub instances: Vec<Instance>,
}

/// See [`BenchForest`].
pub fn bench_forest(n: usize) -> BenchForest {
    let side = (n as f32 / 0.1).sqrt();
    let mut meshes: Vec<Mesh> = [6000, 11_700, 17_800]
        .iter()
        .enumerate()
        .map(|(i, &t)| tree(i as u64 + 1, t))
        .collect();
    meshes.push(ground(side));
    let mut instances = instances(42, n, side, 3);
    instances.push(Instance::new(&Affine3A::IDENTITY, 3).expect("the identity is invertible"));
    BenchForest {
        side,
        meshes,
        instances,
    }
}

/// The bench's 1000 x 1000 pinhole rays over a forest of side `side`, from
/// eye height at `eye` (fractions of the side; see [`parse_eye`]), 60
/// degree fov, as (coherent scanline order, shuffled with seed 7).
///
/// The centre (0.5, 0.5) is a hard place for Sylva's TLAS builds, which
/// split ranges at their exact middle (Embree's binning misses it by
/// 0.5%): the first split planes of a uniform square pass through it, so
/// the trees nearest the eye are spread over four subtrees whose boxes all
/// hold the eye, and a ray walks each of them down to the leaves around
/// it. On the 10^5 forest, with the SAH TLAS, a ray from the centre visits
/// 19.8 TLAS nodes and enters 11.8 instances; from (0.49, 0.51), 14 m
/// away, 8.3 nodes and as many instances (11.9); docs/PERFORMANCE.md has
/// figures from several places.
pub fn bench_rays(side: f32, (fx, fz): (f32, f32)) -> (Vec<Ray>, Vec<Ray>) {
    let eye = Vec3::new(fx * side, 1.7, fz * side);
    let coherent = camera_rays(1000, 1000, eye, eye + Vec3::new(1.0, 0.05, 0.3), 60.0);
    let random = shuffled(&coherent, 7);
    (coherent, random)
}

/// `"fx,fz"` (the benches' `SYLVA_BENCH_EYE`) as two fractions in `0..=1`.
pub fn parse_eye(v: &str) -> Option<(f32, f32)> {
    let (a, b) = v.split_once(',')?;
    let (x, z): (f32, f32) = (a.trim().parse().ok()?, b.trim().parse().ok()?);
    ((0.0..=1.0).contains(&x) && (0.0..=1.0).contains(&z)).then_some((x, z))
}

#[cfg(test)]
mod tests {
    #[test]
    fn eye_places_parse_as_fractions_of_the_side() {
        use super::parse_eye;
        assert_eq!(parse_eye("0.37,0.41"), Some((0.37, 0.41)));
        assert_eq!(parse_eye(" 0 , 1 "), Some((0.0, 1.0)));
        for bad in ["", "0.5", "0.5,", "a,b", "1.5,0.5", "0.5,-0.1", "NaN,0.5"] {
            assert_eq!(parse_eye(bad), None, "{bad:?}");
        }
    }
}
