//! The `sylva` command: parses arguments and reports progress; all the work
//! is done by the library.

use clap::{Parser, Subcommand};

mod cli;

/// Sylva renders very large plant ecosystems with a path tracer or a
/// Whitted ray tracer.
///
/// Start with `sylva render ecosystems/default.toml -o out.png`.
#[derive(Parser)]
#[command(name = "sylva", version, about, long_about)]
struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene or ecosystem file to PNG (and EXR).
    Render(cli::render::RenderArgs),
    /// Merge partial EXRs (tiles, regions, sample ranges) into the image.
    Merge(cli::merge::MergeArgs),
    /// Write and submit cluster jobs that render tiles and frames and merge them.
    Farm(cli::farm::FarmArgs),
    /// Compare two linear EXR renders: RMSE and maximum difference.
    Diff(cli::diff::DiffArgs),
    /// Build a scene and print its instance, triangle and memory counts.
    Info(cli::info::InfoArgs),
    /// Print the string an L-system grammar derives.
    Derive(cli::lsys::DeriveArgs),
    /// Grow an L-system grammar or a generator preset into a mesh (PLY or OBJ).
    Grow(cli::lsys::GrowArgs),
    /// Grow an ecosystem file's plants and write them as an instance file.
    Simulate(cli::simulate::SimulateArgs),
    /// Sweep the instance count and measure build, memory and ray throughput.
    Bench(cli::bench::BenchArgs),
    /// Export a scene to Mitsuba 3, pbrt-v4, USD or glTF, instancing kept.
    Export(cli::export::ExportArgs),
    /// Trace a file of rays against a scene and count hits; with --hits,
    /// write each ray's t.
    Trace(cli::trace::TraceArgs),
    /// Write the rays the renderer traces (camera, shadow, bounce) as a ray
    /// file for another tracer, with Sylva's hits as the answer key.
    Rays(cli::rays::RaysArgs),
    /// Draw a texture (leaf atlases, bark and its normal map, ground) to a PNG.
    Texture(cli::texture::TextureArgs),
}

fn main() {
    let args = Args::parse();
    if let Err(e) = sylva::output::temp::remove_on_signals() {
        eprintln!("warning: temporary files will not be removed on Ctrl-C: {e}");
    }
    // `diff` and `trace --expect` exit with 2 on errors, 1 only for a
    // difference above their thresholds.
    let error_status = match &args.command {
        Command::Diff(_) => 2,
        Command::Trace(t) if t.expect.is_some() => 2,
        _ => 1,
    };
    let result = match args.command {
        Command::Render(a) => cli::render::run(a),
        Command::Info(a) => cli::info::run(a),
        Command::Diff(a) => cli::diff::run(a),
        Command::Merge(a) => cli::merge::run(a),
        Command::Farm(a) => cli::farm::run(a),
        Command::Derive(a) => cli::lsys::derive(a),
        Command::Grow(a) => cli::lsys::grow(a),
        Command::Simulate(a) => cli::simulate::run(a),
        Command::Bench(a) => cli::bench::run(a),
        Command::Trace(a) => cli::trace::run(a),
        Command::Export(a) => cli::export::run(a),
        Command::Rays(a) => cli::rays::run(a),
        Command::Texture(a) => cli::texture::run(a),
    };
    if let Err(e) = result {
        if e.is::<cli::diff::AboveThreshold>() {
            eprintln!("{e}");
            std::process::exit(1);
        }
        eprintln!("error: {}", message(&e));
        std::process::exit(error_status);
    }
}

/// The error and its causes, `: `-separated, leaving out a cause whose text
/// the message already holds (library errors name their source in their
/// own text, and anyhow's chain would print it twice).
fn message(e: &anyhow::Error) -> String {
    let mut msg = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !msg.contains(&c) {
            msg.push_str(": ");
            msg.push_str(&c);
        }
    }
    msg
}
