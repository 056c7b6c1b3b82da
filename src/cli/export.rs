//! `sylva export`: a scene, as built for rendering, to Mitsuba 3, pbrt-v4,
//! USD or glTF, instancing kept.

use super::{human_bytes, peak_rss_bytes, progress_bar, with_threads};
use anyhow::Context;
use std::path::PathBuf;
use std::time::Instant;
use sylva::export::Format;

/// Write a scene or ecosystem, after growing, simulation and level-of-detail
/// selection, in another renderer's format with its instancing kept: each
/// prototype level once, each instance a transform, the camera, sun, sky and
/// materials mapped to the target's nearest equivalent (what has none is
/// printed and written as a comment in the main file).
///
/// Formats: `mitsuba` (Mitsuba 3 XML, shapegroup + instance, PLY meshes),
/// `pbrt` (pbrt-v4, ObjectBegin / ObjectInstance, PLY meshes), `usd` (USD
/// text, a UsdGeomPointInstancer), `gltf` (glTF 2.0 with
/// EXT_mesh_gpu_instancing). The files go to the folder `-o` (created when
/// missing), all written atomically as one set.
#[derive(clap::Args, Debug)]
pub struct ExportArgs {
    /// The scene or ecosystem file (TOML).
    pub file: PathBuf,
    /// Target format: mitsuba, pbrt, usd or gltf.
    #[arg(long = "to")]
    pub to: String,
    /// Output folder (created when missing; files in it are replaced).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Level of detail: `on` exports each instance at the level `sylva
    /// render` would trace (one prototype per level in use), `off` every
    /// instance at full detail. Default: on when the file has a `[lod]`
    /// table, else off.
    #[arg(long, value_parser = ["on", "off"])]
    pub lod: Option<String>,
    /// Samples per pixel written to the target (overrides the file).
    #[arg(long)]
    pub spp: Option<u32>,
    /// Image width (overrides the file; also used for LOD selection).
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height (overrides the file; also used for LOD selection).
    #[arg(long)]
    pub height: Option<u32>,
    /// Worker threads, 1..=1024 (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print nothing but errors.
    #[arg(short, long)]
    pub quiet: bool,
}

pub fn run(args: ExportArgs) -> anyhow::Result<()> {
    let start = Instant::now();
    let format = Format::from_name(&args.to).with_context(|| {
        format!(
            "--to {}: unknown format (expected one of {})",
            args.to,
            Format::NAMES.join(", ")
        )
    })?;
    let overrides = sylva::scene::Overrides {
        spp: args.spp,
        width: args.width,
        height: args.height,
        lod: args.lod.as_deref().map(|v| v == "on"),
        ..Default::default()
    };
    overrides.validate().map_err(anyhow::Error::msg)?;
    super::check_threads(args.threads)?;
    let scene = sylva::scene::load(&args.file)?;
    let dir = &args.output;
    let created = prepare_dir(dir)?;
    let result = export(&args, &scene, &overrides, format);
    if result.is_err() && created {
        // Only what this command made: the folder and its empty sub-folders.
        let _ = std::fs::remove_dir(dir.join("meshes"));
        let _ = std::fs::remove_dir(dir.join("textures"));
        let _ = std::fs::remove_dir(dir);
    }
    let (report, build_time, write_time) = result?;
    if !args.quiet {
        for n in &report.unmapped {
            eprintln!("no {} equivalent: {n}", args.to);
        }
        eprintln!(
            "{} instances of {} prototype levels in {} files, {} ({:.1} bytes an instance)",
            report.instances,
            report.prototypes,
            report.files.len(),
            human_bytes(report.bytes()),
            report.bytes() as f64 / report.instances.max(1) as f64
        );
        eprintln!(
            "{}: build {:.2} s, write {:.2} s, total {:.2} s, peak RSS {}",
            report.files[0].0.display(),
            build_time,
            write_time,
            start.elapsed().as_secs_f64(),
            peak_rss_bytes()
                .map(human_bytes)
                .unwrap_or_else(|| "n/a".into())
        );
    }
    Ok(())
}

/// Builds and writes; returns the report and the build and write times.
fn export(
    args: &ExportArgs,
    scene: &sylva::scene::LoadedScene,
    overrides: &sylva::scene::Overrides,
    format: Format,
) -> anyhow::Result<(sylva::export::ExportReport, f64, f64)> {
    let quiet = args.quiet;
    with_threads(args.threads, || -> anyhow::Result<_> {
        let t0 = Instant::now();
        let spinner = indicatif::ProgressBar::new_spinner();
        if quiet {
            spinner.set_draw_target(indicatif::ProgressDrawTarget::hidden());
        }
        spinner.set_message("building the scene (growing plants, simulating, choosing levels)");
        spinner.enable_steady_tick(std::time::Duration::from_millis(200));
        let (built, build) = sylva::scene::build_parts(scene, overrides, false)?;
        spinner.finish_and_clear();
        if !quiet {
            for w in &build.warnings {
                eprintln!("warning: {w}");
            }
        }
        let build_time = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let bar = progress_bar(built.instances.len() as u64, "export");
        if quiet {
            bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
        }
        let progress = |done: u64, total: u64| {
            bar.set_length(total);
            bar.set_position(done);
        };
        let report =
            sylva::export::export(scene, &built, overrides, format, &args.output, &progress)?;
        bar.finish_and_clear();
        Ok((report, build_time, t1.elapsed().as_secs_f64()))
    })?
}

/// Creates the output folder when missing (its parent must exist) and
/// checks that files can be written in it. Returns whether it was created.
fn prepare_dir(dir: &std::path::Path) -> anyhow::Result<bool> {
    let created = if dir.is_dir() {
        false
    } else {
        anyhow::ensure!(
            !dir.exists(),
            "-o {}: exists and is not a folder",
            dir.display()
        );
        std::fs::create_dir(dir)
            .with_context(|| format!("-o {}: cannot create the folder", dir.display()))?;
        sylva::output::temp::created_dir(dir.to_path_buf());
        true
    };
    if let Err(e) = sylva::output::check_writable(&dir.join("probe")) {
        if created {
            let _ = std::fs::remove_dir(dir);
        }
        anyhow::bail!("-o {}: cannot write in the folder: {e}", dir.display());
    }
    Ok(created)
}
