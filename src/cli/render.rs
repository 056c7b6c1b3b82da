//! `sylva render`: a scene file to a PNG (and optionally a linear EXR), or
//! one part of it (a region, a tile, a sample range) to a partial EXR; one
//! frame or several of a camera path.

use super::{human_bytes, peak_rss_bytes, progress_bar, with_threads};
use anyhow::Context;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use sylva::output::checkpoint::{self, CheckpointWriter};
use sylva::output::partial::{Part, PartHeader, Pixels};
use sylva::render::region::{self, Region, SampleRange};
use sylva::render::{Block, Film, FilmSettings, PartFilm, PartSpec};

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
    /// Render only this rectangle of the image, `x0,y0,x1,y1` (pixels,
    /// half-open, origin top-left), to a partial EXR for `sylva merge`.
    #[arg(long, value_name = "X0,Y0,X1,Y1", conflicts_with = "tile")]
    pub region: Option<String>,
    /// Render tile I of the image split into N near-square rectangles
    /// (I from 0 to N-1, as Slurm numbers array tasks), to a partial EXR.
    #[arg(long, value_name = "I/N")]
    pub tile: Option<String>,
    /// Render only samples a..b (a included, b not) of each pixel's spp, to
    /// a partial EXR holding exact sums; ranges merge into the full count.
    #[arg(long, value_name = "A..B")]
    pub spp_range: Option<String>,
    /// Render frame K (0-based) of the file's `[camera.path]`.
    #[arg(long, value_name = "K", conflicts_with = "frames")]
    pub frame: Option<u32>,
    /// Render frames a..b (a included, b not) of `[camera.path]`, building
    /// the scene once. `#` in the output names is replaced by the frame
    /// number, zero-padded to the run of `#` (`f####.png`); without one,
    /// `_NNNN` is added before the extension.
    #[arg(long, value_name = "A..B")]
    pub frames: Option<String>,
    /// Seconds between checkpoints of finished blocks (0: after every
    /// block). An interrupted render leaves `OUTPUT.checkpoint/`; the same
    /// command run again renders only the rest and writes the same bytes.
    #[arg(long, default_value_t = 30.0, value_name = "SECONDS")]
    pub checkpoint_every: f64,
    /// Print nothing but errors.
    #[arg(short, long)]
    pub quiet: bool,
}

/// What one invocation renders: the part of each frame and where it goes.
struct Job {
    settings: FilmSettings,
    spec: PartSpec,
    /// Whether the output is a partial EXR (a region or a sample range).
    partial: bool,
    /// Each frame and its outputs (the image, and the `--exr` if any).
    frames: Vec<(u32, PathBuf, Option<PathBuf>)>,
    header: PartHeader,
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
        rebraid: args.rebraid,
        rebraid_gain: args.rebraid_gain,
    };
    overrides.validate().map_err(anyhow::Error::msg)?;
    super::check_threads(args.threads)?;
    anyhow::ensure!(
        args.checkpoint_every >= 0.0 && args.checkpoint_every.is_finite(),
        "--checkpoint-every must be a number of seconds >= 0"
    );
    let scene = sylva::scene::load(&args.file)?;
    let job = plan(&args, &scene)?;
    let mut outputs: Vec<&Path> = Vec::new();
    for (_, out, exr) in &job.frames {
        outputs.push(out);
        outputs.extend(exr.as_deref());
    }
    let mut inputs = scene.input_files();
    inputs.push(args.file.clone());
    super::check_outputs(&outputs, &inputs)?;
    let r = scene.render()?.get_ref();
    let (integrator, max_depth) = (r.integrator, r.max_depth);
    let quiet = args.quiet;
    let interval = Duration::from_secs_f64(args.checkpoint_every);
    with_threads(args.threads, || -> anyhow::Result<()> {
        let t0 = Instant::now();
        let spinner = indicatif::ProgressBar::new_spinner();
        if quiet {
            spinner.set_draw_target(indicatif::ProgressDrawTarget::hidden());
        }
        spinner.set_message("building the scene (growing plants, simulating, building BVHs)");
        spinner.enable_steady_tick(std::time::Duration::from_millis(200));
        let mut prepared = sylva::scene::prepare(&scene, &overrides)?;
        let mut shared = Some(std::mem::take(&mut prepared.instances));
        spinner.finish_and_clear();
        let many = job.frames.len() > 1;
        for (frame, out, exr) in &job.frames {
            let t1 = Instant::now();
            // The last frame takes the instances, the others a copy.
            let instances = if job.frames.last().is_some_and(|l| l.0 == *frame) {
                shared.take().unwrap_or_default()
            } else {
                shared.clone().unwrap_or_default()
            };
            let pose = sylva::scene::camera_path::pose_at(scene.camera()?.get_ref(), *frame);
            let (world, report) = sylva::scene::assemble(&scene, &prepared, instances, &pose)?;
            if !quiet && *frame == job.frames[0].0 {
                for w in &report.warnings {
                    eprintln!("warning: {w}");
                }
                print_world_summary(&world, &report, false);
            }
            let t2 = Instant::now();
            let mut header = job.header.clone();
            header.frame = *frame;
            let part = render_resumable(
                &world,
                &job,
                &header,
                out,
                (integrator, max_depth),
                interval,
                quiet,
            )?;
            let render_time = t2.elapsed();
            // The first frame's build includes growing and placing the plants.
            let first = *frame == job.frames[0].0;
            let build_time = t2.duration_since(if first { t0 } else { t1 });
            let rays = part.rays;
            write_outputs(&job, &header, part, out, exr.as_deref())?;
            checkpoint::remove(&checkpoint::folder_for(out))
                .with_context(|| format!("cannot remove the checkpoint of {}", out.display()))?;
            if !quiet {
                let secs = render_time.as_secs_f64();
                let samples = job.spec.region.pixels() as f64 * job.spec.samples.len() as f64;
                let what = if many {
                    format!("frame {frame}: ")
                } else {
                    String::new()
                };
                eprintln!(
                    "{what}{}x{} at {} spp, {:?} integrator: build {:.2} s, render {:.2} s, total {:.2} s",
                    job.spec.region.width(),
                    job.spec.region.height(),
                    job.spec.samples.len(),
                    integrator,
                    build_time.as_secs_f64(),
                    secs,
                    start.elapsed().as_secs_f64()
                );
                let m = world.accel.memory();
                eprintln!(
                    "rays traced {} ({:.2} Mrays/s), samples/s {:.3} M; instances {}, unique triangles {}, accel memory {}, peak RSS {}",
                    rays,
                    rays as f64 / secs / 1e6,
                    samples / secs / 1e6,
                    m.instances,
                    m.unique_triangles,
                    human_bytes(m.total_bytes() as u64),
                    peak_rss_bytes()
                        .map(human_bytes)
                        .unwrap_or_else(|| "n/a".into())
                );
                match exr {
                    Some(exr) => eprintln!("wrote {} and {}", out.display(), exr.display()),
                    None => eprintln!("wrote {}", out.display()),
                }
            }
        }
        Ok(())
    })?
}

/// Reads the flags into the part to render and the frames to write.
fn plan(args: &RenderArgs, scene: &sylva::scene::LoadedScene) -> anyhow::Result<Job> {
    let r = scene.render()?.get_ref();
    let settings = FilmSettings {
        width: args.width.unwrap_or(r.width),
        height: args.height.unwrap_or(r.height),
        spp: args.spp.unwrap_or(r.spp).max(1),
        seed: args.seed.unwrap_or(r.seed),
        ..r.film_settings()
    };
    let (w, h, spp) = (settings.width, settings.height, settings.spp);
    let region = match (&args.region, &args.tile) {
        (Some(text), _) => {
            let region = Region::parse(text).context("--region")?;
            region.check_inside(w, h).context("--region")?;
            region
        }
        (None, Some(text)) => {
            let (i, n) = region::parse_tile(text).context("--tile")?;
            region::tile(w, h, i, n).context("--tile")?
        }
        (None, None) => Region::full(w, h),
    };
    let samples = match &args.spp_range {
        Some(text) => {
            let range = SampleRange::parse(text).context("--spp-range")?;
            range.check_inside(spp).context("--spp-range")?;
            range
        }
        None => SampleRange::all(spp),
    };
    let partial = args.region.is_some() || args.tile.is_some() || args.spp_range.is_some();
    let format = image_format(&args.output)?;
    if partial {
        anyhow::ensure!(
            matches!(format, ImageFormat::Exr),
            "--region, --tile and --spp-range write a partial EXR for `sylva merge`: -o {} must end in .exr",
            args.output.display()
        );
        anyhow::ensure!(
            args.exr.is_none(),
            "--exr: a partial render writes one EXR, its -o"
        );
    }
    if let Some(exr) = &args.exr {
        anyhow::ensure!(
            matches!(image_format(exr), Ok(ImageFormat::Exr)),
            "--exr {}: the file name must end in .exr",
            exr.display()
        );
    }
    let frames = frame_list(args, scene)?;
    let many = frames.len() > 1;
    let frames = frames
        .into_iter()
        .map(|f| {
            let name = |p: &Path| frame_path(p, f, many);
            (f, name(&args.output), args.exr.as_deref().map(name))
        })
        .collect();
    let options = format!(
        "lod={},tlas={}",
        args.lod.as_deref().unwrap_or("file"),
        args.tlas.as_deref().unwrap_or("balanced")
    );
    let header = PartHeader {
        scene: sylva::output::partial::fnv1a64(scene.text.as_bytes()),
        options,
        seed: settings.seed,
        frame: 0,
        width: w,
        height: h,
        spp,
        samples: [samples.start, samples.end],
        region: [region.x0, region.y0, region.x1, region.y1],
        exposure: r.exposure,
    };
    Ok(Job {
        settings,
        spec: PartSpec { region, samples },
        partial,
        frames,
        header,
    })
}

/// The frames `--frame` or `--frames` name, checked against the path.
fn frame_list(args: &RenderArgs, scene: &sylva::scene::LoadedScene) -> anyhow::Result<Vec<u32>> {
    let asked = match (args.frame, &args.frames) {
        (Some(k), _) => Some((k, k + 1, format!("--frame {k}"))),
        (None, Some(text)) => {
            let range = SampleRange::parse(text).map_err(|_| {
                anyhow::anyhow!("--frames {text}: expected a..b with a < b (e.g. 0..48)")
            })?;
            Some((range.start, range.end, format!("--frames {text}")))
        }
        (None, None) => None,
    };
    let Some((a, b, flag)) = asked else {
        return Ok(vec![0]);
    };
    let count = sylva::scene::camera_path::frame_count(scene).ok_or_else(|| {
        anyhow::anyhow!(
            "{flag}: {} has no [camera.path] to animate",
            args.file.display()
        )
    })?;
    anyhow::ensure!(
        b <= count,
        "{flag}: the [camera.path] of {} has frames 0..{count}",
        args.file.display()
    );
    Ok((a..b).collect())
}

/// `path` for `frame`: a run of `#` replaced by the zero-padded number, or
/// (for several frames) `_NNNN` added before the extension.
pub fn frame_path(path: &Path, frame: u32, many: bool) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    if let Some(at) = name.find('#') {
        let run = name[at..].chars().take_while(|&c| c == '#').count();
        let named = format!("{}{frame:0run$}{}", &name[..at], &name[at + run..]);
        return path.with_file_name(named);
    }
    if !many {
        return path.to_path_buf();
    }
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let named = match path.extension() {
        Some(ext) => format!("{stem}_{frame:04}.{}", ext.to_string_lossy()),
        None => format!("{stem}_{frame:04}"),
    };
    path.with_file_name(named)
}

/// Renders the job's part of one frame, resuming from and writing to the
/// checkpoint beside `out`.
fn render_resumable(
    world: &sylva::render::World,
    job: &Job,
    header: &PartHeader,
    out: &Path,
    (integrator, max_depth): (sylva::render::IntegratorKind, u32),
    interval: Duration,
    quiet: bool,
) -> anyhow::Result<PartFilm> {
    let folder = checkpoint::folder_for(out);
    let key = format!("{header:?} {integrator:?} {max_depth}");
    let (saved, skipped) = checkpoint::load(&folder, &key);
    let done: Vec<Block> = saved
        .into_iter()
        .map(|([x0, y0, x1, y1], pixels)| Block {
            region: Region { x0, y0, x1, y1 },
            pixels,
            rays: 0,
        })
        .collect();
    if !quiet && (!done.is_empty() || skipped > 0) {
        let total = job.spec.region.blocks(sylva::render::film::TILE).len();
        eprintln!(
            "resuming from {}: {} of {total} blocks done{}",
            folder.display(),
            done.len().min(total),
            if skipped > 0 {
                format!(" ({skipped} chunks of another render ignored)")
            } else {
                String::new()
            }
        );
    }
    let writer = CheckpointWriter::new(folder.clone(), key, interval)
        .with_context(|| format!("cannot create the checkpoint {}", folder.display()))?;
    let bar = progress_bar(0, "render");
    if quiet {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let progress = |done: u64, total: u64| {
        bar.set_length(total);
        bar.set_position(done);
    };
    let on_block = |b: &Block| {
        let [x0, y0, x1, y1] = [b.region.x0, b.region.y0, b.region.x1, b.region.y1];
        writer.add(([x0, y0, x1, y1], b.pixels.clone()));
    };
    let part = sylva::render::render_part_world(
        world,
        integrator,
        max_depth,
        &job.settings,
        &job.spec,
        done,
        &on_block,
        &progress,
    );
    bar.finish_and_clear();
    writer
        .flush()
        .with_context(|| format!("cannot write the checkpoint {}", folder.display()))?;
    Ok(part)
}

/// Writes a frame's outputs as one set: a partial EXR, or the image and
/// its EXR.
fn write_outputs(
    job: &Job,
    header: &PartHeader,
    part: PartFilm,
    out: &Path,
    exr: Option<&Path>,
) -> anyhow::Result<()> {
    if job.partial {
        let part = Part {
            header: header.clone(),
            pixels: part.pixels,
        };
        sylva::output::partial::write_part(out, &part)?;
        return Ok(());
    }
    let Pixels::Finished(f) = part.pixels else {
        anyhow::bail!("a whole render holds finished pixels");
    };
    let film = Film {
        width: job.settings.width,
        height: job.settings.height,
        color: f.color,
        albedo: f.albedo,
        normal: f.normal,
        depth: f.depth,
        rays: part.rays,
    };
    write_image(&film, header.exposure, out, exr)
}

/// Writes a whole image as one set: `out` (PNG or EXR by extension) and
/// the optional `exr`, both replaced or neither (also `sylva merge`'s).
pub fn write_image(
    film: &Film,
    exposure: f32,
    out: &Path,
    exr: Option<&Path>,
) -> anyhow::Result<()> {
    let layers = sylva::output::exr::ExrLayers {
        width: film.width as usize,
        height: film.height as usize,
        color: &film.color,
        albedo: Some(&film.albedo),
        normal: Some(&film.normal),
        depth: Some(&film.depth),
    };
    sylva::output::write_together(|| -> anyhow::Result<()> {
        match image_format(out)? {
            ImageFormat::Png => {
                sylva::output::png::write_png(out, film.width, film.height, &film.color, exposure)?
            }
            ImageFormat::Exr => sylva::output::exr::write_exr(out, &layers)?,
        }
        if let Some(exr) = exr {
            sylva::output::exr::write_exr(exr, &layers)?;
        }
        Ok(())
    })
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
    if !lod.group_placements_per_level.is_empty() {
        say(format!(
            "group placements per LOD level: {:?}",
            lod.group_placements_per_level
        ));
    }
    if m.groups.groups > 0 {
        let g = &m.groups;
        let levels: Vec<String> = g
            .per_level
            .iter()
            .enumerate()
            .filter(|&(k, &n)| k == 0 || n > 0)
            .map(|(k, n)| format!("level {k}: {n}"))
            .collect();
        say(format!(
            "groups {} (per level of detail in use): instances per level {}; leaf placements {}, effective triangles {} at the chosen levels",
            g.groups,
            levels.join(", "),
            g.leaf_instances,
            m.effective_triangles
        ));
        say(format!(
            "group members: {} stored ({} at the leaf level), {} with their TLAS; {:.1} B per leaf-level member (record + TLAS share)",
            g.members,
            g.leaf_members,
            human_bytes(g.bytes as u64),
            g.bytes_per_leaf_member()
        ));
    }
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
    let maps = &report.normal_maps;
    if maps.baked > 0 {
        say(format!(
            "baked normal maps: {} coarse levels, {} ({} in use, {})",
            maps.baked,
            human_bytes(maps.baked_bytes as u64),
            maps.in_use,
            human_bytes(maps.in_use_bytes as u64)
        ));
    }
    if report.texture_files > 0 || report.texture_bytes > 0 {
        say(format!(
            "textures: {} files, {} with mip levels and tangents; {} BLAS alpha-tested",
            report.texture_files,
            human_bytes(report.texture_bytes as u64),
            (0..world.shading.len())
                .filter(|&b| world.accel.is_cutout(b))
                .count()
        ));
    }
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
