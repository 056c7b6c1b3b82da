//! `sylva farm slurm FILE --tiles N [--frames a..b] -o DIR`: writes a Slurm
//! job array (one task per tile and frame) and a dependent merge job, and
//! submits them with `sbatch`.

use anyhow::Context;
use std::path::{Path, PathBuf};
use std::process::Command;
use sylva::farm::slurm::{self, SlurmJob};

/// Split a render over a cluster's scheduler.
#[derive(clap::Args, Debug)]
pub struct FarmArgs {
    #[command(subcommand)]
    pub scheduler: Scheduler,
}

#[derive(clap::Subcommand, Debug)]
pub enum Scheduler {
    /// Slurm: a job array of `sylva render --tile I/N [--frame K]` and a
    /// merge job that runs once the whole array has succeeded. The scene,
    /// the output folder and this `sylva` binary must be on a file system
    /// every node sees.
    Slurm(SlurmArgs),
}

#[derive(clap::Args, Debug)]
pub struct SlurmArgs {
    /// The scene or ecosystem file (TOML).
    pub file: PathBuf,
    /// Tiles per frame (one array task each).
    #[arg(long)]
    pub tiles: u32,
    /// Frames a..b (a included, b not) of the file's `[camera.path]`;
    /// without it, the still.
    #[arg(long, value_name = "A..B")]
    pub frames: Option<String>,
    /// The Slurm partition (default: the cluster's).
    #[arg(long)]
    pub partition: Option<String>,
    /// Wall-clock limit per render task (`MM`, `HH:MM:SS`, `D-HH`).
    #[arg(long)]
    pub time: Option<String>,
    /// CPUs per render task; each renders with that many threads.
    #[arg(long, default_value_t = 1)]
    pub cpus_per_task: u32,
    /// The output folder: scripts, parts/, logs/ and the merged images.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Image width (overrides the file).
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height (overrides the file).
    #[arg(long)]
    pub height: Option<u32>,
    /// Samples per pixel (overrides the file).
    #[arg(long)]
    pub spp: Option<u32>,
    /// Sampling seed (overrides the file).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Level of detail, as for `sylva render`.
    #[arg(long, value_parser = ["on", "off"])]
    pub lod: Option<String>,
    /// Write the scripts only; do not submit them.
    #[arg(long)]
    pub dry_run: bool,
    /// After submitting, wait until the merge job has finished (its exit
    /// status becomes this command's).
    #[arg(long, conflicts_with = "dry_run")]
    pub wait: bool,
}

pub fn run(args: FarmArgs) -> anyhow::Result<()> {
    match args.scheduler {
        Scheduler::Slurm(a) => slurm_run(a),
    }
}

fn absolute(p: &Path) -> anyhow::Result<PathBuf> {
    std::path::absolute(p)
        .with_context(|| format!("{}: cannot make the path absolute", p.display()))
}

fn slurm_run(args: SlurmArgs) -> anyhow::Result<()> {
    let job = plan(&args)?;
    let dir = &job.dir;
    for sub in ["parts", "logs"] {
        std::fs::create_dir_all(dir.join(sub))
            .with_context(|| format!("cannot create {}", dir.join(sub).display()))?;
    }
    let (render, merge) = (dir.join("render.sbatch"), dir.join("merge.sbatch"));
    sylva::output::write_together(|| -> std::io::Result<()> {
        sylva::output::write_atomic(&render, slurm::render_script(&job).as_bytes())?;
        sylva::output::write_atomic(&merge, slurm::merge_script(&job).as_bytes())
    })
    .with_context(|| format!("cannot write the scripts in {}", dir.display()))?;
    eprintln!(
        "wrote {} ({} array tasks) and {}",
        render.display(),
        job.tasks(),
        merge.display()
    );
    if args.dry_run {
        eprintln!(
            "--dry-run: submit with `sbatch {}`, then `sbatch --dependency=afterok:ID {}`",
            render.display(),
            merge.display()
        );
        return Ok(());
    }
    let array = sbatch(&[render.as_os_str()])?;
    let dependency = format!("--dependency=afterok:{array}");
    let mut merge_args = vec![
        std::ffi::OsStr::new(&dependency),
        std::ffi::OsStr::new("--kill-on-invalid-dep=yes"),
    ];
    if args.wait {
        merge_args.push(std::ffi::OsStr::new("--wait"));
    }
    merge_args.push(merge.as_os_str());
    eprintln!("submitted the render array as job {array}");
    let merged = sbatch(&merge_args)?;
    let frames = job.frames;
    let result = match frames {
        Some((a, b)) => format!(
            "{} .. {}",
            job.merged(Some(a)).display(),
            job.merged(Some(b - 1)).display()
        ),
        None => job.merged(None).display().to_string(),
    };
    if args.wait {
        eprintln!("merge job {merged} finished: {result}");
    } else {
        eprintln!(
            "submitted the merge as job {merged} (after {array}); results: {result}; logs in {}",
            dir.join("logs").display()
        );
    }
    Ok(())
}

/// The job the flags describe, checked against the scene before anything
/// is written.
fn plan(args: &SlurmArgs) -> anyhow::Result<SlurmJob> {
    let scene = sylva::scene::load(&args.file)?;
    let r = scene.render()?.get_ref();
    let (w, h) = (
        args.width.unwrap_or(r.width),
        args.height.unwrap_or(r.height),
    );
    sylva::scene::Overrides {
        spp: args.spp,
        seed: args.seed,
        width: args.width,
        height: args.height,
        ..Default::default()
    }
    .validate()
    .map_err(anyhow::Error::msg)?;
    sylva::render::region::split(w, h, args.tiles).context("--tiles")?;
    anyhow::ensure!(
        (1..=super::MAX_THREADS as u32).contains(&args.cpus_per_task),
        "--cpus-per-task must be in 1..={}",
        super::MAX_THREADS
    );
    let frames = match &args.frames {
        Some(text) => {
            let range = sylva::render::region::SampleRange::parse(text).map_err(|_| {
                anyhow::anyhow!("--frames {text}: expected a..b with a < b (e.g. 0..48)")
            })?;
            let count = sylva::scene::camera_path::frame_count(&scene).ok_or_else(|| {
                anyhow::anyhow!(
                    "--frames: {} has no [camera.path] to animate",
                    args.file.display()
                )
            })?;
            anyhow::ensure!(
                range.end <= count,
                "--frames {text}: the [camera.path] of {} has frames 0..{count}",
                args.file.display()
            );
            Some((range.start, range.end))
        }
        None => None,
    };
    let mut render_args = Vec::new();
    let mut pass = |flag: &str, v: Option<String>| {
        if let Some(v) = v {
            render_args.push(flag.to_string());
            render_args.push(v);
        }
    };
    pass("--width", args.width.map(|v| v.to_string()));
    pass("--height", args.height.map(|v| v.to_string()));
    pass("--spp", args.spp.map(|v| v.to_string()));
    pass("--seed", args.seed.map(|v| v.to_string()));
    pass("--lod", args.lod.clone());
    let sylva = std::env::current_exe().context("cannot find the sylva binary's path")?;
    let stem = args
        .file
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    Ok(SlurmJob {
        sylva,
        scene: absolute(&args.file)?,
        dir: absolute(&args.output)?,
        tiles: args.tiles,
        frames,
        partition: args.partition.clone(),
        time: args.time.clone(),
        cpus_per_task: args.cpus_per_task,
        render_args,
        name: format!("sylva-{stem}"),
    })
}

/// Runs `sbatch --parsable ARGS` and returns the job id.
fn sbatch(args: &[&std::ffi::OsStr]) -> anyhow::Result<u64> {
    let out = Command::new("sbatch")
        .arg("--parsable")
        .args(args)
        .output()
        .map_err(|e| match e.kind() {
            std::io::ErrorKind::NotFound => anyhow::anyhow!(
                "sbatch not found: Slurm is not installed here (--dry-run writes the scripts only)"
            ),
            _ => anyhow::anyhow!("cannot run sbatch: {e}"),
        })?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        anyhow::bail!(
            "sbatch failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    slurm::parse_job_id(&stdout)
        .ok_or_else(|| anyhow::anyhow!("sbatch printed no job id: {}", stdout.trim()))
}
