//! `gmpc qp FILE.json [--solver cdal|active-set|clarabel]`: re-solve one saved MPC QP (the
//! problem file of `gmpc_mpc::file`) outside the loop and print the result as JSON:
//! `status`, `du` (horizon × nu), `objective`, `iterations`, `solve_time_s` (the solve alone,
//! excluding reading and set-up), `output_violation` (soft output bounds: the largest violation
//! of a hard output bound, 0 when solved within the bounds; status `relaxed` when positive; every
//! solver supports it). Exit code 0 when solved (or relaxed), 1 for an invalid problem
//! or an unsuccessful solve (the JSON is printed all the same), 2 when the file cannot be read.

use clap::{Args, ValueEnum};
use gmpc_mpc::cdal::{self, Cdal};
use gmpc_mpc::clarabel::{ClarabelMpc, ClarabelSettings};
use gmpc_mpc::condensed::{self, CondensedSolver};
use gmpc_mpc::file::parse_problem;
use gmpc_mpc::{MpcSolver, SolveStatus};
use serde_json::json;
use std::path::PathBuf;
use std::process::ExitCode;

/// Which QP path solves the problem.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum QpSolver {
    /// The sparse coordinate-descent augmented Lagrangian (construction-free).
    Cdal,
    /// Condensing plus the warm-started dense dual active-set method.
    ActiveSet,
    /// clarabel's interior-point method on the sparse QP (the reference).
    Clarabel,
}

/// Arguments of `gmpc qp`.
#[derive(Args)]
pub struct QpArgs {
    /// The MPC problem file (JSON).
    pub file: PathBuf,
    /// The QP solver.
    #[arg(long, value_enum, default_value = "active-set")]
    pub solver: QpSolver,
}

/// Runs `gmpc qp`.
pub fn run(args: &QpArgs) -> ExitCode {
    let text = match std::fs::read_to_string(&args.file) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: cannot read {}: {e}", args.file.display());
            return ExitCode::from(2);
        }
    };
    let problem = match parse_problem(&text) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {}: {e}", args.file.display());
            return ExitCode::from(1);
        }
    };
    let mut solver: Box<dyn MpcSolver> = match args.solver {
        QpSolver::Cdal => Box::new(Cdal::new(&problem, cdal::Settings::default())),
        QpSolver::ActiveSet => match CondensedSolver::new(&problem, condensed::Settings::default())
        {
            Ok(s) => Box::new(s),
            Err(e) => {
                eprintln!("error: {}: {e}", args.file.display());
                return ExitCode::from(1);
            }
        },
        QpSolver::Clarabel => Box::new(ClarabelMpc::new(&problem, ClarabelSettings::default())),
    };
    let sol = solver.solve(&problem);
    let nu = problem.nu();
    let du: Vec<&[f64]> = sol.du.chunks(nu.max(1)).collect();
    let out = json!({
        "status": sol.status,
        "du": du,
        "objective": sol.objective,
        "iterations": sol.info.iterations,
        "solve_time_s": sol.info.solve_time_s,
        "output_violation": sol.info.output_violation,
    });
    println!("{out:#}");
    match sol.status {
        SolveStatus::Solved | SolveStatus::Relaxed => ExitCode::SUCCESS,
        _ => ExitCode::from(1),
    }
}
