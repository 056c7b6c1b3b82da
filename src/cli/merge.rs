//! `sylva merge PARTS... -o out.exr [--png out.png]`: partial EXRs (tiles,
//! regions, sample ranges) into the whole image.

use super::{human_bytes, peak_rss_bytes, progress_bar};
use anyhow::Context;
use std::path::PathBuf;
use std::time::Instant;
use sylva::render::merge::NamedPart;

/// Merge partial EXRs into the image a single render would write.
#[derive(clap::Args, Debug)]
pub struct MergeArgs {
    /// The partial EXRs written by `sylva render --tile`, `--region` or
    /// `--spp-range`: one scene, seed, frame, size and sample count, every
    /// sample of every pixel exactly once.
    #[arg(required = true)]
    pub parts: Vec<PathBuf>,
    /// The merged linear EXR (with albedo, normal and depth layers), the
    /// same bytes as `sylva render --exr` of the whole image.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Also write the tone-mapped PNG (the scene's exposure).
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// Print nothing but errors.
    #[arg(short, long)]
    pub quiet: bool,
}

pub fn run(args: MergeArgs) -> anyhow::Result<()> {
    let start = Instant::now();
    anyhow::ensure!(
        matches!(
            super::render::image_format(&args.output)?,
            super::render::ImageFormat::Exr
        ),
        "-o {}: the merged image is an EXR (add --png for a PNG)",
        args.output.display()
    );
    if let Some(png) = &args.png {
        anyhow::ensure!(
            matches!(
                super::render::image_format(png),
                Ok(super::render::ImageFormat::Png)
            ),
            "--png {}: the file name must end in .png",
            png.display()
        );
    }
    let outputs: Vec<&std::path::Path> = std::iter::once(args.output.as_path())
        .chain(args.png.as_deref())
        .collect();
    super::check_outputs(&outputs, &args.parts)?;
    let bar = progress_bar(args.parts.len() as u64, "read");
    if args.quiet {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let mut parts = Vec::with_capacity(args.parts.len());
    for path in &args.parts {
        let part = sylva::output::partial::read_part(path)?;
        parts.push(NamedPart {
            path: path.clone(),
            part,
        });
        bar.inc(1);
    }
    bar.finish_and_clear();
    let read_time = start.elapsed();
    let t1 = Instant::now();
    let (film, exposure) = sylva::render::merge::merge(parts)?;
    let merge_time = t1.elapsed();
    let t2 = Instant::now();
    // The EXR (and PNG) as `render` writes them; the PNG is the image.
    match &args.png {
        Some(png) => super::render::write_image(&film, exposure, png, Some(&args.output)),
        None => super::render::write_image(&film, exposure, &args.output, None),
    }
    .with_context(|| format!("cannot write {}", args.output.display()))?;
    if !args.quiet {
        eprintln!(
            "merged {} parts into {}x{}: read {:.2} s, merge {:.2} s, write {:.2} s, total {:.2} s, peak RSS {}",
            args.parts.len(),
            film.width,
            film.height,
            read_time.as_secs_f64(),
            merge_time.as_secs_f64(),
            t2.elapsed().as_secs_f64(),
            start.elapsed().as_secs_f64(),
            peak_rss_bytes()
                .map(human_bytes)
                .unwrap_or_else(|| "n/a".into())
        );
        match &args.png {
            Some(png) => eprintln!("wrote {} and {}", args.output.display(), png.display()),
            None => eprintln!("wrote {}", args.output.display()),
        }
    }
    Ok(())
}
