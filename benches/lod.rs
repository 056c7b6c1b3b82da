//! LOD chain build time: L-system plants re-tessellated and pruned, and an
//! imported mesh simplified, one chain per iteration. Prints each chain's
//! triangle counts and errors once.
//!
//! `cargo bench --bench lod`

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::path::Path;
use sylva::lod::LodChain;
use sylva::lsystem::LSystem;

fn root(p: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn chains(c: &mut Criterion) {
    let mut g = c.benchmark_group("lod_chain");
    g.sample_size(10);
    for name in ["abop_fig_2_6_monopodial.lsys", "shrub.lsys", "conifer.lsys"] {
        let l = LSystem::parse_file(root(&format!("ecosystems/plants/{name}"))).unwrap();
        let s = l.derive(None, 1).unwrap();
        let chain = LodChain::from_lsystem(&l, &s, 6).unwrap();
        eprintln!(
            "{name}: triangles {:?} errors {:?}",
            chain.triangle_counts(),
            chain.errors()
        );
        g.bench_function(name, |b| {
            b.iter(|| LodChain::from_lsystem(&l, black_box(&s), 6).unwrap())
        });
    }
    let torus = sylva::geometry::ply::read_ply(&root("ecosystems/meshes/torus.ply"))
        .unwrap()
        .0;
    let chain = LodChain::from_mesh(&torus, 6);
    eprintln!(
        "torus.ply: triangles {:?} errors {:?}",
        chain.triangle_counts(),
        chain.errors()
    );
    g.bench_function("torus.ply", |b| {
        b.iter(|| LodChain::from_mesh(black_box(&torus), 6))
    });
    // A plant mesh as an imported mesh: quadric simplification at ~100k.
    let l = LSystem::parse_file(root("ecosystems/plants/shrub.lsys")).unwrap();
    let (mesh, _) = l.grow(None, 1, &Default::default()).unwrap();
    let chain = LodChain::from_mesh(&mesh, 6);
    eprintln!(
        "shrub.lsys as a mesh: triangles {:?} errors {:?}",
        chain.triangle_counts(),
        chain.errors()
    );
    g.bench_function("shrub_mesh_simplified", |b| {
        b.iter(|| LodChain::from_mesh(black_box(&mesh), 6))
    });
    g.finish();
}

criterion_group!(benches, chains);
criterion_main!(benches);
