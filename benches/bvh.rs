//! BVH build and closest-hit throughput on a mesh of about 1 million
//! triangles (a bumpy torus), for primary rays from a pinhole camera and for
//! diffuse bounce rays leaving the primary hits (cosine-distributed); and
//! the TLAS build over the bench forest's 10^5 and 10^6 instances
//! (elements/s = instances/s; `examples/tlas_scale` times 10^7).
//!
//! `cargo bench --bench bvh`; throughput is reported per ray by criterion
//! (elements/s = rays/s), on all threads of the rayon pool.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use glam::{Affine3A, Vec2, Vec3, Vec3A};
use rayon::prelude::*;
use sylva::accel::{Blas, Instance, Ray, TwoLevelBvh};
use sylva::render::sampler::Sampler;
use sylva::render::warp::{Frame, cosine_hemisphere};

/// A torus of `nu * nv * 2` triangles with a deterministic bump pattern.
fn bumpy_torus(nu: u32, nv: u32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut p = Vec::with_capacity(((nu + 1) * (nv + 1)) as usize);
    for j in 0..=nv {
        for i in 0..=nu {
            let (u, v) = (i as f32 / nu as f32, j as f32 / nv as f32);
            let (phi, theta) = (u * std::f32::consts::TAU, v * std::f32::consts::TAU);
            let r = 0.3 + 0.01 * (phi * 40.0).sin() * (theta * 25.0).cos();
            let n = Vec3::new(
                phi.cos() * theta.cos(),
                theta.sin(),
                phi.sin() * theta.cos(),
            );
            p.push(Vec3::new(phi.cos(), 0.0, phi.sin()) + n * r);
        }
    }
    let mut t = Vec::with_capacity((nu * nv * 2) as usize);
    for j in 0..nv {
        for i in 0..nu {
            let a = j * (nu + 1) + i;
            t.push([a, a + nu + 1, a + 1]);
            t.push([a + 1, a + nu + 1, a + nu + 2]);
        }
    }
    (p, t)
}

fn rays_primary(n: usize) -> Vec<Ray> {
    let eye = Vec3::new(0.0, 1.6, 2.2);
    let cam =
        sylva::render::camera::Camera::new(eye, Vec3::ZERO, Vec3::Y, 50.0, 1000, 1000, 0.0, 1.0);
    (0..n)
        .map(|i| {
            let mut s = Sampler::new(1, i as u64, 0);
            let f = s.next_2d() * 1000.0;
            let (o, d) = cam.generate_ray(f, Vec2::ZERO);
            Ray::new(Vec3A::from(o), Vec3A::from(d), 0.0, f32::INFINITY)
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let (positions, triangles) = bumpy_torus(1000, 512);
    let n_tris = triangles.len();
    let mut g = c.benchmark_group("bvh");
    g.sample_size(10);
    g.throughput(Throughput::Elements(n_tris as u64));
    g.bench_function(BenchmarkId::new("blas_build", n_tris), |b| {
        b.iter(|| Blas::build(&positions, &triangles))
    });
    let blas = Blas::build(&positions, &triangles);
    let inst = Instance::new(&Affine3A::IDENTITY, 0).unwrap();
    let scene = TwoLevelBvh::build(vec![blas], vec![inst], Vec::new());

    let n_rays = 1 << 20;
    let primary = rays_primary(n_rays);
    // Diffuse bounce rays: from each primary hit, a cosine-distributed
    // direction about the geometric normal.
    let bounce: Vec<Ray> = primary
        .par_iter()
        .enumerate()
        .filter_map(|(i, r)| {
            let h = scene.intersect(r);
            if !h.is_hit() {
                return None;
            }
            let [a, b, c] = triangles[h.prim as usize].map(|k| positions[k as usize]);
            let mut n = (b - a).cross(c - a).normalize();
            let d = Vec3::from(r.direction);
            if n.dot(d) > 0.0 {
                n = -n;
            }
            let p = Vec3::from(r.origin + r.direction * h.t) + n * 1e-4;
            let mut s = Sampler::new(2, i as u64, 0);
            let w = Frame::from_z(n).to_world(cosine_hemisphere(s.next_2d()));
            Some(Ray::new(Vec3A::from(p), Vec3A::from(w), 0.0, f32::INFINITY))
        })
        .collect();
    for (name, rays) in [("primary", &primary), ("diffuse_bounce", &bounce)] {
        g.throughput(Throughput::Elements(rays.len() as u64));
        g.bench_function(BenchmarkId::new("closest_hit", name), |b| {
            b.iter(|| {
                rays.par_iter()
                    .filter(|r| scene.intersect(r).is_hit())
                    .count()
            })
        });
    }
    g.finish();
}

/// The TLAS build (instance boxes, SAH splits, wide nodes) over the bench
/// forest: three trees, 0.1 trees per m^2.
fn tlas(c: &mut Criterion) {
    use sylva::bench::forest;
    let blas: Vec<Blas> = [6000, 11_700, 17_800]
        .iter()
        .enumerate()
        .map(|(i, &t)| {
            let m = forest::tree(i as u64 + 1, t);
            Blas::build(&m.positions, &m.triangles)
        })
        .collect();
    let mut g = c.benchmark_group("tlas_build");
    g.sample_size(10);
    for n in [100_000usize, 1_000_000] {
        let instances = forest::instances(42, n, (n as f32 / 0.1).sqrt(), 3);
        g.throughput(Throughput::Elements(n as u64));
        g.bench_function(BenchmarkId::from_parameter(n), |b| {
            b.iter(|| TwoLevelBvh::build(blas.clone(), instances.clone(), Vec::new()))
        });
    }
    g.finish();
}

criterion_group!(benches, bench, tlas);
criterion_main!(benches);
