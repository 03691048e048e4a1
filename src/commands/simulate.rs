//! `gmpc simulate FILE.gpm [--process NAME] [--out results.csv] [--format csv|json] [--vars a,b]`:
//! compiles a PROCESS, initialises it, runs its SCHEDULE and writes the results.
//!
//! The table has a `time` column first, then one column per variable by full dotted name
//! (states, algebraic variables, then the ASSIGNed inputs; derivatives `$x` only when `--vars`
//! asks for them), at the reporting grid and at every schedule event. The file is written
//! atomically; after a failure the rows up to the failure are written all the same and the error
//! (rendered like every diagnostic, with the schedule statement it happened in) says when.
//! Exit codes ([`super`]'s table): 0 success, 1 diagnostics or a failed run, 2 usage (an unknown
//! `--process` or `--vars` name) or IO (unreadable input, unwritable results or `--metrics`
//! file), 130/143 interrupted. A progress bar is drawn only when stderr is a terminal; a one-line
//! summary (steps, Jacobian evaluations, wall time) always goes to stderr. The CSV file of a
//! closed loop is written while the run goes on ([`streaming`]), renamed into place at the end.
//!
//! Ctrl-C (SIGINT) or SIGTERM stops the run at its next integrator step
//! ([`super::interrupt`]): the rows so far are written as after a failure (the last one at the
//! step the run stopped at), the report of a closed loop is printed, a line says where the run
//! stopped and where its rows are, and the exit code is 128 + the signal (130 for Ctrl-C). A
//! second signal aborts at once without results, deleting the unfinished file.

mod streaming;

use gmpc_lang::{Code, Diagnostic};
use gmpc_runtime::{CompiledDae, RunEvent, RunSettings, Trajectory, TrajectoryView};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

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
    /// Only these variables (full dotted names, comma-separated, `G.n(1,2)` one name; the
    /// option may be repeated), in this order.
    #[arg(long)]
    pub vars: Option<Vec<String>>,
    /// Closed loop: write control metrics (IAE, ISE, overshoot, settling time per set-point
    /// window; solver statistics) to this JSON file.
    #[arg(long)]
    pub metrics: Option<PathBuf>,
    /// Closed loop: write the MPC problem of sample K (0-based, per controller) to
    /// `qp_<controller>_<K>.json` (readable by `gmpc qp`).
    #[arg(long, value_name = "K")]
    pub dump_qp: Option<usize>,
    /// Print what hoisting did, the time split of a closed loop (per controller and part:
    /// linearise, discretise, solve, integrate; median, mean, 95th percentile, maximum, total)
    /// and where the wall time went (compile, hoisting, initialisation, samples, results
    /// file). Twice (`-vv`): also every sample's split.
    #[arg(short, long, action = clap::ArgAction::Count)]
    pub verbose: u8,
}

/// Runs `gmpc simulate`.
pub fn run(args: &SimulateArgs) -> ExitCode {
    let started = Instant::now();
    let cpu_at_start = SchedStat::now();
    let (lib, compiled, front) =
        match super::compile::compile_file_timed(&args.file, args.process.as_deref()) {
            Ok(x) => x,
            Err(code) => return code,
        };
    if args.verbose > 0 {
        eprintln!("{}", front.hoisting);
    }
    let mut settings = match RunSettings::from_procedure(&compiled.procedure) {
        Ok(s) => s,
        Err(e) => {
            super::compile::emit_human(&lib, &[run_diagnostic(&e, compiled.dae.span)]);
            return ExitCode::from(1);
        }
    };
    settings.simulation.interrupt = super::interrupt::flag();
    let out = output_path(args, &settings);
    let mut run = match execute(&lib, &compiled, &settings, args, Some(&out), &|| {}) {
        Ok(run) => run,
        Err(code) => return code,
    };
    let writing = Instant::now();
    let unwritten = write_results(args, &run.outcome, run.results.take(), &out) || run.unwritten;
    if args.verbose > 0 {
        let account = Account {
            front,
            run: &run.timing,
            results: writing.elapsed(),
            total: started.elapsed(),
            cpu: SchedStat::now()
                .zip(cpu_at_start)
                .map(|(end, start)| end.since(start)),
        };
        eprint!("{account}");
    }
    eprintln!("{}", summary(&compiled.dae.name, &run.outcome, run.wall));
    if let Some(signal) = super::interrupt::received() {
        super::interrupt::exit_code(signal)
    } else if unwritten {
        ExitCode::from(2)
    } else if run.failed {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    }
}

/// Wall time of the stages of [`execute`] (`-v`'s account).
#[derive(Clone, Copy, Debug, Default)]
pub struct RunTiming {
    /// Compiling the DAE for the runtime (tapes, sparsity).
    pub model: Duration,
    /// Configuring the controllers and preparing their linearisations.
    pub controllers: Duration,
    /// From the start of the run to the first controller sample (initialisation, the tasks
    /// before it); `None` without samples.
    pub before_samples: Option<Duration>,
    /// From the first sample's start to the last one's end.
    pub samples: Duration,
    /// Inside the samples: linearise, discretise and solve of every controller.
    pub in_controllers: Duration,
    /// The whole run (`run_with_hook`).
    pub run: Duration,
    /// Adding the controller columns to the trajectory.
    pub columns: Duration,
    /// The metrics table, `--metrics`, the time split.
    pub report: Duration,
}

/// Where the wall time of `gmpc simulate` went, one line per stage; the stages add up to the
/// total but for `other` (argument parsing, the summary lines, freeing memory).
struct Account<'a> {
    front: super::compile::Compiled,
    run: &'a RunTiming,
    results: Duration,
    total: Duration,
    /// The main thread's time on a CPU and waiting for one (Linux).
    cpu: Option<SchedStat>,
}

/// The scheduler's account of the calling thread (`/proc/thread-self/schedstat`, Linux): time
/// on a CPU and time runnable but waiting for one. Why: on a shared machine the wall time of a
/// run is its CPU time plus the wait, and the wait lands in whichever part was preempted (the
/// outliers that put a per-part mean above its median).
#[derive(Clone, Copy, Debug, PartialEq)]
struct SchedStat {
    on_cpu: Duration,
    waiting: Duration,
}

impl SchedStat {
    /// Now, when the kernel provides it.
    fn now() -> Option<Self> {
        let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
        Self::parse(&text)
    }

    /// `"<ns on a CPU> <ns waiting> <timeslices>"`.
    fn parse(text: &str) -> Option<Self> {
        let mut fields = text.split_whitespace().map(str::parse::<u64>);
        let on_cpu = fields.next()?.ok()?;
        let waiting = fields.next()?.ok()?;
        Some(Self {
            on_cpu: Duration::from_nanos(on_cpu),
            waiting: Duration::from_nanos(waiting),
        })
    }

    fn since(self, start: Self) -> Self {
        Self {
            on_cpu: self.on_cpu.saturating_sub(start.on_cpu),
            waiting: self.waiting.saturating_sub(start.waiting),
        }
    }
}

impl std::fmt::Display for Account<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let r = self.run;
        let mut lines: Vec<(&str, Duration)> = vec![
            ("read, parse, compile", self.front.compile),
            ("hoisting", self.front.hoist),
            ("runtime model", r.model),
            ("controller set-up", r.controllers),
        ];
        match r.before_samples {
            Some(before) => {
                let after = r.run.saturating_sub(before + r.samples);
                lines.extend([
                    ("run up to the first sample", before),
                    ("samples: controllers", r.in_controllers),
                    (
                        "samples: runner between them",
                        r.samples.saturating_sub(r.in_controllers),
                    ),
                    ("run after the last sample", after),
                    ("controller columns", r.columns),
                    ("metrics, time split", r.report),
                ]);
            }
            None => lines.push(("run", r.run)),
        }
        lines.push(("results file", self.results));
        let listed: Duration = lines.iter().map(|(_, d)| *d).sum();
        lines.push(("other", self.total.saturating_sub(listed)));
        writeln!(f, "wall time (s):")?;
        for (what, d) in lines {
            writeln!(f, "  {what:<30} {:>8.4}", d.as_secs_f64())?;
        }
        writeln!(f, "  {:<30} {:>8.4}", "total", self.total.as_secs_f64())?;
        if let Some(c) = self.cpu {
            writeln!(
                f,
                "  main thread: {:.4} s on a CPU, {:.4} s runnable but waiting for one",
                c.on_cpu.as_secs_f64(),
                c.waiting.as_secs_f64()
            )?;
        }
        Ok(())
    }
}

/// One run of a compiled PROCESS as `gmpc simulate` does it (also `gmpc study`'s runs).
pub struct Run {
    /// The rows (with the controller columns of a closed loop), up to the failure if any.
    pub outcome: gmpc_runtime::RunOutcome,
    /// Wall time of the integration and the controllers.
    pub wall: std::time::Duration,
    /// The run failed (its error is already rendered).
    pub failed: bool,
    /// The `--metrics` file was not written (an IO error, exit code 2).
    pub unwritten: bool,
    /// Where the time went.
    pub timing: RunTiming,
    /// The CSV results file written during the run, every row in it, being renamed into place
    /// (wait for it; dropping it leaves the rename to go on unchecked).
    pub results: Option<streaming::Streamed>,
}

/// Runs `compiled` with `settings`: controllers prepared from `args` (`--dump-qp`), progress
/// bar, the run, the rendered error of a failed run, and the closed-loop report (controller
/// columns, metrics table, `--metrics`, `-v`). With `results_to`, a closed loop writes its CSV
/// file (`args.vars`) during the run ([`Run::results`]). `report_turn` is called after the run,
/// before anything about it is printed (`gmpc study` prints the reports of schemes run
/// concurrently in order). `Err` is the exit code when the run cannot start (the model cannot
/// be compiled for the runtime, a CONTROLLER is invalid); its diagnostics are rendered.
pub fn execute(
    lib: &gmpc_compiler::Library,
    compiled: &gmpc_compiler::CompiledProcess,
    settings: &RunSettings,
    args: &SimulateArgs,
    results_to: Option<&Path>,
    report_turn: &dyn Fn(),
) -> Result<Run, ExitCode> {
    let emit = |diagnostics: &[Diagnostic]| super::compile::emit_human(lib, diagnostics);
    let mut timing = RunTiming::default();
    let mut stage = Instant::now();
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
    timing.model = stage.elapsed();
    stage = Instant::now();
    let mut bank = match crate::control::driver::prepare(compiled, args) {
        Ok(b) => b,
        Err(diagnostics) => {
            emit(&diagnostics);
            return Err(ExitCode::from(1));
        }
    };
    timing.controllers = stage.elapsed();
    if let Err(message) = check_vars(&model, bank.as_ref(), args.vars.as_deref()) {
        eprintln!("error: {message}");
        return Err(ExitCode::from(2));
    }
    let started = Instant::now();
    let planned = gmpc_runtime::planned_end(&compiled.procedure, settings);
    let bar = progress_bar(planned);
    let target = results_to
        .filter(|_| args.format == ResultFormat::Csv)
        .map(|path| streaming::Target {
            path: path.to_path_buf(),
            vars: args.vars.clone(),
        });
    let mut hooked = bank.as_mut().map(|b| streaming::Streaming::new(b, target));
    let hook = hooked
        .as_mut()
        .map(|h| h as &mut dyn gmpc_runtime::SampleHook);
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
    // The rows from the last sample on; the writer formats them, syncs and renames the file
    // while the report is made.
    let results = hooked.and_then(|h| h.finish(&outcome.trajectory));
    let wall = started.elapsed();
    report_turn();
    // An interrupted run is said so with its results ([`write_results`]), not as a diagnostic.
    if let Some(e) = outcome
        .error
        .as_ref()
        .filter(|e| e.interrupted_at().is_none())
    {
        emit(&[run_diagnostic(e, compiled.dae.span)]);
    }
    timing.run = wall;
    let failed = outcome.error.is_some();
    let mut unwritten = false;
    if let Some(bank) = &bank {
        if let Some((first, last)) = bank.sample_span() {
            timing.before_samples = Some(first.saturating_duration_since(started));
            timing.samples = last.saturating_duration_since(first);
            timing.in_controllers = crate::control::report::controller_time(&bank.controllers);
        }
        stage = Instant::now();
        let finished = crate::control::driver::finish(bank, &mut outcome, args);
        unwritten = finished.metrics_unwritten;
        timing.columns = finished.columns;
        timing.report = stage.elapsed().saturating_sub(finished.columns);
    }
    Ok(Run {
        outcome,
        wall,
        failed,
        unwritten,
        timing,
        results,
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

/// Write the rows (also those before a failure) unless there are none: wait for `streamed`
/// (the file written during the run) when given, else write the table now; true when they
/// could not be written (an IO error; or a `--vars` name, already refused before the run).
fn write_results(
    args: &SimulateArgs,
    outcome: &gmpc_runtime::RunOutcome,
    streamed: Option<streaming::Streamed>,
    out: &Path,
) -> bool {
    let started = Instant::now();
    let (result, columns) = match streamed {
        // Every row of a non-empty table.
        Some(s) => (s.finish.wait(), s.columns),
        // A run refused or failed before its first row leaves any earlier results file alone.
        None if outcome.trajectory.is_empty() => return false,
        None => {
            let table = match select(&outcome.trajectory, args.vars.as_deref()) {
                Ok(t) => t,
                Err(message) => {
                    eprintln!("error: {message}");
                    return true;
                }
            };
            let result = match args.format {
                ResultFormat::Csv => table.write_csv(out),
                ResultFormat::Json => table.write_json(out),
            };
            (result, table.names().count() + 1)
        }
    };
    match result {
        Err(e) => {
            eprintln!("error: {e}");
            true
        }
        Ok(()) => {
            if args.verbose > 0 {
                eprintln!(
                    "wrote {} rows x {} columns to {} in {:.3} s",
                    outcome.trajectory.len(),
                    columns,
                    out.display(),
                    started.elapsed().as_secs_f64()
                );
            }
            if let Some(e) = &outcome.error {
                eprintln!("{}", partial_results_note(e, outcome, out));
            }
            false
        }
    }
}

/// Where the rows of a failed or interrupted run are.
fn partial_results_note(
    error: &gmpc_runtime::RunError,
    outcome: &gmpc_runtime::RunOutcome,
    out: &Path,
) -> String {
    let rows = outcome.trajectory.len();
    let last = outcome
        .trajectory
        .times()
        .last()
        .copied()
        .unwrap_or(outcome.time);
    match error.interrupted_at() {
        Some(_) => format!(
            "interrupted by {} at t = {}: the {rows} rows up to t = {last} are in {}",
            super::interrupt::received().map_or_else(|| "a request".into(), super::interrupt::name),
            outcome.time,
            out.display()
        ),
        None => format!(
            "note: the {rows} rows up to t = {last} are in {}",
            out.display()
        ),
    }
}

/// The names of the columns to write: every variable and input of `names` except the
/// derivatives, or `vars`.
fn wanted<'n>(names: &'n [String], vars: Option<&'n [String]>) -> Vec<&'n str> {
    match vars {
        Some(v) => super::split_names(v),
        None => names
            .iter()
            .map(String::as_str)
            .filter(|n| !n.starts_with('$'))
            .collect(),
    }
}

/// `--vars` checked before the run (it would otherwise fail only when the results are
/// written): every name must be a column of the results, a variable or input of `model` or a
/// column of the controllers of `bank`.
fn check_vars(
    model: &CompiledDae<'_>,
    bank: Option<&crate::control::bank::ControllerBank>,
    vars: Option<&[String]>,
) -> Result<(), String> {
    use gmpc_runtime::SemiExplicitDae;
    let Some(vars) = vars else { return Ok(()) };
    let mut names: Vec<String> = (0..model.n_differential() + model.n_algebraic())
        .map(|i| model.variable_name(i))
        .collect();
    names.extend((0..model.n_inputs()).map(|i| model.input_name(i)));
    if let Some(b) = bank {
        names.extend(crate::control::report::controller_column_names(
            &b.controllers,
        ));
    }
    let wanted = wanted(&names, Some(vars));
    let Some(missing) = wanted.iter().find(|w| !names.iter().any(|n| n == *w)) else {
        return Ok(());
    };
    let element = format!("{missing}(");
    let hint = match names.iter().find(|n| n.starts_with(&element)) {
        Some(first) => format!("`{missing}` is an array: name its elements, e.g. {first}"),
        None => format!(
            "the variables are: {}",
            names
                .iter()
                .filter(|n| !n.starts_with('$'))
                .cloned()
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    Err(format!("--vars: no variable called {missing}; {hint}"))
}

/// [`select`]'s columns as indices into `names`; `None` when a wanted name is not there.
fn column_indices(names: &[String], vars: Option<&[String]>) -> Option<Vec<usize>> {
    wanted(names, vars)
        .iter()
        .map(|w| names.iter().position(|n| n == w))
        .collect()
}

/// The columns to write (a view, no copy): every variable and input except the derivatives,
/// or `vars`.
pub fn select<'t>(
    trajectory: &'t Trajectory,
    vars: Option<&[String]>,
) -> Result<TrajectoryView<'t>, String> {
    let names = wanted(trajectory.names(), vars);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedstat_parses_the_kernel_line_and_refuses_others() {
        let s = SchedStat::parse("274648609 328903438 92\n").unwrap();
        assert_eq!(s.on_cpu, Duration::from_nanos(274_648_609));
        assert_eq!(s.waiting, Duration::from_nanos(328_903_438));
        let later = SchedStat::parse("300000000 400000000 99").unwrap();
        let d = later.since(s);
        assert_eq!(d.on_cpu, Duration::from_nanos(25_351_391));
        assert_eq!(d.waiting, Duration::from_nanos(71_096_562));
        assert_eq!(SchedStat::parse(""), None);
        assert_eq!(SchedStat::parse("12 x 3"), None);
    }

    /// The value of the account line `what`.
    fn line(text: &str, what: &str) -> f64 {
        let l = text
            .lines()
            .find(|l| l.trim_start().starts_with(what))
            .unwrap_or_else(|| panic!("no {what} in {text}"));
        l.split_whitespace().last().unwrap().parse().unwrap()
    }

    #[test]
    fn the_account_adds_up_to_the_total() {
        let ms = Duration::from_millis;
        let front = crate::commands::compile::Compiled {
            compile: ms(10),
            hoist: ms(4),
            hoisting: crate::commands::compile::Hoisting {
                unknowns: 1,
                of: 2,
                blocks: 1,
                enabled: true,
            },
        };
        let run = RunTiming {
            model: ms(1),
            controllers: ms(3),
            before_samples: Some(ms(7)),
            samples: ms(1000),
            in_controllers: ms(450),
            run: ms(1020),
            columns: ms(12),
            report: ms(8),
        };
        let text = Account {
            front,
            run: &run,
            results: ms(100),
            total: ms(1200),
            cpu: None,
        }
        .to_string();
        assert_eq!(line(&text, "samples: controllers"), 0.45);
        assert_eq!(line(&text, "samples: runner between them"), 0.55);
        // 1020 − 7 − 1000 ms after the last sample.
        assert_eq!(line(&text, "run after the last sample"), 0.013);
        // 1200 − (10 + 4 + 1 + 3 + 1020 + 20 + 100) ms.
        assert_eq!(line(&text, "other"), 0.042);
        assert_eq!(line(&text, "total"), 1.2);
        assert!(!text.contains("main thread"));
        let open_loop = RunTiming {
            before_samples: None,
            ..run
        };
        let text = Account {
            front,
            run: &open_loop,
            results: ms(100),
            total: ms(1200),
            cpu: Some(SchedStat {
                on_cpu: ms(900),
                waiting: ms(300),
            }),
        }
        .to_string();
        assert_eq!(line(&text, "run "), 1.02);
        assert!(!text.contains("samples"), "{text}");
        assert!(
            text.contains("0.9000 s on a CPU, 0.3000 s runnable but waiting"),
            "{text}"
        );
    }
}
