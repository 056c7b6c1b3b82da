//! Whole path-traced renders of the issue-5 forest, per sample.
//!
//! The scene: the three `sylva bench` tree prototypes (grown from
//! `ecosystems/plants` with seed 1, one BLAS each, no LOD), `N` = 10^5
//! instances with random yaw and scale 0.7..1.3 over a 1 km square
//! ([`sylva::bench::forest::instances`], seed 1), the analytic ground quad,
//! the `sylva bench` camera (from the square's centre, 20 m up, 45 degrees
//! down, vertical fov 50), a 0.53 degree sun of 1000 W/m^2 plus a Preetham
//! sky (turbidity 3) for the same sun; bark and ground diffuse, foliage a
//! two-sided `leaf` (reflection + transmission). The render is the real
//! integrator: 640 x 360, 16 samples per pixel, path depth 5.
//!
//! ```text
//! CARGO_TARGET_DIR=... cargo bench --bench render
//! SYLVA_RENDER_INSTANCES=100000 SYLVA_RENDER_DIV=2 SYLVA_RENDER_REPEATS=3 cargo bench --bench render
//! ```
//!
//! It prints samples/s (wall), CPU-seconds per million samples (user + sys
//! of the whole process over the render, from `/proc/self/stat`: the
//! figure to compare on a shared machine) and rays per sample.
//! `SYLVA_RENDER_DIV=k` divides the film's width and height by `k` (quick
//! A/B runs); `SYLVA_RENDER_REPEATS` repeats the render and prints every run.
//! `SYLVA_RENDER_SPP`, `SYLVA_RENDER_SEED` and `SYLVA_RENDER_SYNTHETIC=1`
//! (the procedural 6.0k / 11.7k / 17.8k-triangle trees of
//! `sylva::bench::forest::tree`, all bark) and `SYLVA_BENCH_EYE=fx,fz`
//! (the camera above `(fx, fz)` of the square instead of its centre, which
//! the TLAS's first split planes pass through; `benches/support/eye.rs`) vary
//! the render (3.05-3.17 CPU-s per M samples from either place at 320 x
//! 180: this camera looks down on the canopy from 20 m);
//! `SYLVA_RENDER_REFERENCE=FILE` writes the colour as raw f32 RGB when FILE
//! does not exist, else prints the RMSE and relative MSE against it and the
//! efficiency 1 / (relative MSE x CPU-s), to weigh speed against noise.
//! `SYLVA_RENDER_DUMP=DIR` (built with `--features ray-log`) renders once
//! on one thread, recording every ray, writes the scene and the rays for
//! another tracer (`write_dump`) and exits (about 100 MB of files and 300
//! MB of memory at 320 x 180). `SYLVA_RENDER_REPLAY=DIR` traces such a
//! dump's rays again on this thread, `SYLVA_RENDER_REPLAY_ROUNDS` times
//! (default 5), before the timed renders ([`replay`]), then the camera
//! rays alone, one at a time and in packets as the film traces them; it
//! needs the dump's
//! `SYLVA_RENDER_*` and `SYLVA_BENCH_EYE` settings, or it stops on hits
//! that differ. `tools/embree/pt_pinned.sh` runs it beside Embree.
//! `SYLVA_RENDER_CRITERION=1` also runs a criterion group on a 64 x 36 film
//! of the same scene (16 spp, depth 5) for regression tracking.
//!
//! Figures, with the machines they were taken on, are in
//! `docs/PERFORMANCE.md`: on two cores of an AMD EPYC (AVX2), 0.69-0.70 M
//! samples/s with the synthetic trees (2.66-2.90 CPU-s per M samples) and
//! 0.49-0.55 M with the grammar trees (3.65-4.00); 3.1-3.3 rays a sample.
//!
//! 2 cores at 3.9 CPU-s per M samples is 0.51 M samples/s; traversal
//! (`TwoLevelBvh::intersect` + `TwoLevelBvh::occluded`) is about 80% of the render's
//! CPU time, shading, sampling and the integrator the rest.

use criterion::{Criterion, Throughput};
use glam::Vec3;
use rayon::prelude::*;
use std::hint::black_box;
use std::path::Path;
use std::time::Instant;
use sylva::accel::{Blas, TwoLevelBvh};
use sylva::bench::forest;
#[path = "support/eye.rs"]
mod eye;
use sylva::accel::{Hit, PACKET, Ray};
use sylva::bench::{Prototypes, cpu_seconds, ground, prototype_meshes, to_sun};
use sylva::render::light::Light;
use sylva::render::material::{Material, MaterialDesc};
use sylva::render::sky::{PreethamSky, Sky};
use sylva::render::warp::Distribution1D;
use sylva::render::world::{ShadingMesh, World};
use sylva::render::{FilmSettings, IntegratorKind, filter::Filter, render_world};

/// Side of the square the instances are scattered over (issue 5: 1 km).
const SIDE: f32 = 1000.0;
const WIDTH: u32 = 640;
const HEIGHT: u32 = 360;
const SPP: u32 = 16;
const DEPTH: u32 = 5;

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn leaf() -> Material {
    MaterialDesc {
        name: "needles".into(),
        kind: "leaf".into(),
        color: Some([0.07, 0.16, 0.06].into()),
        transmittance: Some([0.05, 0.12, 0.03].into()),
        ..Default::default()
    }
    .build()
    .expect("a valid leaf")
}

/// The forest world of the module docs, its camera made for `width x height`.
fn forest_world(instances: usize, width: u32, height: u32) -> World {
    let plants = Path::new(env!("CARGO_MANIFEST_DIR")).join("ecosystems/plants");
    let protos = if env_u64("SYLVA_RENDER_SYNTHETIC", 0) != 0 {
        Prototypes::Synthetic
    } else {
        Prototypes::Grammars(plants)
    };
    let meshes = prototype_meshes(&protos).expect("bench grammars");
    for (name, m) in &meshes {
        eprintln!("prototype {name}: {} triangles", m.triangles.len());
    }
    let blas: Vec<Blas> = meshes
        .par_iter()
        .map(|(_, m)| Blas::build(&m.positions, &m.triangles))
        .collect();
    let shading = meshes
        .into_iter()
        .map(|(_, mesh)| ShadingMesh {
            mesh,
            // slot 0 bark, 1 leaf, 2 flower (drawn as leaf)
            slot_materials: vec![0, 1, 1],
        })
        .collect();
    let inst = forest::instances(1, instances, SIDE, blas.len() as u32);
    let accel = TwoLevelBvh::build(blas, inst, vec![ground(SIDE)]);
    let sun = to_sun();
    let mut w = World {
        accel,
        shading,
        analytic_materials: vec![2],
        materials: vec![
            Material::diffuse(Vec3::new(0.25, 0.17, 0.11)),
            leaf(),
            Material::diffuse(Vec3::new(0.28, 0.24, 0.16)),
        ],
        lights: vec![Light::sun(sun, Vec3::splat(1000.0), 0.53), Light::Sky],
        light_distribution: Distribution1D::new(&[]),
        emitters: Default::default(),
        sky: Some(Sky::Preetham(PreethamSky::new(3.0, sun, 1.0))),
        sun: None,
        sky_light: None,
        camera: sylva::bench::camera_at(SIDE, eye::bench_eye(), width, height),
        origin: glam::DVec3::ZERO,
        ray_offset_scale: 1.0,
        textures: Default::default(),
        atmosphere: None,
        terrain_rules: None,
    };
    w.finish_lights();
    w
}

fn settings(width: u32, height: u32, spp: u32, seed: u64) -> FilmSettings {
    FilmSettings {
        width,
        height,
        spp,
        seed,
        filter: Filter::default(),
    }
}

/// Writes the film's colour as raw little-endian f32 RGB, or, when `path`
/// exists, compares against it: (RMSE, relative MSE).
fn reference(path: &Path, color: &[Vec3]) -> Option<(f64, f64)> {
    let Ok(bytes) = std::fs::read(path) else {
        let raw: Vec<u8> = color
            .iter()
            .flat_map(|c| c.to_array())
            .flat_map(f32::to_le_bytes)
            .collect();
        std::fs::write(path, raw).expect("write the reference");
        eprintln!("wrote reference {}", path.display());
        return None;
    };
    let r: Vec<f32> = bytes
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    assert_eq!(r.len(), color.len() * 3, "reference of another film size");
    let (mut se, mut rel) = (0.0f64, 0.0f64);
    for (c, r) in color.iter().flat_map(|c| c.to_array()).zip(&r) {
        let d = (c - r) as f64;
        se += d * d;
        rel += d * d / ((*r as f64) * (*r as f64) + 1e-2);
    }
    let n = r.len() as f64;
    Some(((se / n).sqrt(), rel / n))
}

#[cfg(feature = "ray-log")]
fn le_bytes(values: impl IntoIterator<Item = f32>) -> Vec<u8> {
    values.into_iter().flat_map(f32::to_le_bytes).collect()
}

fn read_f32s(path: &Path) -> Vec<f32> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

fn read_records(path: &Path) -> Vec<[f32; 8]> {
    let values = read_f32s(path);
    assert_eq!(values.len() % 8, 0, "{}: not 8 f32 a ray", path.display());
    values
        .chunks_exact(8)
        .map(|c| c.try_into().unwrap())
        .collect()
}

/// A `name value` line of a dump's `pt.txt`.
fn info_field(info: &str, name: &str) -> usize {
    info.lines()
        .find_map(|l| l.strip_prefix(name)?.strip_prefix(' '))
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("{name} in pt.txt"))
}

fn to_ray(r: &[f32; 8]) -> Ray {
    Ray::new(
        glam::Vec3A::new(r[0], r[1], r[2]),
        glam::Vec3A::new(r[3], r[4], r[5]),
        r[6],
        r[7],
    )
}

/// Closest-hit distance of every ray (infinity on a miss), as the dump's
/// `sylva_pt_closest.bin` holds them.
fn closest_t(world: &World, rays: &[Ray]) -> Vec<f32> {
    rays.iter()
        .map(|r| {
            let h: Hit = world.accel.intersect(r);
            if h.is_hit() { h.t } else { f32::INFINITY }
        })
        .collect()
}

/// Whether each shadow ray is blocked (1 or 0), as `sylva_pt_shadow.bin`.
fn blocked(world: &World, rays: &[Ray]) -> Vec<f32> {
    rays.iter()
        .map(|r| world.accel.occluded(r) as u8 as f32)
        .collect()
}

/// Writes the world and the rays of one single-threaded render to `dir`,
/// in the formats of `examples/forest_dump` plus the path tracer's rays:
///
/// ```text
/// meshes.bin, instances.bin   as forest_dump's (the ground quad last, an
///                             identity instance of the last mesh)
/// pt_closest.bin, pt_shadow.bin   8 f32 a ray: origin, direction, tmin,
///                             tmax, in the order the path tracer traced them
/// sylva_pt_closest.bin        f32 closest-hit t per ray (+inf on a miss)
/// sylva_pt_shadow.bin         f32 1 (blocked) or 0 per shadow ray
/// pt.txt                      film size, samples and ray counts
/// ```
#[cfg(feature = "ray-log")]
fn write_dump(world: &World, s: &FilmSettings, dir: &Path) {
    use sylva::render::world::ray_log;
    std::fs::create_dir_all(dir).expect("create the dump folder");
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    let log = pool.install(|| {
        ray_log::start();
        render_world(world, IntegratorKind::Path, DEPTH, s, &|_, _| {});
        ray_log::take()
    });
    let mut meshes: Vec<(&[Vec3], &[[u32; 3]])> = world
        .shading
        .iter()
        .map(|m| (&m.mesh.positions[..], &m.mesh.triangles[..]))
        .collect();
    let g = forest::ground(SIDE);
    meshes.push((&g.positions, &g.triangles));
    let mut mb = (meshes.len() as u32).to_le_bytes().to_vec();
    for (p, t) in &meshes {
        mb.extend((p.len() as u32).to_le_bytes());
        mb.extend((t.len() as u32).to_le_bytes());
        mb.extend(le_bytes(p.iter().flat_map(|v| v.to_array())));
        mb.extend(t.iter().flatten().flat_map(|i| i.to_le_bytes()));
    }
    let mut ib = Vec::new();
    let ground_instance = (glam::Affine3A::IDENTITY, meshes.len() as u32 - 1);
    let placed = world
        .accel
        .instances()
        .map(|i| (i.world_from_instance(), i.blas()));
    for (m, proto) in placed.chain(std::iter::once(ground_instance)) {
        ib.extend(le_bytes(m.to_cols_array()));
        ib.extend(proto.to_le_bytes());
    }
    let rays = |v: &[[f32; 8]]| v.iter().map(to_ray).collect::<Vec<_>>();
    let (closest, shadow) = (rays(&log.closest), rays(&log.shadow));
    let files: [(&str, Vec<u8>); 6] = [
        ("meshes.bin", mb),
        ("instances.bin", ib),
        (
            "pt_closest.bin",
            le_bytes(log.closest.iter().flatten().copied()),
        ),
        (
            "pt_shadow.bin",
            le_bytes(log.shadow.iter().flatten().copied()),
        ),
        ("sylva_pt_closest.bin", le_bytes(closest_t(world, &closest))),
        ("sylva_pt_shadow.bin", le_bytes(blocked(world, &shadow))),
    ];
    for (name, bytes) in files {
        std::fs::write(dir.join(name), bytes).expect("write the dump");
    }
    let samples = (s.width * s.height * s.spp) as usize;
    let info = format!(
        "width {}\nheight {}\nspp {}\nsamples {samples}\nclosest {}\nshadow {}\n",
        s.width,
        s.height,
        s.spp,
        log.closest.len(),
        log.shadow.len()
    );
    std::fs::write(dir.join("pt.txt"), info).expect("write the dump");
    eprintln!(
        "dumped {} closest-hit and {} shadow rays ({:.2} and {:.2} a sample) to {}",
        log.closest.len(),
        log.shadow.len(),
        log.closest.len() as f64 / samples as f64,
        log.shadow.len() as f64 / samples as f64,
        dir.display()
    );
}

/// Traces a dump's path-tracer rays `rounds` times on this thread and
/// prints each round's closest-hit and shadow Mrays/s (wall, one thread),
/// checking the hits against the dump's.
fn replay(world: &World, dir: &Path, rounds: u64) {
    let rays = |name: &str| {
        read_records(&dir.join(name))
            .iter()
            .map(to_ray)
            .collect::<Vec<_>>()
    };
    let (closest, shadow) = (rays("pt_closest.bin"), rays("pt_shadow.bin"));
    let info = std::fs::read_to_string(dir.join("pt.txt")).expect("pt.txt");
    let samples = info_field(&info, "samples") as f64;
    let spp = info_field(&info, "spp");
    let (want_t, want_blocked) = (
        read_f32s(&dir.join("sylva_pt_closest.bin")),
        read_f32s(&dir.join("sylva_pt_shadow.bin")),
    );
    for round in 0..rounds {
        let t0 = Instant::now();
        let t = black_box(closest_t(world, &closest));
        let tc = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let b = black_box(blocked(world, &shadow));
        let ts = t1.elapsed().as_secs_f64();
        assert!(
            t == want_t && b == want_blocked,
            "the replay's hits differ from the dump's"
        );
        let blocked = b.iter().filter(|&&x| x != 0.0).count();
        println!(
            "replay round {round}: closest {:.3} Mrays/s ({:.3} s), shadow {:.3} Mrays/s ({:.3} s), \
             {:.3} s per M samples, {blocked} of {} shadow rays blocked",
            closest.len() as f64 / tc / 1e6,
            tc,
            shadow.len() as f64 / ts / 1e6,
            ts,
            (tc + ts) / (samples / 1e6),
            shadow.len()
        );
        // The camera rays (a pinhole: those from the first ray's origin),
        // one at a time and in packets of up to PACKET of a pixel's
        // samples, as the film traces them.
        let camera: Vec<Ray> = closest
            .iter()
            .filter(|r| r.origin == closest[0].origin)
            .copied()
            .collect();
        let t0 = Instant::now();
        black_box(closest_t(world, &camera));
        let single = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let mut hits = [Hit::none(0.0); PACKET];
        for p in camera.chunks(spp).flat_map(|pixel| pixel.chunks(PACKET)) {
            world.intersect_packet(p, &mut hits[..p.len()]);
            black_box(&hits);
        }
        let packed = t1.elapsed().as_secs_f64();
        println!(
            "replay round {round}: {} camera rays one at a time {:.3} Mrays/s, in packets of {PACKET} {:.3} Mrays/s ({:.3}x)",
            camera.len(),
            camera.len() as f64 / single / 1e6,
            camera.len() as f64 / packed / 1e6,
            single / packed
        );
    }
}

fn main() {
    let n = env_u64("SYLVA_RENDER_INSTANCES", 100_000) as usize;
    let div = env_u64("SYLVA_RENDER_DIV", 1).max(1) as u32;
    let repeats = env_u64("SYLVA_RENDER_REPEATS", 1).max(1);
    let (w, h) = ((WIDTH / div).max(1), (HEIGHT / div).max(1));
    let t = Instant::now();
    let world = forest_world(n, w, h);
    eprintln!(
        "scene: {n} instances over {SIDE} m, built in {:.2} s; {} threads",
        t.elapsed().as_secs_f64(),
        rayon::current_num_threads()
    );
    let spp = env_u64("SYLVA_RENDER_SPP", SPP as u64).max(1) as u32;
    let s = settings(w, h, spp, env_u64("SYLVA_RENDER_SEED", 1));
    if let Ok(dir) = std::env::var("SYLVA_RENDER_DUMP") {
        #[cfg(feature = "ray-log")]
        {
            write_dump(&world, &s, Path::new(&dir));
            return;
        }
        #[cfg(not(feature = "ray-log"))]
        panic!("SYLVA_RENDER_DUMP={dir} needs the bench built with --features ray-log");
    }
    if let Ok(dir) = std::env::var("SYLVA_RENDER_REPLAY") {
        replay(
            &world,
            Path::new(&dir),
            env_u64("SYLVA_RENDER_REPLAY_ROUNDS", 5),
        );
    }
    let samples = (w * h * spp) as f64;
    for run in 0..repeats {
        let (c0, t0) = (cpu_seconds(), Instant::now());
        let film = render_world(&world, IntegratorKind::Path, DEPTH, &s, &|_, _| {});
        let wall = t0.elapsed().as_secs_f64();
        let cpu = cpu_seconds() - c0;
        let mean: Vec3 = film.color.iter().copied().sum::<Vec3>() / film.color.len() as f32;
        if let Ok(p) = std::env::var("SYLVA_RENDER_REFERENCE")
            && let Some((rmse, rel)) = reference(Path::new(&p), &film.color)
        {
            // Efficiency: inverse of (error x cost); higher is better.
            println!(
                "vs reference: RMSE {rmse:.4}, relative MSE {rel:.5}, efficiency 1/(relMSE x CPU-s) {:.2}",
                1.0 / (rel * cpu)
            );
        }
        println!(
            "render {w}x{h}x{spp} depth {DEPTH}, run {run}: {:.3} M samples/s wall, {:.3} CPU-s per M samples, {:.2} rays/sample, {:.1} s wall, {:.2} CPU-s, mean radiance {:.4} {:.4} {:.4}",
            samples / wall / 1e6,
            cpu / (samples / 1e6),
            film.rays as f64 / samples,
            wall,
            cpu,
            mean.x,
            mean.y,
            mean.z
        );
    }
    if env_u64("SYLVA_RENDER_CRITERION", 0) != 0 {
        let (cw, ch) = (64, 36);
        let small = forest_world(n, cw, ch);
        let s = settings(cw, ch, SPP, 1);
        let mut c = Criterion::default().sample_size(10).configure_from_args();
        let mut g = c.benchmark_group("render");
        g.throughput(Throughput::Elements((cw * ch * SPP) as u64));
        g.bench_function("forest_64x36x16_depth5", |b| {
            b.iter(|| {
                black_box(render_world(
                    &small,
                    IntegratorKind::Path,
                    DEPTH,
                    &s,
                    &|_, _| {},
                ))
            })
        });
        g.finish();
        c.final_summary();
    }
}
