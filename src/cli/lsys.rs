//! `sylva derive` and `sylva grow`: a grammar to its derived string or to a
//! PLY mesh.
//!
//! ```text
//! sylva derive ecosystems/plants/abop_fig_1_24a.lsys -n 2 --seed 1
//! sylva grow ecosystems/plants/abop_fig_2_6_monopodial.lsys --detail medium -o tree.ply
//! ```

use anyhow::{Context, Result, bail};
use clap::Args;
use std::io::Write;
use std::path::PathBuf;
use sylva::lsystem::{Detail, LSystem};

/// Prints the string a grammar derives, in the grammar's notation.
#[derive(Args, Debug)]
pub struct DeriveArgs {
    /// The grammar (.lsys).
    pub file: PathBuf,
    /// Derivation steps (default: the file's `derivation length`).
    #[arg(short = 'n', long)]
    pub steps: Option<u32>,
    /// Seed of the stochastic productions and random functions.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print the string after the `interpretation:` rules instead.
    #[arg(long)]
    pub interpreted: bool,
    /// Module-count limit of the derivation (default 50000000); at most 20
    /// times it may be rewritten over all steps.
    #[arg(long)]
    pub limit: Option<usize>,
}

/// Grows a grammar into a triangle mesh and writes it as PLY.
#[derive(Args, Debug)]
pub struct GrowArgs {
    /// The grammar (.lsys).
    pub file: PathBuf,
    /// Derivation steps (default: the file's `derivation length`).
    #[arg(short = 'n', long)]
    pub steps: Option<u32>,
    /// Seed of the stochastic productions and random functions.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Detail preset: full, high, medium, low, lowest (or 0 = full .. 4 =
    /// lowest).
    #[arg(long, default_value = "full")]
    pub detail: String,
    /// Ring sides of the branch tubes, 3..=64, overriding the preset.
    #[arg(long)]
    pub sides: Option<u32>,
    /// Output PLY file.
    #[arg(short = 'o', long)]
    pub output: PathBuf,
    /// Module-count limit of the derivation (default 50000000); at most 20
    /// times it may be rewritten over all steps.
    #[arg(long)]
    pub limit: Option<usize>,
}

fn load(file: &PathBuf, limit: Option<usize>) -> Result<LSystem> {
    let mut l = LSystem::parse_file(file)?;
    if let Some(limit) = limit {
        anyhow::ensure!(limit >= 1, "--limit {limit}: must be at least 1");
        l.module_limit = limit;
    }
    Ok(l)
}

pub fn derive(args: DeriveArgs) -> Result<()> {
    let l = load(&args.file, args.limit)?;
    let s = l.derive(args.steps, args.seed)?;
    let s = match args.interpreted {
        true => l.interpretation(&s)?.unwrap_or(s),
        false => s,
    };
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    // Stream module by module: strings can be hundreds of megabytes.
    let mut buf = String::new();
    for i in 0..s.len() {
        if s.space_before(i) {
            buf.push(' ');
        }
        s.write_module(&mut buf, i).expect("writing to a String");
        if buf.len() > 1 << 16 {
            out.write_all(buf.as_bytes())?;
            buf.clear();
        }
    }
    buf.push('\n');
    out.write_all(buf.as_bytes())?;
    out.flush()?;
    Ok(())
}

pub fn grow(args: GrowArgs) -> Result<()> {
    let Some(mut detail) = Detail::preset(&args.detail) else {
        bail!(
            "--detail {}: expected full, high, medium, low, lowest or 0..4",
            args.detail
        );
    };
    if let Some(sides) = args.sides {
        anyhow::ensure!(
            (3..=64).contains(&sides),
            "--sides {sides}: must be in 3..=64"
        );
        detail.sides = sides;
    }
    detail.validate().map_err(anyhow::Error::msg)?;
    let ext = args.output.extension().and_then(|e| e.to_str());
    if !ext.is_some_and(|e| e.eq_ignore_ascii_case("ply")) {
        bail!(
            "-o {}: grow writes PLY, so the file name must end in .ply",
            args.output.display()
        );
    }
    super::check_outputs(&[&args.output], &[&args.file])?;
    let l = load(&args.file, args.limit)?;
    let t0 = std::time::Instant::now();
    let s = l.derive(args.steps, args.seed)?;
    let t1 = std::time::Instant::now();
    let (mesh, stats) = l.mesh(&s, &detail)?;
    let t2 = std::time::Instant::now();
    sylva::geometry::ply::write_ply(&args.output, &mesh)
        .with_context(|| format!("writing {}", args.output.display()))?;
    eprintln!(
        "{}: {} modules ({:.3} s), {} triangles, {} vertices ({:.3} s), {} branches, {} segments, {} leaves, {} flowers -> {}",
        args.file.display(),
        stats.modules,
        (t1 - t0).as_secs_f64(),
        stats.triangles,
        stats.vertices,
        (t2 - t1).as_secs_f64(),
        stats.branches,
        stats.segments,
        stats.leaves,
        stats.flowers,
        args.output.display()
    );
    if let Some((lo, hi)) = mesh.bounds() {
        eprintln!("bounds: {lo:.3} .. {hi:.3}");
    }
    Ok(())
}
