//! Dumps the traversal bench forest (the one of `benches/traversal.rs` and
//! `examples/traversal_probe.rs`) so another tracer can be measured on the
//! exact same geometry and rays, and traces it with Sylva in the same run.
//! Used by `tools/embree/run.sh` for an Embree baseline.
//!
//! `cargo run --release --example forest_dump -- [instances] [dir]`
//! (defaults: 100000, `/tmp/sylva_forest_<instances>`).
//!
//! Files written to `dir` (all little-endian, no padding):
//!
//! ```text
//! meshes.bin     u32 mesh count, then per mesh: u32 vertices, u32 triangles,
//!                vertices x 3 f32 positions, triangles x 3 u32 indices
//! instances.bin  per instance (52 B): world_from_instance as 12 f32,
//!                column-major 3x4 (x axis, y axis, z axis, translation),
//!                then u32 prototype (mesh index)
//! rays_random.bin, rays_coherent.bin    `sylva trace` ray files (6 f32 a ray)
//! sylva_random.bin, sylva_coherent.bin  Sylva's closest-hit t (f32, +inf miss)
//! sylva.txt      Sylva's figures, one `key value` a line
//! ```
//!
//! Sylva traces the ray files as parsed back from their bytes, through
//! `sylva::bench::replay::trace_rays` (the `sylva trace` path), on a 2-thread
//! rayon pool; Mrays/s is wall time, the median of 5 runs.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use sylva::accel::{Blas, Instance, Ray, TwoLevelBvh};
use sylva::bench::forest;
#[path = "../benches/support/eye.rs"]
mod eye;
use sylva::bench::replay::{Mode, TraceOutput, parse_rays, trace_rays, write_hits, write_rays};

/// A `kB` field of /proc/self/status, in bytes (0 where unavailable).
fn status_bytes(field: &str) -> u64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .find_map(|l| l.strip_prefix(field))
        .and_then(|rest| rest.trim_start_matches(':').split_whitespace().next())
        .and_then(|kb| kb.parse::<u64>().ok())
        .map_or(0, |kb| kb * 1024)
}

fn write_file(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?,
    );
    f.write_all(bytes)
        .and_then(|_| f.flush())
        .with_context(|| format!("writing {}", path.display()))
}

fn mesh_bytes(meshes: &[forest::Mesh]) -> Vec<u8> {
    let mut b = Vec::new();
    b.extend_from_slice(&(meshes.len() as u32).to_le_bytes());
    for m in meshes {
        b.extend_from_slice(&(m.positions.len() as u32).to_le_bytes());
        b.extend_from_slice(&(m.triangles.len() as u32).to_le_bytes());
        for p in &m.positions {
            for x in p.to_array() {
                b.extend_from_slice(&x.to_le_bytes());
            }
        }
        for t in &m.triangles {
            for i in t {
                b.extend_from_slice(&i.to_le_bytes());
            }
        }
    }
    b
}

fn instance_bytes(instances: &[Instance]) -> Vec<u8> {
    let mut b = Vec::with_capacity(instances.len() * 52);
    for inst in instances {
        for x in inst.world_from_instance().to_cols_array() {
            b.extend_from_slice(&x.to_le_bytes());
        }
        b.extend_from_slice(&inst.blas().to_le_bytes());
    }
    b
}

fn ray_records(rays: &[Ray]) -> Vec<[f32; 6]> {
    rays.iter()
        .map(|r| {
            let (o, d) = (r.origin, r.direction);
            [o.x, o.y, o.z, d.x, d.y, d.z]
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Five closest-hit runs: median Mrays/s wall, median Mrays per 2
/// CPU-seconds, and the last run's output.
fn time_trace(scene: &TwoLevelBvh, recs: &[[f32; 6]]) -> (f64, f64, TraceOutput) {
    let (mut times, mut cpu) = (Vec::new(), Vec::new());
    let mut out = TraceOutput::default();
    for _ in 0..5 {
        let c0 = sylva::bench::cpu_seconds();
        out = trace_rays(scene, glam::DVec3::ZERO, recs, Mode::Closest);
        cpu.push(sylva::bench::cpu_seconds() - c0);
        times.push(out.trace_time.as_secs_f64());
    }
    let mrays = recs.len() as f64 / 1e6 / median(times);
    // On a shared machine wall time counts other processes' slices too;
    // rays per CPU-second times 2 is "2 threads with 2 free cores".
    let mrays_cpu = 2.0 * recs.len() as f64 / 1e6 / median(cpu).max(1e-9);
    (mrays, mrays_cpu, out)
}

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let n: usize = match args.next() {
        Some(a) => a
            .parse()
            .with_context(|| format!("instance count {a:?} is not a number"))?,
        None => 100_000,
    };
    let dir = args.next().map_or_else(
        || PathBuf::from(format!("/tmp/sylva_forest_{n}")),
        PathBuf::from,
    );
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build_global()
        .context("rayon pool")?;

    // The forest traversal_probe and the criterion bench use.
    let f = forest::bench_forest(n);
    let (side, meshes, instances) = (f.side, f.meshes, f.instances);
    write_file(&dir.join("meshes.bin"), &mesh_bytes(&meshes))?;
    write_file(&dir.join("instances.bin"), &instance_bytes(&instances))?;

    // Build first, before the rays exist, so the peak RSS after the build
    // is the build's own (the instance records already exist and move in).
    let rss0 = status_bytes("VmRSS");
    let t0 = Instant::now();
    let blas: Vec<Blas> = meshes
        .iter()
        .map(|m| Blas::build(&m.positions, &m.triangles))
        .collect();
    let blas_s = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let scene = TwoLevelBvh::build(blas, instances, vec![]);
    let tlas_s = t1.elapsed().as_secs_f64();
    let (hwm, rss1) = (status_bytes("VmHWM"), status_bytes("VmRSS"));
    let rss_per_inst = hwm.saturating_sub(rss0) as f64 / (n + 1) as f64;
    let rss_after_per_inst = rss1.saturating_sub(rss0) as f64 / (n + 1) as f64;
    let mem = scene.memory();

    let (coherent, random) = forest::bench_rays(side, eye::bench_eye());
    let mut report = format!(
        "instances {}\nside {side}\nblas_build_s {blas_s:.4}\ntlas_build_s {tlas_s:.4}\n\
         bytes_per_instance {:.1}\nrss_delta_per_instance {rss_per_inst:.1}\n\
         rss_after_per_instance {rss_after_per_inst:.1}\n",
        n + 1,
        mem.bytes_per_instance()
    );
    println!(
        "sylva: {} instances (+ground), side {side:.1} m, BLAS build {:.3} s, TLAS build {:.3} s, \
         {:.1} B/instance (records+TLAS), RSS - RSS before build: peak {rss_per_inst:.1}, \
         after {rss_after_per_inst:.1} B/instance",
        n,
        blas_s,
        tlas_s,
        mem.bytes_per_instance()
    );
    for (name, rays) in [("random", &random), ("coherent", &coherent)] {
        let path = dir.join(format!("rays_{name}.bin"));
        write_rays(&path, &ray_records(rays))?;
        // Trace what the file holds, bit for bit, as the other tracer will.
        let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
        let recs = parse_rays(&bytes);
        let (mrays, mrays_cpu, out) = time_trace(&scene, &recs);
        println!(
            "sylva {name:>8}: {mrays:6.3} Mrays/s wall (median of 5, 2 threads), \
             {mrays_cpu:6.3} per 2 CPU-s, {} hits of {}",
            out.hits,
            recs.len()
        );
        report.push_str(&format!(
            "mrays_{name} {mrays:.4}\nmrays_cpu_{name} {mrays_cpu:.4}\nhits_{name} {}\n",
            out.hits
        ));
        write_hits(&dir.join(format!("sylva_{name}.bin")), &out.t)?;
    }
    write_file(&dir.join("sylva.txt"), report.as_bytes())?;
    println!("wrote {}", dir.display());
    Ok(())
}
