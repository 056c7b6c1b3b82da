//! `sylva texture`: draw one of the textures Sylva makes itself to a PNG.

use super::{check_outputs, human_bytes, peak_rss_bytes, progress_bar, with_threads};
use anyhow::Context;
use std::path::PathBuf;
use std::time::Instant;

/// Draw a texture (leaf, twig, needle and grass-blade atlases with alpha,
/// petals, bark and its normal map, tileable soil, grass, rock and snow)
/// to a PNG, deterministically from the seed.
///
/// Examples:
///   sylva texture leaf -o leaves.png --cells 2 --seed 3
///   sylva texture bark -o bark.png --normal bark_n.png --size 1024
///   sylva texture rock -o rock.png --color 0.3,0.28,0.25
///
/// The same texture is drawn at scene load by a `[[texture]]` table
/// (`procedural = "KIND"`, `size`, `seed`, `cells`, `color`), byte for
/// byte, so a scene need not ship the file.
#[derive(clap::Args, Debug)]
#[command(verbatim_doc_comment)]
pub struct TextureArgs {
    /// What to draw: leaf, twig, needles, grass-blades, petals (RGBA
    /// atlases), bark, bark-normal, soil, grass, rock, snow (RGB, tileable).
    pub kind: String,
    /// The PNG to write.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Texels per side, 16..=8192.
    #[arg(long, default_value_t = 512)]
    pub size: u64,
    /// Seed: the same seed draws the same bytes.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Atlases: shapes per side of the atlas (default: leaf, petals and
    /// grass-blades 2; twig and needles 1).
    #[arg(long)]
    pub cells: Option<u32>,
    /// Base colour as linear r,g,b in [0, 1] (default per kind).
    #[arg(long, value_delimiter = ',', num_args = 3)]
    pub color: Option<Vec<f32>>,
    /// With `bark`: also write the matching normal map (from the same
    /// height field) to this PNG.
    #[arg(long)]
    pub normal: Option<PathBuf>,
    /// Worker threads, 1..=1024 (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

pub fn run(args: TextureArgs) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let kind = sylva::texgen::Kind::from_name(&args.kind)?;
    sylva::texgen::check_size(args.size).context("--size")?;
    anyhow::ensure!(
        args.normal.is_none() || kind == sylva::texgen::Kind::Bark,
        "--normal goes with the bark kind (it writes bark's normal map)"
    );
    let mut outputs = vec![args.output.as_path()];
    outputs.extend(args.normal.as_deref());
    check_outputs(&outputs, &[] as &[PathBuf])?;
    for o in &outputs {
        let png = o.extension().is_some_and(|e| e.eq_ignore_ascii_case("png"));
        anyhow::ensure!(
            png,
            "{}: a texture is written as PNG; name it .png",
            o.display()
        );
    }
    let mut params = sylva::texgen::Params::new(kind, args.size as u32, args.seed);
    params.cells = args.cells;
    params.color = args.color.as_ref().map(|c| [c[0], c[1], c[2]]);
    params.validate()?;
    let mut jobs = vec![(params, args.output.clone())];
    if let Some(n) = &args.normal {
        let mut p = params;
        p.kind = sylva::texgen::Kind::BarkNormal;
        p.color = None;
        jobs.push((p, n.clone()));
    }
    let bar = progress_bar(jobs.len() as u64 * args.size, "texture");
    let images = with_threads(args.threads, || {
        jobs.iter()
            .map(|(p, _)| sylva::texgen::generate_with_progress(p, &|rows| bar.inc(rows)))
            .collect::<Result<Vec<_>, _>>()
    })??;
    bar.finish_and_clear();
    let files: Vec<(&PathBuf, &sylva::texgen::Image)> =
        jobs.iter().map(|(_, path)| path).zip(&images).collect();
    sylva::output::write_together(|| -> anyhow::Result<()> {
        for (path, img) in &files {
            sylva::output::png::write_png8(path, img.width, img.height, img.channels, &img.data)?;
        }
        Ok(())
    })?;
    for (path, img) in &files {
        println!(
            "{}: {} {}x{} ({}), seed {}",
            path.display(),
            if img.channels == 4 { "RGBA" } else { "RGB" },
            img.width,
            img.height,
            kind_of(path, &jobs),
            args.seed
        );
    }
    println!(
        "drawn in {:.2} s, peak RSS {}",
        t0.elapsed().as_secs_f64(),
        peak_rss_bytes()
            .map(human_bytes)
            .unwrap_or_else(|| "n/a".into())
    );
    Ok(())
}

fn kind_of(path: &PathBuf, jobs: &[(sylva::texgen::Params, PathBuf)]) -> &'static str {
    jobs.iter()
        .find(|(_, p)| p == path)
        .map_or("?", |(p, _)| p.kind.name())
}
