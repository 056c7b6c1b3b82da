//! Two-level traversal on a forest: 10^5 instances of three tree prototypes
//! (6.0k / 11.7k / 17.8k triangles) over a 1 km square plus a ground quad,
//! 1M pinhole rays from eye height, in random and in scanline order, closest
//! hit, rayon on 2 threads. Compares obvhs's closure traversal (the
//! baseline of OBVHS.md section 8) with our wide layout, step by step.
//!
//! `cargo bench --bench traversal` (criterion prints Melem/s = Mrays/s);
//! `SYLVA_BENCH_EYE=0.37,0.41` moves the eye off the centre of the square
//! (`benches/support/eye.rs`).

use std::time::Duration;

use criterion::{
    BenchmarkId, Criterion, SamplingMode, Throughput, criterion_group, criterion_main,
};
use rayon::prelude::*;
#[path = "../tests/support/reference.rs"]
mod reference;
use reference::{RefBlas, RefScene};
#[path = "support/eye.rs"]
mod eye;
use sylva::accel::{Blas, Ray, TlasOptions, TwoLevelBvh};
use sylva::bench::forest;

const INSTANCES: usize = 100_000;
const SIDE: f32 = 1000.0;

fn make_forest(n: usize) -> forest::BenchForest {
    let f = forest::bench_forest(n);
    assert_eq!(
        f.side, SIDE,
        "the bench forest of {n} trees is not 1 km wide"
    );
    f
}

/// (random, coherent) order.
fn rays() -> (Vec<Ray>, Vec<Ray>) {
    let (coherent, random) = forest::bench_rays(SIDE, eye::bench_eye());
    (random, coherent)
}

fn count<F: Fn(&Ray) -> bool + Sync>(rays: &[Ray], f: F) -> usize {
    rays.par_chunks(1024)
        .map(|c| c.iter().filter(|r| f(r)).count())
        .sum()
}

fn traversal(c: &mut Criterion) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let f = make_forest(INSTANCES);
    let (random, coherent) = rays();
    let blas: Vec<Blas> = f
        .meshes
        .iter()
        .map(|m| Blas::build(&m.positions, &m.triangles))
        .collect();
    let ref_blas: Vec<RefBlas> = f
        .meshes
        .iter()
        .map(|m| RefBlas::build(&m.positions, &m.triangles))
        .collect();
    let reference = RefScene::build(ref_blas, f.instances.clone(), vec![]);
    let with = |preset: obvhs::BvhBuildParams, leaf: u32| {
        let options = TlasOptions {
            build: obvhs::BvhBuildParams {
                max_prims_per_leaf: leaf,
                pre_split: false,
                ..preset
            },
            sah_above: usize::MAX,
            ..TlasOptions::default()
        };
        TwoLevelBvh::build_with(blas.clone(), f.instances.clone(), vec![], options)
    };
    let fast1 = with(obvhs::BvhBuildParams::fast_build(), 1);
    let slow1 = with(obvhs::BvhBuildParams::slow_build(), 1);
    // obvhs's PLOC TLAS (with reinsertion), for comparison with the
    // default SAH build.
    let ploc = TwoLevelBvh::build_with(
        blas.clone(),
        f.instances.clone(),
        vec![],
        TlasOptions {
            sah_above: usize::MAX,
            ..TlasOptions::default()
        },
    );
    let wide4 = TwoLevelBvh::build(blas.clone(), f.instances.clone(), vec![]);
    let m = wide4.memory();
    eprintln!(
        "forest: {} instances, {} unique / {} effective triangles, avx2 {}; B/instance (record + TLAS): default {:.1}, fast leaf1 {:.1}, slow leaf1 {:.1}, PLOC TLAS {:.1}",
        m.instances,
        m.unique_triangles,
        m.effective_triangles,
        wide4.uses_avx2(),
        m.bytes_per_instance(),
        fast1.memory().bytes_per_instance(),
        slow1.memory().bytes_per_instance(),
        ploc.memory().bytes_per_instance(),
    );
    let hits = pool.install(|| count(&coherent, |r| wide4.intersect(r).is_hit()));
    let ref_hits = pool.install(|| count(&coherent, |r| reference.intersect(r).is_hit()));
    eprintln!("hits: wide {hits}, obvhs {ref_hits} of {}", coherent.len());

    let mut g = c.benchmark_group("forest_1e5");
    g.throughput(Throughput::Elements(coherent.len() as u64));
    g.sampling_mode(SamplingMode::Flat);
    g.sample_size(10);
    g.warm_up_time(Duration::from_secs(1));
    g.measurement_time(Duration::from_secs(6));
    for (order, rays) in [("random", &random), ("coherent", &coherent)] {
        let mut run = |name: &str, f: &(dyn Fn(&Ray) -> bool + Sync)| {
            g.bench_with_input(BenchmarkId::new(name, order), rays, |b, rays| {
                b.iter(|| pool.install(|| count(rays, f)))
            });
        };
        run("a_obvhs_closures", &|r| reference.intersect(r).is_hit());
        run("b1_wide_scalar_default", &|r| {
            wide4.intersect_scalar(r).is_hit()
        });
        run("b2_wide_avx2_fasttlas_leaf1", &|r| {
            fast1.intersect(r).is_hit()
        });
        run("b3_wide_avx2_slowtlas_leaf1", &|r| {
            slow1.intersect(r).is_hit()
        });
        run("b4_wide_avx2_default", &|r| wide4.intersect(r).is_hit());
        run("b5_wide_avx2_ploc_tlas", &|r| ploc.intersect(r).is_hit());
        run("c_wide_avx2_anyhit_default", &|r| wide4.occluded(r));
    }
    g.finish();
}

fn builds(c: &mut Criterion) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let f = make_forest(INSTANCES);
    let big = &f.meshes[2];
    let blas: Vec<Blas> = f
        .meshes
        .iter()
        .map(|m| Blas::build(&m.positions, &m.triangles))
        .collect();
    let mut g = c.benchmark_group("build");
    g.sample_size(10);
    g.bench_function("blas_17.8k_wide", |b| {
        b.iter(|| pool.install(|| Blas::build(&big.positions, &big.triangles)))
    });
    g.bench_function("blas_17.8k_obvhs_cwbvh", |b| {
        b.iter(|| pool.install(|| RefBlas::build(&big.positions, &big.triangles)))
    });
    g.bench_function("tlas_1e5", |b| {
        b.iter(|| pool.install(|| TwoLevelBvh::build(blas.clone(), f.instances.clone(), vec![])))
    });
    g.finish();
}

criterion_group!(benches, traversal, builds);
criterion_main!(benches);
