//! `gmpc codegen PROBLEM.json --name NAME [--out DIR] [--emit-test]`: generate embedded C99
//! (`NAME_mpc.h`, `NAME_mpc.c`, optionally a stdin/stdout test `main.c`) for the CDAL
//! controller of a fixed linear MPC problem (the problem file of `gmpc_mpc::file`, e.g. one
//! written by `gmpc simulate --dump-qp`). The file's `x0`, `u_prev` and `dr` are ignored (they
//! are the step's inputs); the problem file carries no linearisation point, so the generated
//! controller takes and returns deviation variables (x_lin = u_lin = y_lin = 0).
//!
//! Not yet: the `.gpm` form (`FILE.gpm --controller NAME`), which would linearise a CONTROLLER
//! at its linearisation point; a `.gpm` argument gets an error that says so. Exit codes: 0
//! written, 1 invalid problem or name, 2 unreadable file or unwritable directory.

use clap::Args;
use gmpc_mpc::cdal::Settings;
use gmpc_mpc::codegen::{ControllerSpec, generate};
use gmpc_mpc::file::parse_problem;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `gmpc codegen`.
#[derive(Args)]
pub struct CodegenArgs {
    /// The MPC problem file (JSON).
    pub file: PathBuf,
    /// The controller name: a C identifier, the prefix of the files and functions.
    #[arg(long)]
    pub name: String,
    /// Output directory (created if missing).
    #[arg(long, default_value = ".")]
    pub out: PathBuf,
    /// Also write `main.c`, a driver reading states from stdin and printing moves.
    #[arg(long)]
    pub emit_test: bool,
    /// Outer iteration budget of the generated solver (CDAL default 20000).
    #[arg(long)]
    pub max_iter: Option<usize>,
    /// Primal and dual tolerance (CDAL default 1e-6).
    #[arg(long)]
    pub tol: Option<f64>,
}

fn write(dir: &Path, name: &str, text: &str) -> Result<(), String> {
    let path = dir.join(name);
    std::fs::write(&path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// Runs `gmpc codegen`.
pub fn run(args: &CodegenArgs) -> ExitCode {
    if args.file.extension().is_some_and(|e| e == "gpm") {
        eprintln!(
            "error: {}: generating code directly from a .gpm CONTROLLER is not implemented yet; \
             write the controller's QP with `gmpc simulate FILE.gpm --dump-qp 0` (use the \
             at-start linearisation: the generated code is for a fixed model) and pass the \
             qp_<controller>_0.json file",
            args.file.display()
        );
        return ExitCode::from(2);
    }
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
    let mut settings = Settings::default();
    if let Some(n) = args.max_iter {
        settings.max_iter = n;
    }
    if let Some(t) = args.tol {
        settings.eps_primal = t;
        settings.eps_dual = t;
    }
    let mut spec = ControllerSpec::new(&args.name, problem, settings);
    spec.source = format!("MPC problem file {}", args.file.display());
    let code = match generate(&spec) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    if let Err(e) = std::fs::create_dir_all(&args.out) {
        eprintln!("error: cannot create {}: {e}", args.out.display());
        return ExitCode::from(2);
    }
    let mut files = vec![
        (code.header_name.as_str(), code.header.as_str()),
        (code.source_name.as_str(), code.source.as_str()),
    ];
    if args.emit_test {
        files.push(("main.c", code.test_main.as_str()));
    }
    for (name, text) in files {
        if let Err(e) = write(&args.out, name, text) {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
        println!("wrote {}", args.out.join(name).display());
    }
    ExitCode::SUCCESS
}
