//! L-system throughput: derivation (modules per second) and turtle meshing
//! (triangles per second).
//!
//! `cargo bench --bench lsystem`

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use sylva::lsystem::{Detail, LSystem};

/// ABOP fig. 2.6 (parametric, three productions with arithmetic).
const MONOPODIAL: &str = "
#define r1 0.9
#define r2 0.6
#define a0 45
#define a2 45
#define d 137.5
#define wr 0.707
#define width_scale 0.02
Axiom: A(1,10)
production:
A(l,w) --> !(w)F(l)[&(a0)B(l*r2,w*wr)]/(d)A(l*r1,w*wr)
B(l,w) --> !(w)F(l)[-(a2)$C(l*r2,w*wr)]C(l*r1,w*wr)
C(l,w) --> !(w)F(l)[+(a2)$B(l*r2,w*wr)]B(l*r1,w*wr)
endlsystem
";

/// ABOP fig. 1.24d (non-parametric, constant successors).
const BRACKETED: &str = "
#define angle 20
Axiom: X
production:
X --> F[+X]F[-X]+X
F --> FF
endlsystem
";

fn derive(c: &mut Criterion) {
    let mut g = c.benchmark_group("derive");
    g.sample_size(10);
    for (name, text, steps) in [
        ("monopodial_fig_2_6", MONOPODIAL, 21),
        ("bracketed_fig_1_24d", BRACKETED, 13),
    ] {
        let l = LSystem::parse_str(text, name).unwrap();
        let modules = l.derive(Some(steps), 1).unwrap().len();
        eprintln!("{name}: {steps} steps, {modules} modules");
        g.throughput(Throughput::Elements(modules as u64));
        g.bench_function(name, |b| {
            b.iter(|| black_box(l.derive(Some(steps), 1).unwrap().len()))
        });
    }
    g.finish();
}

fn mesh(c: &mut Criterion) {
    let mut g = c.benchmark_group("mesh");
    g.sample_size(10);
    let l = LSystem::parse_str(MONOPODIAL, "monopodial").unwrap();
    let s = l.derive(Some(16), 1).unwrap();
    for (name, detail) in [
        ("full_12_sides", Detail::full()),
        ("high_8_sides", Detail::high()),
        ("lowest", Detail::lowest()),
    ] {
        let (_, stats) = l.mesh(&s, &detail).unwrap();
        eprintln!(
            "mesh {name}: {} modules -> {} triangles",
            stats.modules, stats.triangles
        );
        g.throughput(Throughput::Elements(stats.triangles as u64));
        g.bench_function(name, |b| {
            b.iter(|| black_box(l.mesh(&s, &detail).unwrap().1.triangles))
        });
    }
    g.finish();
}

criterion_group!(benches, derive, mesh);
criterion_main!(benches);
