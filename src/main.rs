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
    /// Grow an ecosystem file's plants and write them as an instance file.
    Simulate(cli::simulate::SimulateArgs),
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    match args.command {
        Command::Simulate(a) => cli::simulate::run(a),
    }
}
