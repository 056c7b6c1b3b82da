//! `sylva derive` and `sylva grow`: a grammar to its derived string, a
//! grammar or a generator's preset to a PLY or OBJ mesh.
//!
//! ```text
//! sylva derive ecosystems/plants/abop_fig_1_24a.lsys -n 2 --seed 1
//! sylva grow ecosystems/plants/abop_fig_2_6_monopodial.lsys --detail medium -o tree.ply
//! sylva grow --preset quaking_aspen --set levels=2 --lod -o aspen.obj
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
    /// Module-count limit of the derivation, 1..=200000000 (default
    /// 50000000); at most 20 times it may be rewritten over all steps.
    #[arg(long)]
    pub limit: Option<usize>,
}

/// Grows a grammar, or a Weber-Penn or phyllotaxis preset, into a
/// triangle mesh and writes it as PLY or OBJ.
#[derive(Args, Debug)]
pub struct GrowArgs {
    /// The grammar (.lsys); not with --preset.
    #[arg(required_unless_present = "preset", conflicts_with = "preset")]
    pub file: Option<PathBuf>,
    /// A generator preset instead of a grammar: quaking_aspen,
    /// black_tupelo, weeping_willow, california_black_oak, sassafras,
    /// balsam_fir (Weber-Penn trees) or sunflower, daisy (phyllotaxis).
    #[arg(long)]
    pub preset: Option<String>,
    /// Changes a preset parameter, as in `[species.overrides]`: `--set
    /// levels=2 --set 'length=[1, 0.3, 0.5]'` (repeatable).
    #[arg(long = "set", value_name = "NAME=VALUE")]
    pub set: Vec<String>,
    /// Also build the level-of-detail chain a species gets (grammar or
    /// preset) and print each level's triangles and error.
    #[arg(long)]
    pub lod: bool,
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
    /// Output mesh, .ply (binary) or .obj (materials bark, leaf, flower).
    #[arg(short = 'o', long)]
    pub output: PathBuf,
    /// Module-count limit of the derivation, 1..=200000000 (default
    /// 50000000); at most 20 times it may be rewritten over all steps.
    #[arg(long)]
    pub limit: Option<usize>,
}

fn load(file: &PathBuf, limit: Option<usize>) -> Result<LSystem> {
    let mut l = LSystem::parse_file(file)?;
    if let Some(limit) = limit {
        let max = sylva::lsystem::derive::MAX_MODULE_LIMIT;
        anyhow::ensure!(
            (1..=max).contains(&limit),
            "--limit {limit}: must be in 1..={max} (modules)"
        );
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
    let obj = ext.is_some_and(|e| e.eq_ignore_ascii_case("obj"));
    if !obj && !ext.is_some_and(|e| e.eq_ignore_ascii_case("ply")) {
        bail!(
            "-o {}: grow writes PLY or OBJ, so the file name must end in .ply or .obj",
            args.output.display()
        );
    }
    if let Some(preset) = args.preset.clone() {
        super::check_outputs(&[&args.output], &[] as &[PathBuf])?;
        return grow_preset(&args, &preset, &detail, obj);
    }
    anyhow::ensure!(
        args.set.is_empty(),
        "--set goes with --preset (a grammar's parameters are its #defines)"
    );
    let file = args.file.clone().context("give a grammar or --preset")?;
    super::check_outputs(&[&args.output], &[&file])?;
    let l = load(&file, args.limit)?;
    let t0 = std::time::Instant::now();
    let s = l.derive(args.steps, args.seed)?;
    let t1 = std::time::Instant::now();
    let (mesh, stats) = l.mesh(&s, &detail)?;
    let t2 = std::time::Instant::now();
    write_mesh(&args.output, &mesh, obj)?;
    eprintln!(
        "{}: {} modules ({:.3} s), {} triangles, {} vertices ({:.3} s), {} branches, {} segments, {} leaves, {} flowers -> {}",
        file.display(),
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
    if args.lod {
        let t = std::time::Instant::now();
        let chain = sylva::lod::LodChain::from_lsystem(&l, &s, sylva::scene::plants::MAX_LEVELS)?;
        print_chain(&chain, t);
    }
    Ok(())
}

/// Prints a level-of-detail chain's triangles and errors.
fn print_chain(chain: &sylva::lod::LodChain, started: std::time::Instant) {
    eprintln!(
        "lod chain ({:.3} s): triangles {:?}, errors (m) {:?}",
        started.elapsed().as_secs_f64(),
        chain.triangle_counts(),
        chain
            .errors()
            .iter()
            .map(|e| (e * 1e4).round() / 1e4)
            .collect::<Vec<_>>()
    );
}

fn write_mesh(path: &std::path::Path, mesh: &sylva::geometry::Mesh, obj: bool) -> Result<()> {
    let written = match obj {
        true => sylva::geometry::obj::write_obj(path, mesh, &["bark", "leaf", "flower"]),
        false => sylva::geometry::ply::write_ply(path, mesh),
    };
    written.with_context(|| format!("writing {}", path.display()))
}

/// `--set NAME=VALUE` flags as an overrides table (values in TOML).
fn overrides(sets: &[String]) -> Result<Option<toml::Table>> {
    let mut table = toml::Table::new();
    for s in sets {
        let Some((k, v)) = s.split_once('=') else {
            bail!("--set {s}: expected NAME=VALUE, e.g. --set levels=2");
        };
        let line: toml::Table = toml::from_str(&format!("{} = {}", k.trim(), v.trim()))
            .map_err(|e| anyhow::anyhow!("--set {s}: {}", e.message()))?;
        table.extend(line);
    }
    Ok((!table.is_empty()).then_some(table))
}

/// `sylva grow --preset`: a generator's preset to a mesh.
fn grow_preset(args: &GrowArgs, preset: &str, detail: &Detail, obj: bool) -> Result<()> {
    use sylva::plants::{phyllotaxis, weber_penn};
    let generator = if weber_penn::PRESETS.contains(&preset) {
        "weber-penn"
    } else if phyllotaxis::PRESETS.contains(&preset) {
        "phyllotaxis"
    } else {
        bail!(
            "--preset {preset}: unknown (Weber-Penn: {}; phyllotaxis: {})",
            weber_penn::PRESETS.join(", "),
            phyllotaxis::PRESETS.join(", ")
        );
    };
    let table = overrides(&args.set)?;
    let t0 = std::time::Instant::now();
    let sk = sylva::plants::grow(generator, preset, table.as_ref(), args.seed)
        .map_err(|e| anyhow::anyhow!("--preset {preset}: {e}"))?;
    let t1 = std::time::Instant::now();
    let mesh = sk.mesh(detail);
    let t2 = std::time::Instant::now();
    write_mesh(&args.output, &mesh, obj)?;
    eprintln!(
        "{preset}: stems per level {:?}, {} cards, {} points; {} triangles, {} vertices; \
         grown in {:.3} s, meshed in {:.3} s -> {}",
        sk.stems_per_level(),
        sk.cards.len(),
        sk.points.len(),
        mesh.triangles.len(),
        mesh.positions.len(),
        (t1 - t0).as_secs_f64(),
        (t2 - t1).as_secs_f64(),
        args.output.display()
    );
    if let Some((lo, hi)) = mesh.bounds() {
        eprintln!("bounds: {lo:.3} .. {hi:.3}");
    }
    if args.lod {
        let t = std::time::Instant::now();
        let remesh =
            |d: &Detail| -> Result<sylva::geometry::Mesh, sylva::lod::LodError> { Ok(sk.mesh(d)) };
        let chain = sylva::lod::LodChain::from_remesher(
            &remesh,
            sk.max_width(),
            sylva::scene::plants::MAX_LEVELS,
        )?;
        print_chain(&chain, t);
    }
    if let Some(rss) = super::peak_rss_bytes() {
        eprintln!("peak RSS {}", super::human_bytes(rss));
    }
    Ok(())
}
