//! Material and sky throughput: `sample` + `eval` + `pdf` per material (the
//! work a path vertex does with next-event estimation), and sky sampling
//! and lookups.
//!
//! `cargo bench --bench material`; criterion reports elements/s = calls/s
//! on one thread.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use glam::{Vec2, Vec3};
use std::hint::black_box;
use std::path::Path;
use sylva::render::material::{Material, MaterialDesc};
use sylva::render::sky::SkyDesc;

const N: usize = 4096;

fn inputs() -> Vec<(f32, Vec2, Vec3, Vec3)> {
    // A fixed low-discrepancy-ish set of (u_lobe, u, wo, wi_light).
    (0..N)
        .map(|i| {
            let f = |k: u32| {
                ((i as u32).wrapping_mul(2_654_435_761).wrapping_add(k * 97) % 65_536) as f32
                    / 65_536.0
            };
            let wo = sylva::render::warp::uniform_sphere(Vec2::new(f(1), f(2)));
            let wl = sylva::render::warp::uniform_sphere(Vec2::new(f(3), f(4)));
            (f(5), Vec2::new(f(6), f(7)), wo, wl)
        })
        .collect()
}

fn desc(kind: &str, edit: impl FnOnce(&mut MaterialDesc)) -> Material {
    let mut d = MaterialDesc {
        name: kind.into(),
        kind: kind.into(),
        ..Default::default()
    };
    edit(&mut d);
    d.build().unwrap()
}

fn materials(c: &mut Criterion) {
    let cases = [
        ("diffuse", desc("diffuse", |_| {})),
        ("phong", desc("phong", |d| d.ks = Some([0.3; 3]))),
        (
            "conductor gold a=0.2",
            desc("conductor", |d| {
                d.metal = Some("gold".into());
                d.roughness = Some(0.2);
            }),
        ),
        (
            "conductor schlick a=0.2",
            desc("conductor", |d| {
                d.color = Some([0.9, 0.6, 0.3]);
                d.roughness = Some(0.2);
            }),
        ),
        ("dielectric", desc("dielectric", |_| {})),
        ("leaf", desc("leaf", |_| {})),
    ];
    let inputs = inputs();
    let mut g = c.benchmark_group("material sample+eval+pdf");
    g.throughput(Throughput::Elements(N as u64));
    for (name, m) in &cases {
        g.bench_function(*name, |b| {
            b.iter(|| {
                let mut acc = Vec3::ZERO;
                for &(ul, u, wo, wl) in &inputs {
                    if let Some(s) = m.sample(wo, ul, u) {
                        acc += s.weight;
                    }
                    acc += m.eval(wo, wl) * m.pdf(wo, wl);
                }
                black_box(acc)
            })
        });
    }
    g.finish();
}

fn skies(c: &mut Criterion) {
    let sun = Vec3::new(0.5, 0.7, 0.3).normalize();
    let preetham = SkyDesc::default().build(sun, Path::new(".")).unwrap();
    let inputs = inputs();
    let mut g = c.benchmark_group("sky");
    g.throughput(Throughput::Elements(N as u64));
    g.bench_function("preetham sample", |b| {
        b.iter(|| {
            let mut acc = 0.0;
            for &(_, u, _, _) in &inputs {
                let (_, l, pdf) = preetham.sample(u);
                acc += l.x + pdf;
            }
            black_box(acc)
        })
    });
    g.bench_function("preetham radiance+pdf", |b| {
        b.iter(|| {
            let mut acc = 0.0;
            for &(_, _, wo, _) in &inputs {
                acc += preetham.radiance(wo).x + preetham.pdf(wo);
            }
            black_box(acc)
        })
    });
    g.finish();
}

criterion_group!(benches, materials, skies);
criterion_main!(benches);
