//! `sylva bench`: the scaling sweep (see `sylva::bench`), with a progress
//! bar per step, a table on stdout, and `bench.csv` / `bench.png` in --out.
//!
//! ```text
//! sylva bench --min 1e3 --max 1e7 --steps-per-decade 2 --out bench-out
//! ```

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use sylva::bench::{Event, Prototypes, STAGES, SweepConfig};

use super::{human_bytes, progress_bar, with_threads};

/// Arguments of `sylva bench`.
#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Smallest instance count (1e3 notation accepted).
    #[arg(long, default_value = "1e3", value_parser = parse_count)]
    pub min: u64,
    /// Largest instance count.
    #[arg(long, default_value = "1e7", value_parser = parse_count)]
    pub max: u64,
    /// Log steps per decade of instance count.
    #[arg(long, default_value_t = 2)]
    pub steps_per_decade: u32,
    /// Output folder for bench.csv and bench.png.
    #[arg(long, default_value = "bench-out")]
    pub out: PathBuf,
    /// Largest memory a step of the sweep may need, in bytes (1e9 notation
    /// accepted; default 75% of MemTotal): larger steps are skipped.
    #[arg(long, value_parser = parse_count)]
    pub memory_limit: Option<u64>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Folder of the prototype grammars, relative to the current folder.
    #[arg(long, default_value = "ecosystems/plants")]
    pub plants: PathBuf,
    /// Use procedural trees instead of the grammars (no files needed).
    #[arg(long)]
    pub synthetic: bool,
    /// Skip the flattened single-level baseline.
    #[arg(long)]
    pub no_flat: bool,
    /// Skip the extra LOD-on run (the `LOD ns` column).
    #[arg(long)]
    pub no_lod: bool,
    /// Largest triangle count of the flattened baseline.
    #[arg(long, default_value = "5e7", value_parser = parse_count)]
    pub flat_max_triangles: u64,
    /// Placement seed.
    #[arg(long, default_value_t = 42)]
    pub seed: u64,
}

/// A non-negative whole number, in plain or `1e6` notation.
pub fn parse_count(s: &str) -> Result<u64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("\"{s}\" is not a number"))?;
    if v.is_finite() && v >= 1.8e19 {
        return Err(format!("\"{s}\" is too large (at most 1.8e19)"));
    }
    if !(v.is_finite() && v >= 0.0 && v.fract() == 0.0) {
        return Err(format!("\"{s}\" is not a non-negative whole number"));
    }
    Ok(v as u64)
}

pub fn run(args: BenchArgs) -> Result<()> {
    // Argument checks and the output folder first, before any work.
    sylva::bench::counts(args.min, args.max, args.steps_per_decade)?;
    if !args.synthetic {
        check_grammars(&args.plants)?;
    }
    let created = !args.out.exists();
    sylva::bench::check_out_dir(&args.out)?;
    let result = sweep(&args);
    if result.is_err() && created {
        // Only removes a folder that is still empty.
        let _ = std::fs::remove_dir(&args.out);
    }
    result
}

/// The grammars the sweep grows, parsed before any output is created.
fn check_grammars(dir: &std::path::Path) -> Result<()> {
    anyhow::ensure!(
        dir.is_dir(),
        "--plants {}: grammar folder not found (give --plants DIR or --synthetic)",
        dir.display()
    );
    for (file, _) in sylva::bench::GRAMMARS {
        sylva::lsystem::LSystem::parse_file(dir.join(file))?;
    }
    Ok(())
}

fn sweep(args: &BenchArgs) -> Result<()> {
    let cfg = SweepConfig {
        min: args.min,
        max: args.max,
        steps_per_decade: args.steps_per_decade,
        memory_limit: args
            .memory_limit
            .or_else(sylva::bench::default_memory_limit)
            .unwrap_or(4 << 30),
        prototypes: if args.synthetic {
            Prototypes::Synthetic
        } else {
            Prototypes::Grammars(args.plants.clone())
        },
        seed: args.seed,
        flat_max_triangles: args.flat_max_triangles,
        flat: !args.no_flat,
        lod: !args.no_lod,
    };
    eprintln!(
        "memory limit {} ({} bytes)",
        human_bytes(cfg.memory_limit),
        cfg.memory_limit
    );
    let result = with_threads(args.threads, || {
        let mut bar: Option<indicatif::ProgressBar> = None;
        let r = sylva::bench::run_sweep(&cfg, &mut |e| match e {
            Event::Step {
                index,
                total,
                count,
            } => {
                let b = progress_bar(STAGES.len() as u64, &format!("{}/{}", index + 1, total));
                b.set_message(format!("{count}"));
                bar = Some(b);
            }
            Event::Stage(s) => {
                if let Some(b) = &bar {
                    b.set_position(s as u64);
                }
            }
            Event::Done(row) => {
                if let Some(b) = bar.take() {
                    b.finish_and_clear();
                }
                eprintln!(
                    "{:>10} instances: tlas {:.3} s, {:.1} B/inst, primary {:.1} ns/ray, shadow {:.1} ns/ray, path {:.0} samples/s",
                    row.instances,
                    row.tlas_build_s,
                    row.bytes_per_instance,
                    row.primary_ns(),
                    row.shadow_ns(),
                    row.path_samples_per_s
                );
            }
        });
        if let Some(b) = bar.take() {
            b.finish_and_clear();
        }
        r
    })??;
    println!(
        "prototypes: {} ({} unique triangles, BLAS {} built in {:.3} s); {} threads",
        result
            .prototypes
            .iter()
            .map(|(n, t)| format!("{n}: {t} tris"))
            .collect::<Vec<_>>()
            .join(", "),
        result.unique_triangles,
        human_bytes(result.blas_bytes),
        result.blas_build_s,
        result.threads
    );
    print!("{}", result.table());
    if let Some(g) = result.time_growth() {
        println!(
            "primary time per ray, last step / first step: {g:.2}x (from {} to {} instances)",
            result.rows.first().map_or(0, |r| r.instances),
            result.rows.last().map_or(0, |r| r.instances)
        );
    }
    if !result.peak_is_per_step {
        println!("peak RSS is the process-wide peak (VmHWM could not be reset)");
    }
    for n in &result.notes {
        println!("{n}");
    }
    if let Some(s) = &result.stopped {
        println!("{s}");
    }
    // The table and its plot as one set.
    let (csv, png) =
        sylva::output::write_together(|| -> Result<_> { Ok(result.write(&args.out)?) })?;
    println!("wrote {} and {}", csv.display(), png.display());
    Ok(())
}
