//! `sylva info`: build a scene and print its counts and memory.

use super::render::print_world_summary;
use super::{human_bytes, peak_rss_bytes, with_threads};
use std::path::PathBuf;
use std::time::Instant;

/// Build a scene without rendering it and print instance and triangle
/// counts, memory by category and peak RSS.
#[derive(clap::Args, Debug)]
pub struct InfoArgs {
    /// The scene or ecosystem file (TOML).
    pub file: PathBuf,
    /// Level of detail on or off (see `sylva render --help`).
    #[arg(long, value_parser = ["on", "off"])]
    pub lod: Option<String>,
    /// Build quality of the top-level BVH over the instances: `balanced`
    /// (the default); `fast`, a little quicker to build for millions of
    /// instances, rays a little slower; `high`, about 4x the build time up
    /// to 2^17 instances, rays about as fast on a forest. (Balanced and fast
    /// bin SAH on samples of 2^15 and 2^11 instances; high uses obvhs's PLOC
    /// with reinsertion; see docs/DESIGN.md.)
    #[arg(long, value_parser = ["fast", "balanced", "high"])]
    pub tlas: Option<String>,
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
    /// Worker threads, 1..=1024 (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

pub fn run(args: InfoArgs) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let scene = sylva::scene::load(&args.file)?;
    let overrides = sylva::scene::Overrides {
        lod: args.lod.as_deref().map(|v| v == "on"),
        tlas: args
            .tlas
            .as_deref()
            .and_then(sylva::accel::TlasQuality::from_name),
        rebraid: args.rebraid,
        rebraid_gain: args.rebraid_gain,
        ..Default::default()
    };
    overrides.validate().map_err(anyhow::Error::msg)?;
    let (world, report) = with_threads(args.threads, || sylva::scene::build(&scene, &overrides))??;
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    println!("{}", args.file.display());
    print_world_summary(&world, &report, true);
    println!(
        "lights {}, materials {}, build {:.2} s, peak RSS {}",
        world.lights.len(),
        world.materials.len(),
        t0.elapsed().as_secs_f64(),
        peak_rss_bytes()
            .map(human_bytes)
            .unwrap_or_else(|| "n/a".into())
    );
    Ok(())
}
