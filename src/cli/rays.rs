//! `sylva rays FILE --kind K --count N [--order O] -o rays.f32 [--hits
//! hits.f32]`: the rays the renderer traces, as a ray file for another
//! tracer, with Sylva's answer key (formats in `sylva::bench::replay`,
//! recording in `sylva::render::record`).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use sylva::bench::rays::{self, RayOrder};
use sylva::bench::replay::{self, Mode};
use sylva::render::FilmSettings;
use sylva::render::record::{self, RayKind};

use super::{bench::parse_count, human_bytes, peak_rss_bytes, progress_bar, with_threads};

/// Arguments of `sylva rays`.
#[derive(Args, Debug)]
pub struct RaysArgs {
    /// The scene or ecosystem file (TOML).
    pub file: PathBuf,
    /// Which rays: `camera` (primary rays through the film's filter and
    /// lens), `shadow` (the path tracer's next-event rays toward lights),
    /// `diffuse` (its bounce rays after the camera ray) or `path` (every
    /// ray it traces, in its order).
    #[arg(long, value_parser = ["camera", "shadow", "diffuse", "path"])]
    pub kind: String,
    /// How many rays (1..=2^28; `1e6` notation works). The render runs
    /// pass by pass (one sample of every pixel a pass) until it has them.
    #[arg(long, value_parser = parse_count)]
    pub count: u64,
    /// Order of the rays in the file: `scanline` (as recorded: pass by
    /// pass, pixels row by row), `random` (a seeded shuffle of those) or
    /// `morton` (pixels along a Z-order curve, a pixel's rays together).
    #[arg(long, default_value = "scanline", value_parser = ["scanline", "random", "morton"])]
    pub order: String,
    /// The ray file: six little-endian f32 a ray (origin xyz, direction
    /// xyz), in the scene file's coordinates, as `sylva trace` reads.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Also write the answer key: one little-endian f32 a ray, the closest
    /// hit's t (+inf for a miss), as `sylva trace --hits` writes it.
    #[arg(long)]
    pub hits: Option<PathBuf>,
    /// Samples per pixel the passes are stratified over (overrides the
    /// file's `[render] spp`; past it, passes start the strata again).
    #[arg(long)]
    pub spp: Option<u32>,
    /// Sampling seed (overrides `[render] seed`); also seeds `--order
    /// random`.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Film width (overrides the file).
    #[arg(long)]
    pub width: Option<u32>,
    /// Film height (overrides the file).
    #[arg(long)]
    pub height: Option<u32>,
    /// Level of detail, as for `render` and `trace`.
    #[arg(long, value_parser = ["on", "off"])]
    pub lod: Option<String>,
    /// Worker threads, 1..=1024 (default: all cores). The rays do not
    /// depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
}

pub fn run(args: RaysArgs) -> Result<()> {
    let start = Instant::now();
    let kind = RayKind::by_name(&args.kind).expect("clap checks --kind");
    let order = RayOrder::by_name(&args.order).expect("clap checks --order");
    rays::check_count(args.count)?;
    let overrides = sylva::scene::Overrides {
        spp: args.spp,
        seed: args.seed,
        width: args.width,
        height: args.height,
        lod: args.lod.as_deref().map(|v| v == "on"),
        ..Default::default()
    };
    overrides.validate().map_err(anyhow::Error::msg)?;
    super::check_threads(args.threads)?;
    let scene = sylva::scene::load(&args.file)?;
    let outputs: Vec<&std::path::Path> = std::iter::once(&args.output)
        .chain(&args.hits)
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
        ..r.film_settings()
    };
    let max_depth = r.max_depth;
    let count = args.count as usize;
    let want_hits = args.hits.is_some();
    let made = with_threads(args.threads, || -> Result<_> {
        let t0 = Instant::now();
        let (world, report) = sylva::scene::build(&scene, &overrides)?;
        for w in &report.warnings {
            eprintln!("warning: {w}");
        }
        let build = t0.elapsed();
        let bar = progress_bar(count as u64, "rays");
        let t1 = Instant::now();
        let set = record::record(&world, &settings, max_depth, kind, count, &|n| {
            bar.set_position(n as u64)
        });
        bar.finish_and_clear();
        let recorded = t1.elapsed();
        let perm = rays::order(&set.pixels, settings.width, order, settings.seed);
        let ordered: Vec<[f32; 6]> = perm.iter().map(|&i| set.rays[i as usize]).collect();
        let hits = want_hits
            .then(|| replay::trace_rays(&world.accel, world.origin, &ordered, Mode::Closest));
        Ok((ordered, set.passes, hits, build, recorded))
    })??;
    let (ordered, passes, hits, build, recorded) = made;
    anyhow::ensure!(
        !ordered.is_empty(),
        "{}: the scene yields no {} rays (no lights for shadow rays, or nothing to bounce off)",
        args.file.display(),
        args.kind
    );
    if ordered.len() < count {
        eprintln!(
            "warning: {} {} rays in {passes} passes, fewer than the {count} asked",
            ordered.len(),
            args.kind
        );
    }
    sylva::output::write_together(|| -> Result<()> {
        replay::write_rays(&args.output, &ordered)?;
        if let (Some(path), Some(h)) = (&args.hits, &hits) {
            replay::write_hits(path, &h.t)?;
        }
        Ok(())
    })?;
    let secs = recorded.as_secs_f64();
    eprintln!(
        "{} {} rays ({} order) from {}x{} over {passes} passes: build {:.2} s, recording {:.2} s ({:.2} Mrays/s)",
        ordered.len(),
        args.kind,
        args.order,
        settings.width,
        settings.height,
        build.as_secs_f64(),
        secs,
        ordered.len() as f64 / secs.max(1e-9) / 1e6
    );
    if let Some(h) = &hits {
        eprintln!(
            "answer key: {} hits ({:.4} of all), traced in {:.2} s",
            h.hits,
            h.hits as f64 / ordered.len() as f64,
            h.trace_time.as_secs_f64()
        );
    }
    eprintln!(
        "total {:.2} s, peak RSS {}",
        start.elapsed().as_secs_f64(),
        peak_rss_bytes()
            .map(human_bytes)
            .unwrap_or_else(|| "n/a".into())
    );
    match &args.hits {
        Some(h) => eprintln!("wrote {} and {}", args.output.display(), h.display()),
        None => eprintln!("wrote {}", args.output.display()),
    }
    Ok(())
}
