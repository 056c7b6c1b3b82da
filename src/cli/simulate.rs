//! `sylva simulate FILE [--steps N] [--seed S] -o plants.inst [--stats stats.csv] [--plot stats.png]`

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use sylva::ecosystem::{EcosystemError, EcosystemParams, Mode, stats, write_instances};
use sylva::scene::LoadedScene;

/// Arguments of `sylva simulate`.
#[derive(Args, Debug)]
pub struct SimulateArgs {
    /// The ecosystem file (TOML).
    pub file: PathBuf,
    /// Years to simulate (overrides `[simulation] steps`).
    #[arg(long)]
    pub steps: Option<u32>,
    /// Random seed (overrides `[simulation] seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Output instance file: binary for `.instb`, text otherwise.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Per-step counts, mean radii and mean masses per species as CSV.
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// Plot of population and mean radius over time as PNG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Top-down map of the plants (discs coloured by species) as PNG.
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// Width in pixels of the map (16..=16384).
    #[arg(long, default_value_t = 1024)]
    pub map_width: u32,
}

pub fn run(args: SimulateArgs) -> anyhow::Result<()> {
    // Every output checked before the simulation runs (after parsing, so
    // that the species' grammar and mesh files are protected too).
    let outputs: Vec<&std::path::Path> = [
        Some(&args.output),
        args.stats.as_ref(),
        args.plot.as_ref(),
        args.map.as_ref(),
    ]
    .into_iter()
    .flatten()
    .map(|p| p.as_path())
    .collect();
    anyhow::ensure!(
        (16..=16384).contains(&args.map_width),
        "--map-width {}: must be in 16..=16384",
        args.map_width
    );
    let (scene, mut params) = load(&args.file)?;
    let in_file = |e| in_file(e, &scene);
    let mut inputs = scene.input_files();
    inputs.push(args.file.clone());
    super::check_outputs(&outputs, &inputs)?;
    for (flag, p) in [("--plot", &args.plot), ("--map", &args.map)] {
        if let Some(p) = p {
            anyhow::ensure!(
                p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")),
                "{flag} {}: the file name must end in .png",
                p.display()
            );
        }
    }
    if let Some(s) = args.steps {
        anyhow::ensure!(s <= 100_000, "--steps {s}: at most 100000 years");
        params.simulation.steps = s;
    }
    if let Some(s) = args.seed {
        params.simulation.seed = s;
    }
    params
        .simulation
        .validate()
        .map_err(|error| in_file(error.into()))?;
    let eco = params.build().map_err(in_file)?;
    let unit = if eco.simulation.mode == Mode::Simulate {
        "years"
    } else {
        "species"
    };
    let total = match eco.simulation.mode {
        Mode::Simulate => eco.simulation.steps as u64,
        _ => eco.species.len() as u64,
    };
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{{elapsed_precise}} [{{bar:40}}] {{pos}}/{{len}} {unit} {{msg}}"
        ))
        .expect("valid template")
        .progress_chars("=> "),
    );
    let start = Instant::now();
    let result = eco
        .run(|p| {
            bar.set_position(p.done);
            bar.set_message(format!("{} plants", p.plants));
        })
        .map_err(in_file)?;
    bar.finish_and_clear();
    let grown = start.elapsed().as_secs_f64();
    for w in &result.warnings {
        eprintln!("warning: {w}");
    }
    // Every output as one set: all replaced, or none.
    let written = Instant::now();
    sylva::output::write_together(|| write_outputs(&args, &result, &eco))?;
    eprintln!(
        "{} plants in {grown:.2} s, written in {:.2} s -> {}",
        result.plants.len(),
        written.elapsed().as_secs_f64(),
        args.output.display()
    );
    // Every species, the ground cover included (the statistics hold
    // only the simulated ones).
    let mut per_species = vec![(0u64, 0.0f64); eco.species.len()];
    for p in &result.plants {
        let e = &mut per_species[p.species as usize];
        e.0 += 1;
        e.1 += (p.scale * eco.species[p.species as usize].ecology.max_radius) as f64;
    }
    for (sp, (n, r)) in eco.species.iter().zip(per_species) {
        eprintln!(
            "  {}: {n} plants, mean radius {:.3} m",
            sp.name,
            if n > 0 { r / n as f64 } else { 0.0 }
        );
    }
    Ok(())
}

/// The instance file and the optional statistics, plot and map.
fn write_outputs(
    args: &SimulateArgs,
    result: &sylva::ecosystem::SimResult,
    eco: &sylva::ecosystem::Ecosystem,
) -> anyhow::Result<()> {
    write_instances(&args.output, &result.plants, &eco.species)?;
    if let Some(p) = &args.stats {
        result
            .stats
            .write_csv(p)
            .with_context(|| "writing the statistics")?;
    }
    if let Some(p) = &args.plot {
        result
            .stats
            .write_plot(p, 960, 720)
            .with_context(|| "writing the plot")?;
    }
    if let Some(p) = &args.map {
        let map = stats::plot_map(&result.plants, &eco.species, &eco.terrain, args.map_width);
        stats::write_png(p, &map).with_context(|| "writing the map")?;
    }
    Ok(())
}

/// The ecosystem file, read once (a pipe cannot be read again for an
/// error's line, and is bounded by `sylva::input`), and the simulator's
/// parameters from it.
fn load(path: &std::path::Path) -> anyhow::Result<(LoadedScene, EcosystemParams)> {
    let scene = sylva::scene::load(path)?;
    let params = scene.ecosystem_params()?.ok_or_else(|| {
        anyhow::anyhow!(
            "{}: no [terrain] table: simulate grows [[species]] on a terrain",
            path.display()
        )
    })?;
    Ok((scene, params))
}

/// An ecosystem error with the file's name (the checks run on parsed
/// values and do not know it) and, for a field, its line.
fn in_file(e: EcosystemError, scene: &LoadedScene) -> anyhow::Error {
    match e {
        EcosystemError::Invalid { error, .. } => scene.validation_error(&error).into(),
        // Errors about a map name the image: say which file named it.
        e @ (EcosystemError::Heightmap { .. } | EcosystemError::Image { .. }) => {
            anyhow::anyhow!("{}: {e}", scene.path.display())
        }
        other => other.into(),
    }
}
