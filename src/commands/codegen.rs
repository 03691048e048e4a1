//! `gmpc codegen`: embedded C99 (`NAME_mpc.h`, `NAME_mpc.c`, optionally a stdin/stdout test
//! `main.c`) for a fixed linear MPC controller, solved by CDAL (`--solver cdal`, the default) or
//! by the condensed warm-started dual active set (`--solver active-set`: Hessian factors,
//! condensed constraints and the maps from state, previous input and reference to the QP's
//! vectors precomputed; the recommended solver where CDAL needs thousands of sweeps), from either
//!
//! - `FILE.gpm --controller NAME [--process P]`: a CONTROLLER of a PROCESS, designed by
//!   [`crate::control::design`] exactly as `gmpc simulate` would run it (the process
//!   initialised, its SCHEDULE run with its controllers up to the controller's first sample
//!   after ACTIVATE, linearised and discretised there by the closed loop's own code; like a
//!   simulation, LINEARISE tasks before that point write their files). The
//!   files document the state, input and output names, units, bounds, the solver's scaling or
//!   factors and the linearisation point, and take and return absolute values. The C solves
//!   with the `--solver` chosen whatever `Solver` the controller simulates with (a note says so
//!   when they differ): CDAL with the controller's own CDAL settings when it is `"cdal"`, else
//!   the CDAL defaults; the active set with the closed loop's condensed settings (the
//!   controller's MaxIterations and WarmStart, as `control::bank` builds its solver); or
//! - `PROBLEM.json --name NAME`: a problem file of `gmpc_mpc::file` (e.g. from `gmpc simulate
//!   --dump-qp`). Its `x0`, `u_prev` and `dr` are ignored (they are the step's inputs); it
//!   carries no linearisation point, so that controller works in deviation variables.
//!
//! `--max-iter` and `--tol` override the iteration budget and tolerances (CDAL: outer
//! iterations, primal and dual tolerance; active set: working-set changes, primal tolerance).
//! Exit codes: 0 written, 1 model errors, a controller the C cannot express (E430: not a fixed
//! model; E431: a problem the active-set C cannot solve, e.g. a condensed Hessian conditioned
//! beyond the open-loop basis) or an invalid problem, 2 unreadable file, unwritable directory
//! or bad usage (an unknown `--process` or `--controller`, a `--name` that is not a C
//! identifier, options that do not fit the input).

use crate::control::config::{ControllerConfig, Linearisation, SolverKind};
use crate::control::design::{FixedController, design};
use clap::{Args, ValueEnum};
use gmpc_lang::Code;
use gmpc_mpc::cdal::Settings;
use gmpc_mpc::codegen::{
    CodegenError, ControllerSpec, GeneratedCode, generate, generate_active_set,
};
use gmpc_mpc::condensed;
use gmpc_mpc::file::parse_problem;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// A problem the generated active-set C cannot solve (see the module docs).
pub const ACTIVE_SET_CANNOT_EXPRESS: Code = Code("E431");

/// The solver of the generated C.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum CodegenSolver {
    /// CDAL: no factorisation, sparse stage data (the default).
    Cdal,
    /// The condensed warm-started dual active set (Goldfarb–Idnani), factors precomputed.
    ActiveSet,
}

/// Arguments of `gmpc codegen`.
#[derive(Args)]
pub struct CodegenArgs {
    /// A `.gpm` file (with `--controller`) or an MPC problem file (JSON, with `--name`).
    pub file: PathBuf,
    /// The CONTROLLER to generate (`.gpm` input).
    #[arg(long)]
    pub controller: Option<String>,
    /// The PROCESS holding the controller (`.gpm` input; default: the last one in the file).
    #[arg(long)]
    pub process: Option<String>,
    /// The C identifier prefix of the files and functions (default for `.gpm` input: the
    /// controller's name; required for a problem file).
    #[arg(long)]
    pub name: Option<String>,
    /// Output directory (created if missing).
    #[arg(long, default_value = ".")]
    pub out: PathBuf,
    /// Also write `main.c`, a driver reading states from stdin and printing moves.
    #[arg(long)]
    pub emit_test: bool,
    /// The solver of the generated C.
    #[arg(long, value_enum, default_value = "cdal")]
    pub solver: CodegenSolver,
    /// Iteration budget of the generated solver (CDAL: outer iterations, default 20000; active
    /// set: working-set changes per step, default 2000).
    #[arg(long)]
    pub max_iter: Option<usize>,
    /// Tolerance (CDAL: primal and dual, default 1e-6; active set: normalised primal
    /// violation, default 1e-9).
    #[arg(long)]
    pub tol: Option<f64>,
}

/// Runs `gmpc codegen`.
pub fn run(args: &CodegenArgs) -> ExitCode {
    let spec = if args.file.extension().is_some_and(|e| e == "gpm") {
        from_gpm(args)
    } else {
        from_problem_file(args)
    };
    let job = match spec {
        Ok(s) => s,
        Err(code) => return code,
    };
    let generated = match args.solver {
        CodegenSolver::Cdal => generate(&job.spec),
        CodegenSolver::ActiveSet => generate_active_set(&job.spec, &job.active_set),
    };
    match generated {
        Ok(code) => write_all(args, &code),
        // `--name` is the user's; a CONTROLLER's own name is always an identifier.
        Err(e @ CodegenError::Name(_)) => {
            eprintln!("error: --name: {e}");
            ExitCode::from(2)
        }
        Err(e @ CodegenError::Invalid(_)) if args.solver == CodegenSolver::ActiveSet => {
            eprintln!(
                "error[{}]: {}: cannot generate the active-set C: {e}",
                ACTIVE_SET_CANNOT_EXPRESS.0, job.what
            );
            ExitCode::from(1)
        }
        Err(e) => {
            eprintln!("error: {}: cannot generate C: {e}", job.what);
            ExitCode::from(1)
        }
    }
}

/// What to generate, and how to name it in an error.
struct Job {
    /// The problem, metadata and CDAL settings.
    spec: ControllerSpec,
    /// The settings of the active-set C (`--solver active-set`).
    active_set: condensed::Settings,
    /// `CONTROLLER X of PROCESS P` or the problem file.
    what: String,
}

/// The condensed settings the closed loop would use for `cfg` (`cfg = None`: the defaults),
/// with `--max-iter` and `--tol` on top.
fn active_set_settings(args: &CodegenArgs, cfg: Option<&ControllerConfig>) -> condensed::Settings {
    let mut s = condensed::Settings::default();
    if let Some(cfg) = cfg {
        s.cold_start = !cfg.warm_start;
        if let Some(n) = cfg.max_iterations {
            s.active_set.max_iterations = n;
        }
    }
    if let Some(n) = args.max_iter {
        s.active_set.max_iterations = n;
    }
    if let Some(t) = args.tol {
        s.active_set.primal_tolerance = t;
    }
    s
}

/// `--max-iter` and `--tol` on top of `settings`.
fn with_overrides(args: &CodegenArgs, mut settings: Settings) -> Settings {
    if let Some(n) = args.max_iter {
        settings.max_iter = n;
    }
    if let Some(t) = args.tol {
        settings.eps_primal = t;
        settings.eps_dual = t;
    }
    settings
}

fn from_problem_file(args: &CodegenArgs) -> Result<Job, ExitCode> {
    if args.controller.is_some() || args.process.is_some() {
        eprintln!(
            "error: --controller and --process need a .gpm file; {} is read as an MPC problem file",
            args.file.display()
        );
        return Err(ExitCode::from(2));
    }
    let Some(name) = &args.name else {
        eprintln!("error: a problem file needs --name NAME (the C prefix of the controller)");
        return Err(ExitCode::from(2));
    };
    let text = std::fs::read_to_string(&args.file).map_err(|e| {
        eprintln!("error: cannot read {}: {e}", args.file.display());
        ExitCode::from(2)
    })?;
    let problem = parse_problem(&text).map_err(|e| {
        eprintln!("error: {}: {e}", args.file.display());
        ExitCode::from(1)
    })?;
    let mut spec = ControllerSpec::new(name, problem, with_overrides(args, Settings::default()));
    spec.source = format!("MPC problem file {}", args.file.display());
    Ok(Job {
        spec,
        active_set: active_set_settings(args, None),
        what: args.file.display().to_string(),
    })
}

fn from_gpm(args: &CodegenArgs) -> Result<Job, ExitCode> {
    let lib = super::compile::load_library(&args.file).map_err(|message| {
        eprintln!("error: {message}");
        ExitCode::from(2)
    })?;
    let processes: Vec<String> = lib
        .items()
        .filter_map(|i| match i {
            gmpc_lang::ast::Item::Process(p) => Some(p.name.name.clone()),
            _ => None,
        })
        .collect();
    if let Some(p) = &args.process
        && !processes.contains(p)
    {
        eprintln!(
            "error: {} has no PROCESS `{p}`; the processes are: {}",
            args.file.display(),
            list(&processes)
        );
        return Err(ExitCode::from(2));
    }
    let compiled = match gmpc_compiler::compile(&lib, args.process.as_deref()) {
        Ok(c) => {
            super::compile::emit_human(&lib, &c.warnings);
            super::compile::hoist_parameter_equations(&lib, c)?
        }
        Err(diagnostics) => {
            super::compile::emit_human(&lib, &diagnostics);
            return Err(ExitCode::from(1));
        }
    };
    let controllers: Vec<String> = compiled
        .procedure
        .controllers
        .iter()
        .map(|c| c.name.clone())
        .collect();
    let Some(controller) = &args.controller else {
        eprintln!(
            "error: a .gpm file needs --controller NAME; the controllers of PROCESS {} are: {}",
            compiled.dae.name,
            list(&controllers)
        );
        return Err(ExitCode::from(2));
    };
    if !controllers.contains(controller) {
        eprintln!(
            "error: PROCESS {} has no CONTROLLER `{controller}`; the controllers are: {}",
            compiled.dae.name,
            list(&controllers)
        );
        return Err(ExitCode::from(2));
    }
    let fixed = design(&compiled, controller).map_err(|diagnostics| {
        super::compile::emit_human(&lib, &diagnostics);
        ExitCode::from(1)
    })?;
    let cfg = &fixed.config;
    let generated = match args.solver {
        CodegenSolver::Cdal => SolverKind::Cdal,
        CodegenSolver::ActiveSet => SolverKind::ActiveSet,
    };
    if cfg.solver != generated {
        eprintln!(
            "note: CONTROLLER {} simulates with Solver := \"{}\"; the generated C solves the same \
             QP with {} ({} settings unless --max-iter/--tol), so its moves agree to within the \
             tolerances",
            cfg.name,
            solver_name(cfg.solver),
            solver_name(generated),
            if generated == SolverKind::Cdal {
                "default CDAL"
            } else {
                "the controller's MaxIterations/WarmStart and default active-set"
            }
        );
    }
    let what = format!("CONTROLLER {} of PROCESS {}", cfg.name, compiled.dae.name);
    let name = args.name.clone().unwrap_or_else(|| controller.clone());
    let active_set = active_set_settings(args, Some(cfg));
    Ok(Job {
        spec: spec_of(args, &compiled.dae.name, &name, fixed),
        active_set,
        what,
    })
}

fn solver_name(s: SolverKind) -> &'static str {
    match s {
        SolverKind::Cdal => "cdal",
        SolverKind::ActiveSet => "active_set",
        SolverKind::Clarabel => "clarabel",
    }
}

fn list(names: &[String]) -> String {
    if names.is_empty() {
        "(none)".into()
    } else {
        names.join(", ")
    }
}

/// The generator's spec of a designed controller: its problem, names, units, point, settings.
fn spec_of(
    args: &CodegenArgs,
    process: &str,
    name: &str,
    fixed: FixedController,
) -> ControllerSpec {
    let settings = with_overrides(args, fixed.cdal_settings());
    let cfg = &fixed.config;
    let when = if cfg.linearisation == Linearisation::Named {
        format!(
            "the model of its LINEARISE task {} (at that task's operating point), in use from \
             its first sample at t = {} s",
            cfg.models.join(", "),
            fixed.time
        )
    } else if fixed.time == 0.0 {
        "linearised once at the process's initial point (t = 0 s: ACTIVATE at the start of the \
         SCHEDULE, the point of its INITIAL section)"
            .to_string()
    } else {
        format!(
            "linearised once at t = {} s, its first sample after ACTIVATE, reached by \
             initialising the PROCESS and running its SCHEDULE with its controllers",
            fixed.time
        )
    };
    let discretisation = match cfg.discretisation {
        gmpc_mpc::discretize::Discretization::Euler => "Euler",
        gmpc_mpc::discretize::Discretization::ZeroOrderHold => "zero-order hold",
    };
    let mut spec = ControllerSpec::new(name, fixed.problem.clone(), settings);
    spec.source = format!(
        "CONTROLLER {} of PROCESS {process} in {} (Linearisation {}), {when}; {discretisation} \
         discretisation; simulated with Solver {}",
        cfg.name,
        args.file.display(),
        if cfg.linearisation == Linearisation::Named {
            "named"
        } else {
            "at_start"
        },
        solver_name(cfg.solver)
    );
    spec.sample_time = Some(cfg.sample);
    spec.input_names = cfg.manipulated.iter().map(|m| m.name.clone()).collect();
    spec.output_names = cfg.controlled.iter().map(|c| c.name.clone()).collect();
    spec.state_names = fixed.state_names;
    spec.state_units = fixed.state_units;
    spec.input_units = fixed.input_units;
    spec.output_units = fixed.output_units;
    spec.x_lin = fixed.x_lin;
    spec.u_lin = fixed.u_lin;
    spec.y_lin = fixed.y_lin;
    spec
}

fn write_all(args: &CodegenArgs, code: &GeneratedCode) -> ExitCode {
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

/// Writes `dir/name` atomically (a Ctrl-C while writing deletes the temporary file, see
/// `commands::interrupt`; no half-written C file is left).
fn write(dir: &Path, name: &str, text: &str) -> Result<(), String> {
    let path: PathBuf = dir.join(name);
    gmpc_runtime::write_atomic(&path, text.as_bytes()).map_err(|e| e.to_string())
}
