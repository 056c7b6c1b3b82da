//! Multi-level traversal against the same scene flattened to two levels,
//! on the same rays: a meadow of blades (10 triangles each) in clumps of
//! 40 (a 9 cm disc), clumps in patches of 60 (a 2.5 m disc), 400 patches
//! over a 100 m square: 960,000 blade placements, as three levels (two
//! groups and the top) and as 960,000 top-level instances. 300,000 rays:
//! camera rays from knee height over the square (closest hit) and the same
//! rays as shadow rays toward a low sun from their first hits (any hit).
//! Two threads.
//!
//! `cargo bench --bench multilevel` (criterion prints Melem/s = Mrays/s);
//! the target is at least 0.8x the flattened scene's speed.

use std::time::Duration;

use criterion::{
    BenchmarkId, Criterion, SamplingMode, Throughput, criterion_group, criterion_main,
};
use glam::{Affine3A, Quat, Vec3, Vec3A};
use rayon::prelude::*;
use sylva::accel::{Blas, Instance, Ray, TwoLevelBvh};

/// splitmix64 in [0, 1): placements and rays, reproducible.
struct Draw(u64);

impl Draw {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Upright (tilted by up to `tilt` radians), turned, scaled, in a disc.
    fn place(&mut self, radius: f32, tilt: f32) -> Affine3A {
        let r = radius * self.next().sqrt();
        let a = std::f32::consts::TAU * self.next();
        let yaw = Quat::from_rotation_y(std::f32::consts::TAU * self.next());
        let side = std::f32::consts::TAU * self.next();
        let lean =
            Quat::from_axis_angle(Vec3::new(side.cos(), 0.0, side.sin()), tilt * self.next());
        let s = 0.7 + 0.6 * self.next();
        Affine3A::from_scale_rotation_translation(
            Vec3::splat(s),
            lean * yaw,
            Vec3::new(r * a.cos(), 0.0, r * a.sin()),
        )
    }
}

fn blade() -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut p = Vec::new();
    for s in 0..=5 {
        let t = s as f32 / 5.0;
        let w = 0.0045 * (1.0 - t);
        p.push(Vec3::new(0.12 * t * t, 0.42 * t, -w));
        p.push(Vec3::new(0.12 * t * t, 0.42 * t, w));
    }
    let t = (0..5u32)
        .flat_map(|s| {
            [
                [2 * s, 2 * s + 2, 2 * s + 1],
                [2 * s + 1, 2 * s + 2, 2 * s + 3],
            ]
        })
        .collect();
    (p, t)
}

struct Meadow {
    grouped: TwoLevelBvh,
    flat: TwoLevelBvh,
}

fn meadow() -> Meadow {
    let mut d = Draw(19);
    let (p, t) = blade();
    let blas = || vec![Blas::build(&p, &t)];
    let clump: Vec<Affine3A> = (0..40).map(|_| d.place(0.09, 0.3)).collect();
    let patch: Vec<Affine3A> = (0..60).map(|_| d.place(2.5, 0.07)).collect();
    let top: Vec<Affine3A> = (0..400)
        .map(|_| {
            let m = d.place(0.0, 0.0);
            Affine3A::from_translation(Vec3::new(
                100.0 * d.next() - 50.0,
                0.0,
                100.0 * d.next() - 50.0,
            )) * m
        })
        .collect();
    let inst = |m: &Affine3A, c: u32| Instance::new(m, c).unwrap();
    let grouped = TwoLevelBvh::build_grouped(
        blas(),
        vec![
            clump.iter().map(|m| inst(m, 0)).collect(),
            patch.iter().map(|m| inst(m, 1)).collect(),
        ],
        top.iter().map(|m| inst(m, 2)).collect(),
        vec![],
        Default::default(),
    )
    .unwrap();
    let mut flat_instances = Vec::with_capacity(top.len() * patch.len() * clump.len());
    for a in &top {
        for b in &patch {
            flat_instances.extend(clump.iter().map(|c| inst(&(*a * *b * *c), 0)));
        }
    }
    let flat = TwoLevelBvh::build(blas(), flat_instances, vec![]);
    Meadow { grouped, flat }
}

/// Camera rays from knee height at a few spots of the square, looking
/// slightly down across it.
fn camera_rays(n: usize) -> Vec<Ray> {
    let mut d = Draw(5);
    (0..n)
        .map(|k| {
            let spot = (k * 8 / n) as f32;
            let o = Vec3A::new(-30.0 + 8.0 * spot, 0.6, -20.0 + 5.0 * spot);
            let yaw = 0.6 + 0.8 * d.next();
            let pitch = -0.35 + 0.3 * d.next();
            let dir = Vec3A::new(
                yaw.cos() * pitch.cos(),
                pitch.sin(),
                yaw.sin() * pitch.cos(),
            );
            Ray::new(o, dir, 0.0, f32::INFINITY)
        })
        .collect()
}

fn shadow_rays(bvh: &TwoLevelBvh, rays: &[Ray]) -> Vec<Ray> {
    let sun = Vec3A::new(-0.45, 0.32, 0.83).normalize();
    rays.iter()
        .filter_map(|r| {
            let h = bvh.intersect(r);
            h.is_hit().then(|| {
                Ray::new(
                    r.origin + r.direction * (h.t * 0.999),
                    sun,
                    1e-4,
                    f32::INFINITY,
                )
            })
        })
        .collect()
}

fn count<F: Fn(&Ray) -> bool + Sync>(rays: &[Ray], f: F) -> usize {
    rays.par_chunks(1024)
        .map(|c| c.iter().filter(|r| f(r)).count())
        .sum()
}

fn multilevel(c: &mut Criterion) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let m = meadow();
    let camera = camera_rays(300_000);
    let shadow = shadow_rays(&m.grouped, &camera);
    let (gm, fm) = (m.grouped.memory(), m.flat.memory());
    eprintln!(
        "meadow: {} blades; grouped {} top-level instances, {} member records, {:.1} B per leaf member, {} KiB in all; flat {} instances, {:.1} B per instance, {} MiB",
        gm.groups.leaf_instances,
        gm.instances,
        gm.groups.members,
        gm.groups.bytes_per_leaf_member(),
        (gm.instance_bytes + gm.tlas_bytes + gm.groups.bytes) / 1024,
        fm.instances,
        fm.bytes_per_instance(),
        (fm.instance_bytes + fm.tlas_bytes) >> 20
    );
    let hits = pool.install(|| count(&camera, |r| m.grouped.intersect(r).is_hit()));
    let flat_hits = pool.install(|| count(&camera, |r| m.flat.intersect(r).is_hit()));
    eprintln!(
        "camera hits: grouped {hits}, flat {flat_hits} of {}; shadow rays {}",
        camera.len(),
        shadow.len()
    );
    let mut g = c.benchmark_group("meadow_3_levels");
    g.sampling_mode(SamplingMode::Flat);
    g.sample_size(10);
    g.warm_up_time(Duration::from_secs(1));
    g.measurement_time(Duration::from_secs(5));
    g.throughput(Throughput::Elements(camera.len() as u64));
    for (name, bvh) in [("grouped", &m.grouped), ("flattened", &m.flat)] {
        g.bench_with_input(BenchmarkId::new("closest", name), &camera, |b, rays| {
            b.iter(|| pool.install(|| count(rays, |r| bvh.intersect(r).is_hit())))
        });
    }
    g.throughput(Throughput::Elements(shadow.len() as u64));
    for (name, bvh) in [("grouped", &m.grouped), ("flattened", &m.flat)] {
        g.bench_with_input(BenchmarkId::new("any", name), &shadow, |b, rays| {
            b.iter(|| pool.install(|| count(rays, |r| bvh.occluded(r))))
        });
    }
    g.finish();
}

criterion_group!(benches, multilevel);
criterion_main!(benches);
