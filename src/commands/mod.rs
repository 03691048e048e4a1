//! Subcommands of `gmpc`, one module each. Exit codes, the same for every command (README,
//! "Exit codes"):
//!
//! - 0: success (warnings allowed);
//! - 1: the model or the run: diagnostics with errors, a failed initialisation, integration or
//!   solve, an invalid CONTROLLER or problem file, a failed study scheme, bad data in a results
//!   file;
//! - 2: usage or IO: a bad command line (clap's own errors, an option that does not fit the
//!   input, a name that is not in the model or file: `--process`, `--vars`, `--inputs`,
//!   `--outputs`, `--controller`, an `--at-time` outside the run), an unreadable input, an
//!   unwritable output;
//! - 130 / 143: stopped by SIGINT (Ctrl-C) / SIGTERM ([`interrupt`]).
//!
//! When several apply, the later in this list wins (an interrupted run that also failed is 130).

pub mod check;
pub mod codegen;
pub mod compile;
pub mod interrupt;
pub mod linearize;
pub mod plot;
pub mod qp;
pub mod simulate;
pub mod study;

use clap::Subcommand;
use std::process::ExitCode;

/// The subcommands.
#[derive(Subcommand)]
pub enum Command {
    /// Parse `.gpm` files and report every diagnostic (exit 0 clean, 1 errors, 2 IO errors).
    Check(check::CheckArgs),
    /// Run the pipeline up to a stage and print its output (`--emit ast`).
    Compile(compile::CompileArgs),
    /// Generate embedded C99 (CDAL or condensed active set) for a fixed linear MPC controller.
    Codegen(codegen::CodegenArgs),
    /// Solve one saved MPC QP (problem file) and print the result as JSON.
    Qp(qp::QpArgs),
    /// Linearise a PROCESS at its initial point or at a time of its run (state-space JSON).
    Linearize(linearize::LinearizeArgs),
    /// Initialise a PROCESS, run its SCHEDULE and write the results (CSV or JSON).
    Simulate(simulate::SimulateArgs),
    /// Overlay trajectories of results CSV files, one panel per variable (SVG or PNG).
    Plot(plot::PlotArgs),
    /// Compare control schemes (PROCESSes) on one scenario: metrics table and overlaid figures.
    Study(study::StudyArgs),
}

/// The names of a name-list option (`--vars a,b --vars c`): each value split at the commas
/// outside parentheses, so that the element of a 2-D array (`G.n(1,2)`) stays one name;
/// trimmed, empty names dropped. (clap's `value_delimiter` would split `G.n(1,2)` in two.)
pub fn split_names(values: &[String]) -> Vec<&str> {
    let mut names = Vec::new();
    for value in values {
        let mut depth = 0usize;
        let mut start = 0;
        for (i, c) in value.char_indices() {
            match c {
                '(' => depth += 1,
                ')' => depth = depth.saturating_sub(1),
                ',' if depth == 0 => {
                    names.push(&value[start..i]);
                    start = i + 1;
                }
                _ => {}
            }
        }
        names.push(&value[start..]);
    }
    names
        .into_iter()
        .map(str::trim)
        .filter(|n| !n.is_empty())
        .collect()
}

/// Runs one subcommand and maps its outcome to the process exit code. Ctrl-C and SIGTERM are
/// handled from the start ([`interrupt`]).
pub fn run(command: Command) -> ExitCode {
    interrupt::install();
    match command {
        Command::Check(args) => check::run(&args),
        Command::Compile(args) => compile::run(&args),
        Command::Codegen(args) => codegen::run(&args),
        Command::Qp(args) => qp::run(&args),
        Command::Linearize(args) => linearize::run(&args),
        Command::Simulate(args) => simulate::run(&args),
        Command::Plot(args) => plot::run(&args),
        Command::Study(args) => study::run(&args),
    }
}

#[cfg(test)]
mod tests {
    use super::split_names;

    fn split(values: &[&str]) -> Vec<String> {
        let owned: Vec<String> = values.iter().map(|v| v.to_string()).collect();
        split_names(&owned).into_iter().map(String::from).collect()
    }

    #[test]
    fn name_lists_split_only_at_commas_outside_parentheses() {
        assert_eq!(
            split(&["G.n(3,4), G.Total,,G.Row(1)", "T(1,2).h"]),
            ["G.n(3,4)", "G.Total", "G.Row(1)", "T(1,2).h"]
        );
        assert_eq!(split(&["a,b"]), ["a", "b"]);
        // An unbalanced `)` does not swallow the commas after it.
        assert_eq!(split(&["a),b"]), ["a)", "b"]);
        assert!(split(&[" , "]).is_empty());
    }
}
