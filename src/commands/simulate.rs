//! `gmpc simulate FILE.gpm [--process NAME] [--out results.csv] [--format csv|json] [--vars a,b]`:
//! compiles a PROCESS, initialises it, runs its SCHEDULE and writes the results.
//!
//! The table has a `time` column first, then one column per variable by full dotted name
//! (states, algebraic variables, then the ASSIGNed inputs; derivatives `$x` only when `--vars`
//! asks for them), at the reporting grid and at every schedule event. The file is written
//! atomically; after a failure the rows up to the failure are written all the same and the error
//! (rendered like every diagnostic, with the schedule statement it happened in) says when.
//! Exit codes: 0 success, 1 diagnostics or a failed run (also an unwritable output), 2 usage
//! or unreadable input. A progress bar is drawn only when stderr is a terminal; a one-line
//! summary (steps, Jacobian evaluations, wall time) always goes to stderr.

use gmpc_lang::{Code, Diagnostic};
use gmpc_runtime::{CompiledDae, RunEvent, RunSettings, Trajectory, TrajectoryView};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// A run that failed (initialisation, integration, schedule).
const RUN_FAILED: Code = Code("E401");
/// A schedule task `gmpc simulate` does not execute yet.
const UNSUPPORTED_TASK: Code = Code("E402");

/// Resolution of the progress bar.
const PROGRESS_STEPS: f64 = 1000.0;

/// The results file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ResultFormat {
    /// Comma-separated values, `time` first.
    Csv,
    /// `{"names": [...], "time": [...], "values": {name: [...]}}`.
    Json,
}

/// Arguments of `gmpc simulate`.
#[derive(clap::Args)]
pub struct SimulateArgs {
    /// The `.gpm` file.
    pub file: PathBuf,
    /// The PROCESS to run (default: the last one in the file).
    #[arg(long)]
    pub process: Option<String>,
    /// Where to write the results (default: `OutputFile` of SOLUTIONPARAMETERS, else
    /// `results.csv` / `results.json`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Results format.
    #[arg(long, value_enum, default_value_t = ResultFormat::Csv)]
    pub format: ResultFormat,
    /// Only these variables (full dotted names, comma-separated), in this order.
    #[arg(long, value_delimiter = ',')]
    pub vars: Option<Vec<String>>,
    /// Closed loop: write control metrics (IAE, ISE, overshoot, settling time per set-point
    /// window; solver statistics) to this JSON file.
    #[arg(long)]
    pub metrics: Option<PathBuf>,
    /// Closed loop: write the MPC problem of sample K (0-based, per controller) to
    /// `qp_<controller>_<K>.json` (readable by `gmpc qp`).
    #[arg(long, value_name = "K")]
    pub dump_qp: Option<usize>,
    /// Print the time taken to write the results and, in closed loop, the per-sample time
    /// split (linearise, discretise, solve, integrate).
    #[arg(short, long)]
    pub verbose: bool,
}

/// Runs `gmpc simulate`.
pub fn run(args: &SimulateArgs) -> ExitCode {
    let (lib, compiled) = match super::compile::compile_file(&args.file, args.process.as_deref()) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let settings = match RunSettings::from_procedure(&compiled.procedure) {
        Ok(s) => s,
        Err(e) => {
            super::compile::emit_human(&lib, &[run_diagnostic(&e, compiled.dae.span)]);
            return ExitCode::from(1);
        }
    };
    let out = output_path(args, &settings);
    let run = match execute(&lib, &compiled, &settings, args) {
        Ok(run) => run,
        Err(code) => return code,
    };
    let failed = write_results(args, &run.outcome, &out) || run.failed;
    eprintln!("{}", summary(&compiled.dae.name, &run.outcome, run.wall));
    if failed {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    }
}

/// One run of a compiled PROCESS as `gmpc simulate` does it (also `gmpc study`'s runs).
pub struct Run {
    /// The rows (with the controller columns of a closed loop), up to the failure if any.
    pub outcome: gmpc_runtime::RunOutcome,
    /// Wall time of the integration and the controllers.
    pub wall: std::time::Duration,
    /// The run failed (its error is already rendered) or the `--metrics` file was not written.
    pub failed: bool,
}

/// Runs `compiled` with `settings`: controllers prepared from `args` (`--dump-qp`), progress
/// bar, the run, the rendered error of a failed run, and the closed-loop report (controller
/// columns, metrics table, `--metrics`, `-v`). `Err` is the exit code when the run cannot
/// start (the model cannot be compiled for the runtime, a CONTROLLER is invalid); its
/// diagnostics are rendered.
pub fn execute(
    lib: &gmpc_compiler::Library,
    compiled: &gmpc_compiler::CompiledProcess,
    settings: &RunSettings,
    args: &SimulateArgs,
) -> Result<Run, ExitCode> {
    let emit = |diagnostics: &[Diagnostic]| super::compile::emit_human(lib, diagnostics);
    let model = match CompiledDae::new(&compiled.dae) {
        Ok(m) => m,
        Err(e) => {
            emit(&[Diagnostic::error(
                RUN_FAILED,
                compiled.dae.span,
                e.to_string(),
            )]);
            return Err(ExitCode::from(1));
        }
    };
    let mut bank = match crate::control::driver::prepare(compiled, args) {
        Ok(b) => b,
        Err(diagnostics) => {
            emit(&diagnostics);
            return Err(ExitCode::from(1));
        }
    };
    let started = Instant::now();
    let planned = gmpc_runtime::planned_end(&compiled.procedure, settings);
    let bar = progress_bar(planned);
    let hook = bank
        .as_mut()
        .map(|b| b as &mut dyn gmpc_runtime::SampleHook);
    let mut outcome = gmpc_runtime::run_with_hook(
        &model,
        &compiled.procedure,
        settings,
        &mut |event| match event {
            RunEvent::Progress(t) => {
                if let Some(b) = &bar {
                    b.set_position((PROGRESS_STEPS * t / planned).clamp(0.0, PROGRESS_STEPS) as u64);
                }
            }
            RunEvent::Message(t, text) => {
                let line = format!("t = {t}: {text}");
                match &bar {
                    Some(b) => b.println(line),
                    None => eprintln!("{line}"),
                }
            }
        },
        hook,
    );
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let wall = started.elapsed();
    if let Some(e) = &outcome.error {
        emit(&[run_diagnostic(e, compiled.dae.span)]);
    }
    let mut failed = outcome.error.is_some();
    if let Some(bank) = &bank {
        failed |= crate::control::driver::finish(bank, &mut outcome, args);
    }
    Ok(Run {
        outcome,
        wall,
        failed,
    })
}

/// `--out`, else `OutputFile` of SOLUTIONPARAMETERS, else `results.csv` / `results.json`.
fn output_path(args: &SimulateArgs, settings: &RunSettings) -> PathBuf {
    args.out.clone().unwrap_or_else(|| {
        settings.output_file.as_ref().map_or_else(
            || match args.format {
                ResultFormat::Csv => PathBuf::from("results.csv"),
                ResultFormat::Json => PathBuf::from("results.json"),
            },
            PathBuf::from,
        )
    })
}

/// The one-line summary: time reached, steps, Jacobian evaluations, LU factorisations, rows,
/// wall time.
pub fn summary(
    name: &str,
    outcome: &gmpc_runtime::RunOutcome,
    wall: std::time::Duration,
) -> String {
    let s = outcome.statistics;
    format!(
        "{name}: t = {} reached{}, {} steps, {} Jacobian evaluations, {} LU factorisations, {} rows, {:.3} s",
        outcome.time,
        if outcome.stopped { " (STOP)" } else { "" },
        s.steps,
        s.jacobian_evaluations,
        s.lu_factorisations,
        outcome.trajectory.len(),
        wall.as_secs_f64()
    )
}

/// Write the rows (also those before a failure) unless there are none; true on an error.
fn write_results(args: &SimulateArgs, outcome: &gmpc_runtime::RunOutcome, out: &Path) -> bool {
    // A run refused or failed before its first row leaves any earlier results file alone.
    if outcome.trajectory.is_empty() {
        return false;
    }
    let table = match select(&outcome.trajectory, args.vars.as_deref()) {
        Ok(t) => t,
        Err(message) => {
            eprintln!("error: {message}");
            return true;
        }
    };
    let started = Instant::now();
    let result = match args.format {
        ResultFormat::Csv => table.write_csv(out),
        ResultFormat::Json => table.write_json(out),
    };
    match result {
        Err(e) => {
            eprintln!("error: {e}");
            true
        }
        Ok(()) => {
            if args.verbose {
                eprintln!(
                    "wrote {} rows x {} columns to {} in {:.3} s",
                    table.len(),
                    table.names().count() + 1,
                    out.display(),
                    started.elapsed().as_secs_f64()
                );
            }
            if outcome.error.is_some() {
                eprintln!(
                    "note: the {} rows up to t = {} are in {}",
                    outcome.trajectory.len(),
                    outcome.time,
                    out.display()
                );
            }
            false
        }
    }
}

/// The columns to write (a view, no copy): every variable and input except the derivatives,
/// or `vars`.
pub fn select<'t>(
    trajectory: &'t Trajectory,
    vars: Option<&[String]>,
) -> Result<TrajectoryView<'t>, String> {
    let names: Vec<&str> = match vars {
        Some(v) => v
            .iter()
            .map(|s| s.trim())
            .filter(|s| !s.is_empty())
            .collect(),
        None => trajectory
            .names()
            .iter()
            .map(String::as_str)
            .filter(|n| !n.starts_with('$'))
            .collect(),
    };
    trajectory.view(&names).map_err(|e| {
        format!(
            "{e}; the variables are: {}",
            trajectory
                .names()
                .iter()
                .filter(|n| !n.starts_with('$'))
                .cloned()
                .collect::<Vec<_>>()
                .join(", ")
        )
    })
}

pub fn run_diagnostic(e: &gmpc_runtime::RunError, fallback: gmpc_lang::Span) -> Diagnostic {
    let code = match e {
        gmpc_runtime::RunError::Unsupported { .. } => UNSUPPORTED_TASK,
        _ => RUN_FAILED,
    };
    let d = Diagnostic::error(code, e.span().unwrap_or(fallback), e.to_string());
    match e.hint() {
        Some(h) => d.with_hint(h),
        None => d,
    }
}

/// A bar over simulated time, on a terminal only.
fn progress_bar(end: f64) -> Option<indicatif::ProgressBar> {
    if !(std::io::stderr().is_terminal() && end.is_finite() && end > 0.0) {
        return None;
    }
    let bar = indicatif::ProgressBar::new(PROGRESS_STEPS as u64);
    if let Ok(style) = indicatif::ProgressStyle::with_template(&format!(
        "simulating to t = {end} [{{bar:40}}] {{percent}}% {{elapsed_precise}}"
    )) {
        bar.set_style(style);
    }
    Some(bar)
}
