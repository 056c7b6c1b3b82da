//! The `sylva` command: parses arguments and reports progress; all the work
//! is done by the library.

use clap::{Parser, Subcommand};

mod cli;

/// Sylva renders very large plant ecosystems with a path tracer or a
/// Whitted ray tracer.
#[derive(Parser)]
#[command(name = "sylva", version, about, long_about = None)]
struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Print the string an L-system grammar derives.
    Derive(cli::lsys::DeriveArgs),
    /// Grow an L-system grammar into a PLY mesh.
    Grow(cli::lsys::GrowArgs),
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    match args.command {
        Command::Derive(a) => cli::lsys::derive(a),
        Command::Grow(a) => cli::lsys::grow(a),
    }
}
