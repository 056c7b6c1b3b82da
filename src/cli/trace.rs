//! `sylva trace FILE --rays rays.f32 [--any-hit] [--hits hits.f32]
//! [--expect key.f32]`: ray replay against a scene file (formats in
//! `sylva::bench::replay`), and agreement with an answer key
//! (`sylva::bench::rays::compare`).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use sylva::bench::rays;
use sylva::bench::replay::{self, Mode, Order};

use super::with_threads;

/// Arguments of `sylva trace`.
#[derive(Args, Debug)]
pub struct TraceArgs {
    /// The scene file (TOML).
    pub file: PathBuf,
    /// Rays: raw little-endian f32, six per ray (origin xyz, direction xyz).
    #[arg(long)]
    pub rays: PathBuf,
    /// Any-hit queries (shadow rays): writes 1.0 for a hit, inf for a miss.
    #[arg(long)]
    pub any_hit: bool,
    /// Output: one little-endian f32 per ray (hit t, inf for a miss).
    #[arg(long)]
    pub hits: Option<PathBuf>,
    /// Level of detail, as for `render`: `on` picks each instance's level
    /// for the scene's camera, `off` traces every instance at full detail
    /// (the geometry another tracer is given). Default: the file's `[lod]`.
    #[arg(long, value_parser = ["on", "off"])]
    pub lod: Option<String>,
    /// An answer key (a hit file, e.g. from `sylva rays --hits` or another
    /// tracer): prints the fraction of rays that agree on hit or miss and
    /// on t; exit status 1 when either is below --min-agreement, 2 on an
    /// error.
    #[arg(long)]
    pub expect: Option<PathBuf>,
    /// Relative tolerance on t for --expect: |a - b| <= tol * max(|a|, |b|).
    #[arg(long, default_value_t = 1e-4)]
    pub tolerance: f32,
    /// Smallest fraction of agreeing rays (hit or miss, and t) that passes
    /// --expect.
    #[arg(long, default_value_t = 0.999)]
    pub min_agreement: f64,
    /// Partial re-braiding: the most TLAS references an instance may be
    /// split into, each a group of its BLAS root's children (1..=8; 1:
    /// whole instances). Separates overlapping instances (dense crowns) in
    /// the top level, for memory: on the peers' forest 77 bytes per
    /// instance whole, 113 with 2 references, 176 with 4. Default: 1.
    #[arg(long, value_name = "N")]
    pub rebraid: Option<usize>,
    /// With --rebraid: open an instance only where its groups' boxes have
    /// less than this times the surface area of its whole box (default 0.9;
    /// larger opens more instances).
    #[arg(long, value_name = "G")]
    pub rebraid_gain: Option<f32>,
    /// Count the work per ray (TLAS and BLAS nodes tested, instances
    /// entered, 4-triangle blocks tested) and print it: closest hits only,
    /// slower; the counts do not depend on the machine's load.
    #[arg(long, conflicts_with = "any_hit")]
    pub counts: bool,
    /// Trace the rays this many times in one process and report the
    /// median time (as the Embree harness of `tools/embree` does), so one
    /// slow moment of a shared machine does not decide the figure.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=100))]
    pub repeat: u32,
    /// The order the rays are traced in: `sorted` groups rays that leave
    /// nearby points in nearby directions (a Morton order over the batch's
    /// origins and directions, sorted in the timed part), so each finds in
    /// cache what its neighbour loaded; `given` traces one after another
    /// in the file's order, as Embree's `rtcIntersect1` loop does. The hit
    /// file is in the file's order and the same bits either way
    #[arg(long, value_parser = ["sorted", "given"], default_value = "sorted")]
    pub order: String,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

pub fn run(args: TraceArgs) -> Result<()> {
    // Cheap checks first: the ray file's size and the output folder.
    replay::check_ray_file(&args.rays)?;
    if let Some(h) = &args.hits {
        let mut inputs = vec![&args.file, &args.rays];
        inputs.extend(&args.expect);
        super::check_outputs(&[h], &inputs)?;
    }
    anyhow::ensure!(
        args.tolerance >= 0.0 && (0.0..=1.0).contains(&args.min_agreement),
        "--tolerance must be >= 0 and --min-agreement within [0, 1]"
    );
    let key = args.expect.as_deref().map(rays::read_hits).transpose()?;
    if let (Some(key), Some(n)) = (&key, replay::check_ray_file(&args.rays)?) {
        anyhow::ensure!(
            key.len() as u64 == n,
            "{}: {} values, but {} holds {n} rays",
            args.expect
                .as_ref()
                .map_or(String::new(), |p| p.display().to_string()),
            key.len(),
            args.rays.display()
        );
    }
    let scene = sylva::scene::load(&args.file)?;
    let mode = if args.any_hit {
        Mode::Any
    } else if args.counts {
        Mode::Counted
    } else {
        Mode::Closest
    };
    let order = if args.order == "given" {
        Order::Given
    } else {
        Order::Sorted
    };
    let out = with_threads(args.threads, || -> Result<_> {
        let t0 = Instant::now();
        let overrides = sylva::scene::Overrides {
            lod: args.lod.as_deref().map(|v| v == "on"),
            rebraid: args.rebraid,
            rebraid_gain: args.rebraid_gain,
            ..Default::default()
        };
        overrides.validate().map_err(anyhow::Error::msg)?;
        let (world, report) = sylva::scene::build(&scene, &overrides)?;
        let build = t0.elapsed();
        for w in &report.warnings {
            eprintln!("warning: {w}");
        }
        let mut out = replay::trace_file(&world.accel, world.origin, &args.rays, mode, order)?;
        let mut times = vec![out.trace_time];
        for _ in 1..args.repeat {
            times.push(
                replay::trace_file(&world.accel, world.origin, &args.rays, mode, order)?.trace_time,
            );
        }
        times.sort();
        out.trace_time = times[times.len() / 2];
        let refs =
            world.accel.reference_count() as f64 / world.accel.instance_count().max(1) as f64;
        Ok((out, build, refs, world.accel.memory().bytes_per_instance()))
    })??;
    let (out, build, refs, bytes) = (out.0, out.1, out.2, out.3);
    let count = out.t.len();
    let secs = out.trace_time.as_secs_f64();
    println!(
        "rays {count}, {} {} ({:.4} of all), invalid (NaN/inf/zero direction, counted as misses) {}",
        if args.any_hit { "occluded" } else { "hits" },
        out.hits,
        out.hits as f64 / count.max(1) as f64,
        out.invalid
    );
    println!(
        "build {:.3} s, trace {:.3} s{}, {:.2} Mrays/s ({} mode)",
        build.as_secs_f64(),
        secs,
        if args.repeat > 1 {
            format!(" (median of {})", args.repeat)
        } else {
            String::new()
        },
        count as f64 / secs.max(1e-9) / 1e6,
        if args.any_hit {
            "any-hit"
        } else {
            "closest-hit"
        }
    );
    println!(
        "TLAS references {refs:.3} per instance, {bytes:.1} bytes per instance (records and TLAS)"
    );
    if args.counts {
        let c = &out.counts;
        let per = |v: u64| v as f64 / c.rays.max(1) as f64;
        println!(
            "per ray: TLAS nodes {:.2}, instances entered {:.2}, BLAS nodes {:.2}, 4-triangle blocks {:.2}",
            per(c.tlas_nodes),
            per(c.instances),
            per(c.blas_nodes),
            per(c.tri4)
        );
    }
    if let Some(h) = &args.hits {
        replay::write_hits(h, &out.t)?;
        println!("wrote {}", h.display());
    }
    if let (Some(key), Some(path)) = (&key, &args.expect) {
        anyhow::ensure!(
            key.len() == count,
            "{}: {} values, but {count} rays were traced",
            path.display(),
            key.len()
        );
        let a = rays::compare(key, &out.t, args.tolerance, args.any_hit);
        println!(
            "agreement with {}: hit or miss {:.6} ({} of {count}), t within {} {:.6}{}",
            path.display(),
            a.hit_fraction(),
            a.same_hit,
            if args.any_hit {
                "(any-hit: not compared)".to_string()
            } else {
                format!("{:e}", args.tolerance)
            },
            a.t_fraction(),
            a.first_disagreement.map_or(String::new(), |k| format!(
                "; first ray that disagrees: {k}"
            ))
        );
        let worst = a.hit_fraction().min(a.t_fraction());
        if worst < args.min_agreement {
            return Err(super::diff::AboveThreshold(format!(
                "agreement {worst:.6} is below --min-agreement {}",
                args.min_agreement
            ))
            .into());
        }
    }
    Ok(())
}
