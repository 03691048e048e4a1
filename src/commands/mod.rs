//! Subcommands of `gmpc`, one module each. Exit codes: 0 success, 1 user errors (diagnostics,
//! failed solves), 2 usage or IO errors.

use clap::Subcommand;
use std::process::ExitCode;

/// The subcommands.
#[derive(Subcommand)]
pub enum Command {
    /// Print the version and the crates of the pipeline.
    Version,
}

/// Runs one subcommand and maps its outcome to the process exit code.
pub fn run(command: Command) -> ExitCode {
    match command {
        Command::Version => {
            println!("gmpc {}", env!("CARGO_PKG_VERSION"));
            ExitCode::SUCCESS
        }
    }
}
