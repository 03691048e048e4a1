//! `gmpc`: the command line. The only crate that touches files and the terminal; each
//! subcommand lives in `commands/` and calls the library crates' typed stage functions.

mod commands;
mod control;
mod render;

use clap::Parser;
use std::process::ExitCode;

/// Equation-based process modelling with model predictive control built in.
#[derive(Parser)]
#[command(name = "gmpc", version, about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: commands::Command,
}

fn main() -> ExitCode {
    commands::run(Cli::parse().command)
}
