//! TLAS build time and bytes per instance for a forest of N instances.
//!
//! `cargo run --release --example tlas_scale -- 10000000 [ploc|veryfast|fastest|fast|medium|slow] [leaf]`
//! (no preset, or `default`: `TlasOptions::default()`, the SAH build
//! straight into wide nodes at any size; a preset name: obvhs's PLOC with
//! that preset at any size; `leaf` above 1: leaves of that many instances,
//! through the binary SAH tree and the collapse)
//! (peak RSS: prefix with `/usr/bin/time -v`).

use std::time::Instant;

use glam::Affine3A;
use sylva::accel::{Blas, Instance, TwoLevelBvh};
use sylva::bench::forest;

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(1_000_000);
    let preset = std::env::args().nth(2).unwrap_or_default();
    let leaf: Option<u32> = std::env::args().nth(3).and_then(|a| a.parse().ok());
    let mut options = sylva::accel::TlasOptions::default();
    // An obvhs preset name builds with PLOC at any size (by default counts
    // above 2^17 get the SAH build); `ploc` keeps the default preset.
    let ploc = match preset.as_str() {
        "veryfast" => Some(obvhs::BvhBuildParams::very_fast_build()),
        "fastest" => Some(obvhs::BvhBuildParams::fastest_build()),
        "fast" => Some(obvhs::BvhBuildParams::fast_build()),
        "medium" => Some(obvhs::BvhBuildParams::medium_build()),
        "slow" => Some(obvhs::BvhBuildParams::slow_build()),
        "ploc" => Some(options.build),
        _ => None,
    };
    if let Some(p) = ploc {
        options.build = obvhs::BvhBuildParams {
            max_prims_per_leaf: options.build.max_prims_per_leaf,
            pre_split: false,
            ..p
        };
        options.sah_above = usize::MAX;
    }
    if let Some(l) = leaf {
        options.build.max_prims_per_leaf = l;
    }
    let t0 = Instant::now();
    let meshes: Vec<forest::Mesh> = [6000, 11_700, 17_800]
        .iter()
        .enumerate()
        .map(|(i, &t)| forest::tree(i as u64 + 1, t))
        .collect();
    let blas: Vec<Blas> = meshes
        .iter()
        .map(|m| Blas::build(&m.positions, &m.triangles))
        .collect();
    let side = (n as f32 / 0.1).sqrt(); // 0.1 trees per m^2, as 10^5 on 1 km^2
    let mut instances = forest::instances(42, n, side, 3);
    instances.push(Instance::new(&Affine3A::IDENTITY, 0).unwrap());
    let (t1, c1) = (Instant::now(), sylva::bench::cpu_seconds());
    let scene = TwoLevelBvh::build_with(blas, instances, vec![], options);
    let build = t1.elapsed();
    let cpu = sylva::bench::cpu_seconds() - c1;
    let m = scene.memory();
    println!(
        "instances {} | TLAS build {:.3} s wall on {} threads, {:.2} CPU-s | record {} B + TLAS {} B = {:.1} B/instance | TLAS alone {:.1} B/instance | effective triangles {:.3e} | setup {:.2} s",
        m.instances,
        build.as_secs_f64(),
        rayon::current_num_threads(),
        cpu,
        m.instance_bytes,
        m.tlas_bytes,
        m.bytes_per_instance(),
        m.tlas_bytes as f64 / m.instances as f64,
        m.effective_triangles as f64,
        (t1 - t0).as_secs_f64(),
    );
}
