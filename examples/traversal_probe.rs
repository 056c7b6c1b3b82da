//! Quick traversal figures on the bench forest, robust to a loaded machine:
//! besides wall-clock Mrays/s it prints Mrays per CPU-second (from
//! /proc/self/stat), times 2 for "2 threads if they had the cores".
//!
//! `cargo run --release --example traversal_probe -- [instances] [configs..]`
//! configs: ref scalar avx2 any counts fast balanced high ploc sah leaf1 leaf2 blas4
//! (counts: work per ray; fast/balanced/high: the TLAS qualities; ploc/sah:
//! the two TLAS builders at any size)
//!
//! `SYLVA_PROBE_RAYS=k` traces only the first k rays of each order. Under
//! `valgrind --tool=callgrind` (build with `RUSTFLAGS="-C target-cpu=haswell"`:
//! valgrind has no AVX-512) that gives instructions per ray, a figure the
//! machine's load does not move.

use std::time::Instant;

use rayon::prelude::*;
#[path = "../benches/support/eye.rs"]
mod eye;
#[path = "../tests/support/reference.rs"]
mod reference;
use reference::{RefBlas, RefScene};
use sylva::accel::{Blas, Ray, TlasQuality, TraversalCounts, TwoLevelBvh};
use sylva::bench::forest;

fn measure(name: &str, rays: &[Ray], order: &str, f: &(dyn Fn(&Ray) -> bool + Sync)) {
    let (w0, c0) = (Instant::now(), sylva::bench::cpu_seconds());
    let hits: usize = rays
        .par_chunks(1024)
        .map(|c| c.iter().filter(|r| f(r)).count())
        .sum();
    let (wall, cpu) = (w0.elapsed().as_secs_f64(), sylva::bench::cpu_seconds() - c0);
    let n = rays.len() as f64 / 1e6;
    println!(
        "{name:>10} {order:>8}: {:6.3} Mrays/s wall, {:6.3} Mrays/s per 2 CPU-s, {hits} hits",
        n / wall,
        2.0 * n / cpu.max(1e-9)
    );
}

fn main() {
    let mut args = std::env::args().skip(1);
    let n: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(100_000);
    let configs: Vec<String> = args.collect();
    let want = |c: &str| configs.is_empty() || configs.iter().any(|x| x == c);
    let f = forest::bench_forest(n);
    let (mut coherent, mut random) = forest::bench_rays(f.side, eye::bench_eye());
    // SYLVA_PROBE_RAYS=k keeps the first k rays of each order (for runs
    // under valgrind, which counts instructions instead of timing them).
    if let Some(k) = std::env::var("SYLVA_PROBE_RAYS")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
    {
        coherent.truncate(k);
        random.truncate(k);
    }
    let (meshes, instances) = (f.meshes, f.instances);
    let blas: Vec<Blas> = meshes
        .iter()
        .map(|m| Blas::build(&m.positions, &m.triangles))
        .collect();
    let orders = [("random", &random), ("coherent", &coherent)];
    if want("ref") {
        let rb = meshes
            .iter()
            .map(|m| RefBlas::build(&m.positions, &m.triangles))
            .collect();
        let s = RefScene::build(rb, instances.clone(), vec![]);
        for (o, r) in orders {
            measure("obvhs", r, o, &|r| s.intersect(r).is_hit());
        }
    }
    let leaf = |k: u32| {
        TwoLevelBvh::build_with(blas.clone(), instances.clone(), vec![], {
            let mut o = TwoLevelBvh::default_tlas_params();
            o.build.max_prims_per_leaf = k;
            o
        })
    };
    let s = TwoLevelBvh::build(blas.clone(), instances.clone(), vec![]);
    let m = s.memory();
    println!(
        "{:.1} B/instance, BLAS nodes {} B, tris {} B",
        m.bytes_per_instance(),
        m.blas_node_bytes,
        m.blas_triangle_bytes
    );
    for (o, r) in orders {
        if want("scalar") {
            measure("scalar", r, o, &|r| s.intersect_scalar(r).is_hit());
        }
        if want("avx2") {
            measure("avx2", r, o, &|r| s.intersect(r).is_hit());
        }
        if want("counts") {
            let c = r
                .par_chunks(1024)
                .map(|c| {
                    let mut k = TraversalCounts::default();
                    for ray in c {
                        s.intersect_counted(ray, &mut k);
                    }
                    k
                })
                .reduce(TraversalCounts::default, |mut a, b| {
                    a.add(&b);
                    a
                });
            let [t, b, tri, inst] = c.per_ray();
            println!(
                "{o:>8} per ray: {t:.1} TLAS nodes ({:.0}% let it into one child), \
                 {inst:.1} instances entered, {b:.1} BLAS nodes ({:.0}% into none), {tri:.1} blocks of 4 triangles",
                100.0 * c.tlas_one_child as f64 / c.tlas_nodes.max(1) as f64,
                100.0 * c.blas_no_child as f64 / c.blas_nodes.max(1) as f64,
            );
        }
        if want("any") {
            measure("anyhit", r, o, &|r| s.occluded(r));
        }
    }
    // Builds the TLAS with `o`, prints build time and bytes, traces both orders.
    let tlas_run = |name: &str, o: sylva::accel::TlasOptions| {
        let t = std::time::Instant::now();
        let s = TwoLevelBvh::build_with(blas.clone(), instances.clone(), vec![], o);
        println!(
            "{name}: built in {:.2} s, {:.1} B/instance",
            t.elapsed().as_secs_f64(),
            s.memory().bytes_per_instance()
        );
        for (o, r) in orders {
            measure(name, r, o, &|r| s.intersect(r).is_hit());
        }
    };
    for (name, q) in [
        ("fast", TlasQuality::Fast),
        ("balanced", TlasQuality::Balanced),
        ("high", TlasQuality::High),
    ] {
        if want(name) {
            tlas_run(name, sylva::accel::TlasOptions::with_quality(q));
        }
    }
    // PLOC (obvhs) against SAH (accel::sah) at any size, same other settings.
    for (name, sah_above) in [("ploc", usize::MAX), ("sah", 0)] {
        if want(name) {
            let o = sylva::accel::TlasOptions {
                sah_above,
                ..Default::default()
            };
            tlas_run(name, o);
        }
    }
    for k in [1u32, 2, 3, 4] {
        if want(&format!("leaf{k}")) {
            let s = leaf(k);
            println!("leaf{k}: {:.1} B/instance", s.memory().bytes_per_instance());
            for (o, r) in orders {
                measure(&format!("leaf{k}"), r, o, &|r| s.intersect(r).is_hit());
            }
        }
    }
    for (name, preset, leaf) in [
        ("tlasmed", obvhs::BvhBuildParams::medium_build(), 1),
        ("tlasslow", obvhs::BvhBuildParams::slow_build(), 1),
        ("slow4", obvhs::BvhBuildParams::slow_build(), 4),
        ("slow6", obvhs::BvhBuildParams::slow_build(), 6),
        ("slow8", obvhs::BvhBuildParams::slow_build(), 8),
        ("med4", obvhs::BvhBuildParams::medium_build(), 4),
        ("med6", obvhs::BvhBuildParams::medium_build(), 6),
        ("fast6", obvhs::BvhBuildParams::fast_build(), 6),
        ("vf2", obvhs::BvhBuildParams::very_fast_build(), 2),
        ("fast2", obvhs::BvhBuildParams::fast_build(), 2),
        ("med2", obvhs::BvhBuildParams::medium_build(), 2),
        ("slow2", obvhs::BvhBuildParams::slow_build(), 2),
    ] {
        if want(name) {
            let mut o = TwoLevelBvh::default_tlas_params();
            o.build = obvhs::BvhBuildParams {
                max_prims_per_leaf: leaf,
                pre_split: false,
                ..preset
            };
            tlas_run(name, o);
        }
    }
    // Custom TLAS presets: pD-rR-uU, e.g. p2-r0.05-u64 (PLOC search distance
    // 1/2/6/14/24/32, reinsertion batch ratio, sort precision 64/128).
    for c in configs
        .iter()
        .filter(|c| c.starts_with("p") && c.contains("-r"))
    {
        let mut it = c.split('-');
        let dist = match it.next().unwrap_or("p1") {
            "p1" => obvhs::ploc::PlocSearchDistance::Minimum,
            "p2" => obvhs::ploc::PlocSearchDistance::VeryLow,
            "p6" => obvhs::ploc::PlocSearchDistance::Low,
            "p14" => obvhs::ploc::PlocSearchDistance::Medium,
            "p24" => obvhs::ploc::PlocSearchDistance::High,
            _ => obvhs::ploc::PlocSearchDistance::VeryHigh,
        };
        let ratio: f32 = it
            .next()
            .and_then(|r| r.trim_start_matches('r').parse().ok())
            .unwrap_or(0.01);
        let u128 = it.next() == Some("u128");
        let mut o = TwoLevelBvh::default_tlas_params();
        o.build.ploc_search_distance = dist;
        o.build.reinsertion_batch_ratio = ratio;
        o.build.search_depth_threshold = 2;
        o.build.sort_precision = if u128 {
            obvhs::ploc::SortPrecision::U128
        } else {
            obvhs::ploc::SortPrecision::U64
        };
        let t = std::time::Instant::now();
        let s = TwoLevelBvh::build_with(blas.clone(), instances.clone(), vec![], o);
        println!("{c}: built in {:.2} s", t.elapsed().as_secs_f64());
        for (o, r) in orders {
            measure(c, r, o, &|r| s.intersect(r).is_hit());
        }
    }
    for (name, preset) in [
        ("blasslow", obvhs::BvhBuildParams::slow_build()),
        (
            "blasslownosplit",
            obvhs::BvhBuildParams {
                pre_split: false,
                ..obvhs::BvhBuildParams::slow_build()
            },
        ),
        ("blasvslow", obvhs::BvhBuildParams::very_slow_build()),
    ] {
        if want(name) {
            let t = std::time::Instant::now();
            let b: Vec<Blas> = meshes
                .iter()
                .map(|m| Blas::build_with(&m.positions, &m.triangles, preset))
                .collect();
            let bt = t.elapsed().as_secs_f64();
            let s = TwoLevelBvh::build(b, instances.clone(), vec![]);
            let m = s.memory();
            println!(
                "{name}: BLAS built in {bt:.2} s, nodes {} B, tris {} B",
                m.blas_node_bytes, m.blas_triangle_bytes
            );
            for (o, r) in orders {
                measure(name, r, o, &|r| s.intersect(r).is_hit());
            }
        }
    }
    if want("blas4") {
        let b4: Vec<Blas> = meshes
            .iter()
            .map(|m| {
                Blas::build_with(
                    &m.positions,
                    &m.triangles,
                    obvhs::BvhBuildParams {
                        max_prims_per_leaf: 4,
                        ..Blas::default_params()
                    },
                )
            })
            .collect();
        let s = TwoLevelBvh::build(b4, instances.clone(), vec![]);
        for (o, r) in orders {
            measure("blas4", r, o, &|r| s.intersect(r).is_hit());
        }
    }
}
