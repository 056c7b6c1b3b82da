//! Ecosystem benchmarks: the competition model and Poisson-disk placement.
//!
//! `cargo bench --bench ecosystem` runs scaled-down cases (100k plants for
//! 10 years, 1M Poisson-disk plants) so a sample takes seconds. The full
//! targets (1M plants for 100 years, 10M plants placed) are measured on the
//! CLI with the benchmark inputs in `benches/inputs/` (ecosystem files for
//! `simulate`, not scenes):
//!
//! ```text
//! /usr/bin/time -v target/release/sylva simulate benches/inputs/bench_simulate_1m.toml -o /tmp/b.instb
//! /usr/bin/time -v target/release/sylva simulate benches/inputs/bench_poisson_10m.toml -o /tmp/p.instb
//! ```
//!
//! Set `SYLVA_BENCH_FULL=1` to run the full-size cases under criterion too.

use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use sylva::ecosystem::{EcosystemParams, Mode};

fn load(name: &str) -> EcosystemParams {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("benches/inputs")
        .join(name);
    let scene = sylva::scene::load(&path).expect("bench ecosystem file");
    let params = scene.ecosystem_params().expect("valid ecosystem tables");
    params.expect("a [terrain] table")
}

fn full() -> bool {
    std::env::var_os("SYLVA_BENCH_FULL").is_some()
}

fn simulate(c: &mut Criterion) {
    let mut f = load("bench_simulate_1m.toml");
    if !full() {
        // A quarter of the extent (1/16 of the area) for a tenth of the years.
        f.terrain.size = [100.0, 100.0];
        f.simulation.initial_plants = Some(33_334);
        f.simulation.max_plants = 100_000;
        f.simulation.steps = 10;
    }
    let eco = f.build().unwrap();
    let name = format!(
        "simulate {} plants x {} years",
        eco.simulation.max_plants, eco.simulation.steps
    );
    let mut g = c.benchmark_group("ecosystem");
    g.sample_size(10);
    g.bench_function(name, |b| b.iter(|| eco.run(|_| {}).unwrap().plants.len()));
    g.finish();
}

fn poisson(c: &mut Criterion) {
    let mut f = load("bench_poisson_10m.toml");
    assert_eq!(f.simulation.mode, Mode::Poisson);
    if !full() {
        f.terrain.size = [316.0, 316.0];
        f.terrain.resolution = 325;
    }
    let eco = f.build().unwrap();
    let n = eco.run(|_| {}).unwrap().plants.len();
    let mut g = c.benchmark_group("ecosystem");
    g.sample_size(10);
    g.bench_function(format!("poisson disk {n} plants"), |b| {
        b.iter(|| eco.run(|_| {}).unwrap().plants.len())
    });
    g.finish();
}

criterion_group!(benches, simulate, poisson);
criterion_main!(benches);
