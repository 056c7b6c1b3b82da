//! `sylva render`: a scene file to a PNG (and optionally a linear EXR).

use super::{human_bytes, peak_rss_bytes, progress_bar, with_threads};
use anyhow::Context;
use std::path::PathBuf;
use std::time::Instant;
use sylva::render::{FilmSettings, filter::Filter};

/// Render an ecosystem or scene file to an image.
#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    /// The scene or ecosystem file (TOML).
    pub file: PathBuf,
    /// Output image, by extension: `.png` (tone-mapped sRGB) or `.exr`
    /// (linear, with albedo, normal and depth layers).
    #[arg(short, long, default_value = "out.png")]
    pub output: PathBuf,
    /// Also write a linear EXR (`.exr`) with albedo, normal and depth layers.
    #[arg(long)]
    pub exr: Option<PathBuf>,
    /// Samples per pixel (overrides the file).
    #[arg(long)]
    pub spp: Option<u32>,
    /// Worker threads, 1..=1024 (default: all cores). The image does not
    /// depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Sampling seed (overrides `[render] seed`; an ecosystem's
    /// `[simulation] seed` is unchanged).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Image width (overrides the file).
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height (overrides the file).
    #[arg(long)]
    pub height: Option<u32>,
    /// Level of detail: `on` picks each instance's level from its projected
    /// error (`[lod] pixel_error`), `off` renders everything at full detail.
    /// Default: on when the file has a `[lod]` table, else off.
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
    /// Print nothing but errors.
    #[arg(short, long)]
    pub quiet: bool,
}

pub fn run(args: RenderArgs) -> anyhow::Result<()> {
    let start = Instant::now();
    let overrides = sylva::scene::Overrides {
        spp: args.spp,
        seed: args.seed,
        width: args.width,
        height: args.height,
        lod: args.lod.as_deref().map(|v| v == "on"),
        tlas: args
            .tlas
            .as_deref()
            .and_then(sylva::accel::TlasQuality::from_name),
    };
    overrides.validate().map_err(anyhow::Error::msg)?;
    super::check_threads(args.threads)?;
    let format = image_format(&args.output)?;
    if let Some(exr) = &args.exr {
        anyhow::ensure!(
            matches!(image_format(exr), Ok(ImageFormat::Exr)),
            "--exr {}: the file name must end in .exr",
            exr.display()
        );
    }
    let scene = sylva::scene::load(&args.file)?;
    let outputs: Vec<&std::path::Path> = std::iter::once(&args.output)
        .chain(&args.exr)
        .map(|p| p.as_path())
        .collect();
    let mut inputs = scene.input_files();
    inputs.push(args.file.clone());
    super::check_outputs(&outputs, &inputs)?;
    let r = scene.render()?.get_ref();
    let settings = FilmSettings {
        width: args.width.unwrap_or(r.width),
        height: args.height.unwrap_or(r.height),
        spp: args.spp.unwrap_or(r.spp),
        seed: args.seed.unwrap_or(r.seed),
        filter: Filter::by_name(&r.filter).unwrap_or_default(),
    };
    let (integrator, max_depth, exposure) = (r.integrator, r.max_depth, r.exposure);
    let quiet = args.quiet;
    let (film, world_stats, build_time, render_time) =
        with_threads(args.threads, || -> anyhow::Result<_> {
            let t0 = Instant::now();
            let spinner = indicatif::ProgressBar::new_spinner();
            if quiet {
                spinner.set_draw_target(indicatif::ProgressDrawTarget::hidden());
            }
            spinner.set_message("building the scene (growing plants, simulating, building BVHs)");
            spinner.enable_steady_tick(std::time::Duration::from_millis(200));
            let (world, report) = sylva::scene::build(&scene, &overrides)?;
            spinner.finish_and_clear();
            let build_time = t0.elapsed();
            if !quiet {
                for w in &report.warnings {
                    eprintln!("warning: {w}");
                }
                print_world_summary(&world, &report, false);
            }
            let bar = progress_bar(0, "render");
            if quiet {
                bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
            }
            let progress = |done: u64, total: u64| {
                bar.set_length(total);
                bar.set_position(done);
            };
            let t1 = Instant::now();
            let film =
                sylva::render::render_world(&world, integrator, max_depth, &settings, &progress);
            bar.finish_and_clear();
            Ok((film, world.accel.memory(), build_time, t1.elapsed()))
        })??;
    let layers = sylva::output::exr::ExrLayers {
        width: film.width as usize,
        height: film.height as usize,
        color: &film.color,
        albedo: Some(&film.albedo),
        normal: Some(&film.normal),
        depth: Some(&film.depth),
    };
    // The image and its EXR as one set: both replaced, or neither.
    sylva::output::write_together(|| -> anyhow::Result<()> {
        match format {
            ImageFormat::Png => sylva::output::png::write_png(
                &args.output,
                film.width,
                film.height,
                &film.color,
                exposure,
            )?,
            ImageFormat::Exr => sylva::output::exr::write_exr(&args.output, &layers)?,
        }
        if let Some(exr) = &args.exr {
            sylva::output::exr::write_exr(exr, &layers)?;
        }
        Ok(())
    })?;
    if !quiet {
        let secs = render_time.as_secs_f64();
        eprintln!(
            "{}x{} at {} spp, {:?} integrator: build {:.2} s, render {:.2} s, total {:.2} s",
            film.width,
            film.height,
            settings.spp,
            integrator,
            build_time.as_secs_f64(),
            secs,
            start.elapsed().as_secs_f64()
        );
        eprintln!(
            "rays traced {} ({:.2} Mrays/s), samples/s {:.3} M; instances {}, unique triangles {}, accel memory {}, peak RSS {}",
            film.rays,
            film.rays as f64 / secs / 1e6,
            (film.width as f64 * film.height as f64 * settings.spp as f64) / secs / 1e6,
            world_stats.instances,
            world_stats.unique_triangles,
            human_bytes(world_stats.total_bytes() as u64),
            peak_rss_bytes()
                .map(human_bytes)
                .unwrap_or_else(|| "n/a".into())
        );
        match &args.exr {
            Some(exr) => eprintln!("wrote {} and {}", args.output.display(), exr.display()),
            None => eprintln!("wrote {}", args.output.display()),
        }
    }
    Ok(())
}

/// Counts and memory of a built world, as `sylva info` and `render` print them.
/// `render` prints them on stderr beside its progress, `info` on stdout
/// (they are its output).
pub fn print_world_summary(
    world: &sylva::render::World,
    report: &sylva::scene::BuildReport,
    stdout: bool,
) {
    let say = |line: String| {
        if stdout {
            println!("{line}");
        } else {
            eprintln!("{line}");
        }
    };
    let m = world.accel.memory();
    let lod = &report.lod;
    say(format!(
        "instances {}, BLAS {} ({} prototype levels in use), unique triangles {}, effective triangles {} ({} at full detail)",
        m.instances,
        world.shading.len(),
        lod.blas_built,
        m.unique_triangles,
        lod.effective_triangles,
        lod.effective_triangles_full
    ));
    say(format!(
        "instances per LOD level: {:?}",
        lod.instances_per_level
    ));
    let phases: Vec<String> = report
        .timings
        .iter()
        .map(|(p, t)| format!("{p} {t:.2} s"))
        .collect();
    say(format!("build: {}", phases.join(", ")));
    say(format!(
        "memory: instance records {}, TLAS {}, BLAS nodes {}, BLAS triangles {}, total {} ({:.1} B per instance for records + TLAS)",
        human_bytes(m.instance_bytes as u64),
        human_bytes(m.tlas_bytes as u64),
        human_bytes(m.blas_node_bytes as u64),
        human_bytes(m.blas_triangle_bytes as u64),
        human_bytes(m.total_bytes() as u64),
        (m.instance_bytes + m.tlas_bytes) as f64 / m.instances.max(1) as f64
    ));
}

/// Image formats an output path may name.
pub enum ImageFormat {
    Png,
    Exr,
}

/// The format an output's extension names (`.png` or `.exr`, any case).
pub fn image_format(path: &std::path::Path) -> anyhow::Result<ImageFormat> {
    // A device or pipe (`-o /dev/null`, `-o /dev/stdout`) takes a PNG.
    if std::fs::metadata(path).is_ok_and(|m| !m.is_file() && !m.is_dir()) {
        return Ok(ImageFormat::Png);
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    match ext.as_deref() {
        Some("png") => Ok(ImageFormat::Png),
        Some("exr") => Ok(ImageFormat::Exr),
        _ => anyhow::bail!(
            "output {}: the file name must end in .png or .exr",
            path.display()
        ),
    }
}

/// Fails early, before any rendering, when an output cannot be created.
pub fn check_writable(path: &std::path::Path) -> anyhow::Result<()> {
    sylva::output::check_writable(path)
        .with_context(|| format!("cannot write the output {}", path.display()))
}
