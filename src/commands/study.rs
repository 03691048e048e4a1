//! `gmpc study FILE.gpm [--processes A,B,..] [--labels a,b,..] [--out DIR] [--until T] [--png]`:
//! runs several control schemes of one flowsheet on the same scenario and compares them — the
//! flash-separation study of the reference paper (cascaded PI vs SL-MPC vs linear MPC).
//!
//! Which PROCESSes (when `--processes` is not given): the file's last PROCESS (its scenario,
//! the default of `gmpc simulate`) and then every PROCESS with a CONTROLLER section, in file
//! order. Each runs in-process through `gmpc simulate`'s code path ([`simulate::execute`]), on
//! one reporting grid for all (`--interval`, default the smallest controller SAMPLE), cut at
//! `--until T` when given (every CONTINUE FOR clipped at T, the tasks after T dropped). The
//! schemes run concurrently, one per core ([`run_concurrently`]); their reports (metrics table,
//! errors, summary line) are printed in scheme order.
//!
//! Metrics are computed the same way for every scheme, from its trajectory: the controlled
//! variables are those of the schemes' CONTROLLERs; each scheme's set point of a controlled
//! variable is its controller's target column, else `--setpoint CV=VAR`, else the PI-like unit
//! `X` whose `X.PV` column equals the variable and which has an `X.SP` column (the stdlib PI
//! controller). Both are sampled on the grid `t_k = k·Δt` (the last row at `t_k`) and go
//! through the one metrics implementation ([`report::windows_after`]: IAE, ISE, overshoot,
//! settling per window of constant set point), the step of the first window measured from the
//! set point before the schedule's first RESET.
//!
//! Writes `DIR/<process>.csv` (time, the controlled variables, their set points, the figure
//! variables and the manipulated variables), `DIR/study.md` (the table, also printed),
//! `DIR/study.json` and one figure per `--figure NAME=VAR` (default: the paper's four, for
//! `examples/flash.gpm`; a default figure whose variable no scheme has is skipped with a note),
//! `DIR/NAME.svg` (`.png` with `--png`), the schemes overlaid.
//! Exit codes: 0 success; 1 a scheme failed (compile, run, missing variable: the others'
//! results are kept and the failed ones named); 2 usage or IO errors (unknown PROCESS, a
//! `--figure` variable no scheme has, unwritable DIR); 130/143 interrupted.

use super::simulate::{self, ResultFormat, SimulateArgs};
use crate::control::{config, report};
use gmpc_compiler::CompiledProcess;
use gmpc_compiler::flat::FlatTask;
use gmpc_lang::ast::{Item, ProcessSection};
use gmpc_runtime::{RunSettings, Trajectory};
use serde_json::{Value, json};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// The reference paper's four figures, for `examples/flash.gpm`: (file stem, variable).
const PAPER_FIGURES: [(&str, &str); 4] = [
    ("level", "F.Drum.level"),
    ("pressure", "F.Drum.P"),
    ("liquid_flow", "F.V2.W"),
    ("vapour_flow", "F.V1.W"),
];

/// Relative tolerance of "the same time" on the sampling grid.
const SAME: f64 = 1e-9;

/// Relative tolerance of "a PI unit's PV column equals the controlled variable" (both come out
/// of the same Newton solve, or PV is the variable divided by a unit parameter of 1).
const PV_SAME: f64 = 1e-8;

/// Arguments of `gmpc study`.
#[derive(clap::Args)]
pub struct StudyArgs {
    /// The `.gpm` file.
    pub file: PathBuf,
    /// The PROCESSes to compare, comma-separated (default: the last PROCESS, then every
    /// PROCESS with a CONTROLLER, in file order).
    #[arg(long, value_delimiter = ',')]
    pub processes: Option<Vec<String>>,
    /// Legend and table labels, in the order of the PROCESSes (default: the PROCESS names).
    #[arg(long, value_delimiter = ',')]
    pub labels: Option<Vec<String>>,
    /// The output directory (created if missing).
    #[arg(long, default_value = "study")]
    pub out: PathBuf,
    /// Cut every run at time T [s] (a quick, partial study).
    #[arg(long, value_name = "T")]
    pub until: Option<f64>,
    /// The common reporting and metrics grid [s] (default: the smallest controller SAMPLE).
    #[arg(long, value_name = "DT")]
    pub interval: Option<f64>,
    /// Figures as PNG instead of SVG.
    #[arg(long)]
    pub png: bool,
    /// The set point of a controlled variable in schemes without a CONTROLLER for it
    /// (repeatable; default: found from the PI unit whose PV is the variable).
    #[arg(long = "setpoint", value_name = "CV=VAR")]
    pub setpoints: Vec<String>,
    /// A figure `DIR/NAME.svg` of variable VAR (repeatable; default: level, pressure,
    /// liquid_flow, vapour_flow of examples/flash.gpm).
    #[arg(long = "figure", value_name = "NAME=VAR")]
    pub figures: Vec<String>,
}

/// One scheme: a PROCESS run under a label.
struct Scheme {
    label: String,
    process: String,
    csv: PathBuf,
    /// The columns written to `csv`.
    columns: Vec<String>,
    /// Set after a compile, run or metrics failure (the scheme keeps its partial CSV).
    error: Option<String>,
    t_end: f64,
    wall: f64,
    metrics: Vec<CvMetrics>,
}

/// The metrics of one controlled variable in one scheme.
struct CvMetrics {
    name: String,
    setpoint: String,
    windows: Vec<report::WindowMetrics>,
}

/// How a scheme gets the set point of a controlled variable.
struct Setpoint {
    column: String,
    /// The set point before the schedule's first RESET (`None`: unknown).
    initial: Option<f64>,
}

/// A compiled scheme with what the study needs from its CONTROLLERs.
struct Compiled {
    lib: gmpc_compiler::Library,
    process: CompiledProcess,
    configs: Vec<config::ControllerConfig>,
}

/// Runs `gmpc study`.
pub fn run(args: &StudyArgs) -> ExitCode {
    match study(args) {
        Ok(code) => code,
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::from(2)
        }
    }
}

/// What the command line asks for, checked.
struct Plan {
    processes: Vec<String>,
    labels: Vec<String>,
    setpoints: Vec<(String, String)>,
    figures: Vec<(String, String)>,
}

/// Checks the options and chooses the PROCESSes and labels; `Err` is a usage error.
fn plan(args: &StudyArgs) -> Result<Plan, String> {
    for (option, value) in [("--until", args.until), ("--interval", args.interval)] {
        if let Some(t) = value
            && !(t > 0.0 && t.is_finite())
        {
            return Err(format!("{option} {t}: expected a positive time"));
        }
    }
    let setpoints = pairs(&args.setpoints, "--setpoint", "CV=VAR")?;
    let figures = if args.figures.is_empty() {
        PAPER_FIGURES
            .iter()
            .map(|(n, v)| (n.to_string(), v.to_string()))
            .collect()
    } else {
        pairs(&args.figures, "--figure", "NAME=VAR")?
    };
    let lib = super::compile::load_library(&args.file)?;
    let processes = match &args.processes {
        Some(p) => {
            check_processes(&lib, p, &args.file)?;
            p.clone()
        }
        None => default_processes(&lib),
    };
    if processes.is_empty() {
        return Err(format!("{}: no PROCESS to study", args.file.display()));
    }
    let labels = match &args.labels {
        Some(l) if l.len() != processes.len() => {
            return Err(format!(
                "--labels has {} entries for {} PROCESSes ({})",
                l.len(),
                processes.len(),
                processes.join(", ")
            ));
        }
        Some(l) => l.clone(),
        None => processes.clone(),
    };
    for (i, name) in processes.iter().enumerate() {
        if processes[..i].contains(name) {
            return Err(format!("PROCESS {name} is listed twice"));
        }
        if labels[..i].contains(&labels[i]) {
            return Err(format!("label {} is used twice", labels[i]));
        }
    }
    Ok(Plan {
        processes,
        labels,
        setpoints,
        figures,
    })
}

/// Compiles every scheme's PROCESS (`None`, and the scheme's error set, when it fails).
fn compile_all(file: &Path, schemes: &mut [Scheme]) -> Vec<Option<Compiled>> {
    schemes
        .iter_mut()
        .map(
            |s| match super::compile::compile_file(file, Some(&s.process)) {
                Ok((lib, process)) => {
                    let (configs, _) =
                        config::configure(&process.dae, &process.procedure.controllers);
                    Some(Compiled {
                        lib,
                        process,
                        configs,
                    })
                }
                Err(_) => {
                    s.error = Some("the PROCESS does not compile (diagnostics above)".into());
                    None
                }
            },
        )
        .collect()
}

/// The study; `Err` is a usage or IO error (exit 2).
fn study(args: &StudyArgs) -> Result<ExitCode, String> {
    let plan = plan(args)?;
    prepare_dir(&args.out)?;
    let mut schemes: Vec<Scheme> = plan
        .processes
        .iter()
        .zip(&plan.labels)
        .map(|(p, l)| Scheme {
            label: l.clone(),
            process: p.clone(),
            csv: args.out.join(format!("{p}.csv")),
            columns: Vec::new(),
            error: None,
            t_end: 0.0,
            wall: 0.0,
            metrics: Vec::new(),
        })
        .collect();
    let mut compiled = compile_all(&args.file, &mut schemes);
    if compiled.iter().all(Option::is_none) {
        eprintln!(
            "error: none of the PROCESSes compiles ({})",
            plan.processes.join(", ")
        );
        return Ok(ExitCode::from(1));
    }
    let cvs = controlled_variables(compiled.iter().flatten(), &plan.setpoints);
    if cvs.is_empty() {
        return Err(
            "no controlled variables: none of the PROCESSes has a CONTROLLER and no --setpoint is given"
                .into(),
        );
    }
    let dt = match args.interval {
        Some(dt) => dt,
        None => default_interval(compiled.iter().flatten())?,
    };
    let units: Vec<String> = plan
        .figures
        .iter()
        .map(|(_, var)| {
            compiled
                .iter()
                .flatten()
                .find_map(|c| c.process.dae.vars.iter().find(|v| &v.name == var))
                .and_then(|v| v.unit.clone())
                .filter(|u| u != "1")
                .unwrap_or_else(|| "-".into())
        })
        .collect();
    let jobs: Vec<(usize, &mut Scheme, &mut Compiled)> = schemes
        .iter_mut()
        .zip(&mut compiled)
        .enumerate()
        .filter_map(|(i, (s, c))| c.as_mut().map(|c| (i, s, c)))
        .collect();
    let turns = Turns::new(jobs.len());
    run_concurrently(jobs.into_iter().enumerate().collect(), |(k, (_, s, c))| {
        run_scheme(s, c, args, dt, &cvs, &plan, &|| turns.wait_for_earlier(k));
        turns.done(k);
    });

    let table = table(args, dt, &cvs, &schemes);
    write(&args.out.join("study.md"), table.as_bytes())?;
    let text =
        serde_json::to_string_pretty(&study_json(args, dt, &schemes)).map_err(|e| e.to_string())?;
    write(&args.out.join("study.json"), text.as_bytes())?;
    let figures = draw_figures(args, &plan.figures, &units, &schemes);
    print!("{table}");
    for s in schemes.iter().filter(|s| s.error.is_some()) {
        eprintln!(
            "error: scheme {} (PROCESS {}) failed: {}",
            s.label,
            s.process,
            s.error.as_deref().unwrap_or_default()
        );
    }
    Ok(match figures {
        _ if super::interrupt::received().is_some() => {
            super::interrupt::received().map_or(ExitCode::from(1), super::interrupt::exit_code)
        }
        Err(2) => ExitCode::from(2),
        Err(_) => ExitCode::from(1),
        Ok(()) if schemes.iter().any(|s| s.error.is_some()) => ExitCode::from(1),
        Ok(()) => ExitCode::SUCCESS,
    })
}

/// The order in which schemes run concurrently print their reports: job `k` waits until every
/// earlier job is done. No deadlock: jobs are taken in order, so the earliest unfinished one
/// never waits.
struct Turns {
    done: std::sync::Mutex<Vec<bool>>,
    changed: std::sync::Condvar,
}

impl Turns {
    fn new(jobs: usize) -> Self {
        Self {
            done: std::sync::Mutex::new(vec![false; jobs]),
            changed: std::sync::Condvar::new(),
        }
    }

    fn wait_for_earlier(&self, k: usize) {
        let mut done = self
            .done
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        while !done[..k].iter().all(|&d| d) {
            done = self
                .changed
                .wait(done)
                .unwrap_or_else(std::sync::PoisonError::into_inner);
        }
    }

    fn done(&self, k: usize) {
        let mut done = self
            .done
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        done[k] = true;
        self.changed.notify_all();
    }
}

/// Run `job` on every item, on as many threads as the machine has cores (at most one per
/// item), each taking the next item when done. Why: the schemes are independent single-threaded
/// runs (their own compiled model and controllers), so on two cores the study takes about as
/// long as its longest runs instead of their sum; each scheme's results are its own, whatever
/// the order they finish in.
fn run_concurrently<T: Send>(items: Vec<T>, job: impl Fn(T) + Sync) {
    let threads = std::thread::available_parallelism()
        .map_or(1, std::num::NonZeroUsize::get)
        .min(items.len());
    if threads <= 1 {
        items.into_iter().for_each(job);
        return;
    }
    let queue = std::sync::Mutex::new(items.into_iter());
    let next = || queue.lock().ok().and_then(|mut q| q.next());
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| {
                while let Some(item) = next() {
                    job(item);
                }
            });
        }
    });
}

/// One figure per (name, variable), the schemes that ran and have the variable overlaid;
/// `Err` is the worst exit code of the figures that failed (reported on stderr).
fn draw_figures(
    args: &StudyArgs,
    figures: &[(String, String)],
    units: &[String],
    schemes: &[Scheme],
) -> Result<(), u8> {
    let ext = if args.png { "png" } else { "svg" };
    let mut worst = 0;
    for ((name, var), unit) in figures.iter().zip(units) {
        let files: Vec<(String, PathBuf)> = schemes
            .iter()
            .filter(|s| s.error.is_none() && s.columns.contains(var))
            .map(|s| (s.label.clone(), s.csv.clone()))
            .collect();
        if files.is_empty() {
            if args.figures.is_empty() {
                // The default figures are `examples/flash.gpm`'s: not an error elsewhere.
                eprintln!("note: figure {name} skipped: no scheme has a variable {var}");
            } else if schemes.iter().any(|s| s.error.is_none()) {
                eprintln!(
                    "error: figure {name}: no scheme has a variable {var} (--figure NAME=VAR)"
                );
                worst = worst.max(2);
            }
            continue;
        }
        let out = args.out.join(format!("{name}.{ext}"));
        let units = [unit.clone()];
        if let Err((code, message)) =
            super::plot::overlay(&files, std::slice::from_ref(var), &units, &out)
        {
            eprintln!("error: figure {name}: {message}");
            worst = worst.max(code);
        }
    }
    if worst == 0 { Ok(()) } else { Err(worst) }
}

/// `A=B` pairs of a repeatable option.
fn pairs(items: &[String], option: &str, form: &str) -> Result<Vec<(String, String)>, String> {
    items
        .iter()
        .map(|item| match item.split_once('=') {
            Some((a, b)) if !a.trim().is_empty() && !b.trim().is_empty() => {
                Ok((a.trim().to_owned(), b.trim().to_owned()))
            }
            _ => Err(format!("{option} {item}: expected {form}")),
        })
        .collect()
}

/// The PROCESSes of the study's own file (not of the files it USEs): (name, has a CONTROLLER).
fn file_processes(lib: &gmpc_compiler::Library) -> Vec<(String, bool)> {
    lib.files()
        .first()
        .map(|f| {
            f.items
                .iter()
                .filter_map(|item| match item {
                    Item::Process(p) => Some((
                        p.name.name.clone(),
                        p.sections
                            .iter()
                            .any(|s| matches!(s, ProcessSection::Controller(_))),
                    )),
                    _ => None,
                })
                .collect()
        })
        .unwrap_or_default()
}

/// The last PROCESS, then every PROCESS with a CONTROLLER, in file order.
fn default_processes(lib: &gmpc_compiler::Library) -> Vec<String> {
    let all = file_processes(lib);
    let mut out: Vec<String> = all.last().map(|(n, _)| n.clone()).into_iter().collect();
    for (name, controlled) in &all {
        if *controlled && !out.contains(name) {
            out.push(name.clone());
        }
    }
    out
}

fn check_processes(
    lib: &gmpc_compiler::Library,
    wanted: &[String],
    file: &Path,
) -> Result<(), String> {
    let all = file_processes(lib);
    for w in wanted {
        if !all.iter().any(|(n, _)| n == w) {
            return Err(format!(
                "no PROCESS {w} in {}; its PROCESSes are: {}",
                file.display(),
                all.iter()
                    .map(|(n, _)| n.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
    }
    Ok(())
}

/// Creates `dir` and checks that a file can be written in it, before any run.
fn prepare_dir(dir: &Path) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let probe = dir.join(".gmpc-study-probe");
    std::fs::write(&probe, b"")
        .and_then(|()| std::fs::remove_file(&probe))
        .map_err(|e| format!("cannot write in {}: {e}", dir.display()))
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), String> {
    gmpc_runtime::write_atomic(path, bytes).map_err(|e| format!("{}: {e}", path.display()))
}

/// The controlled variables of every scheme's CONTROLLERs, then the `--setpoint` ones, each once.
fn controlled_variables<'a>(
    compiled: impl Iterator<Item = &'a Compiled>,
    setpoints: &[(String, String)],
) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for c in compiled {
        for cv in c.configs.iter().flat_map(|k| &k.controlled) {
            if !out.contains(&cv.name) {
                out.push(cv.name.clone());
            }
        }
    }
    for (cv, _) in setpoints {
        if !out.contains(cv) {
            out.push(cv.clone());
        }
    }
    out
}

/// The smallest controller SAMPLE, else the smallest reporting interval.
fn default_interval<'a>(
    compiled: impl Iterator<Item = &'a Compiled> + Clone,
) -> Result<f64, String> {
    let sample = compiled
        .clone()
        .flat_map(|c| c.configs.iter().map(|k| k.sample))
        .fold(f64::INFINITY, f64::min);
    if sample.is_finite() {
        return Ok(sample);
    }
    let reporting = compiled
        .filter_map(|c| RunSettings::from_procedure(&c.process.procedure).ok())
        .map(|s| s.reporting_interval)
        .fold(f64::INFINITY, f64::min);
    if reporting.is_finite() {
        Ok(reporting)
    } else {
        Err("no reporting interval: pass --interval".into())
    }
}

/// `task` cut at `until` on the clock `now`: CONTINUE FOR clipped, tasks at or after `until`
/// dropped (`None`). A CONTINUE UNTIL before `until` cannot be cut (its end is only known by
/// running it).
fn cut(task: &FlatTask, now: &mut f64, until: f64) -> Result<Option<FlatTask>, String> {
    if *now >= until {
        return Ok(None);
    }
    Ok(Some(match task {
        FlatTask::Sequence(ts) => {
            let mut kept = Vec::with_capacity(ts.len());
            for t in ts {
                match cut(t, now, until)? {
                    Some(k) => kept.push(k),
                    None => break,
                }
            }
            FlatTask::Sequence(kept)
        }
        FlatTask::ContinueFor(d, span) => {
            let d = d.max(0.0).min(until - *now);
            *now += d;
            FlatTask::ContinueFor(d, *span)
        }
        FlatTask::ContinueUntil(..) => {
            return Err(format!(
                "--until {until}: the schedule reaches a CONTINUE UNTIL at t = {now}, which cannot be cut"
            ));
        }
        other => other.clone(),
    }))
}

/// The scheme's run settings on the study's grid, its schedule cut at `--until`.
fn run_settings(c: &mut Compiled, args: &StudyArgs, dt: f64) -> Result<RunSettings, String> {
    let procedure = &mut c.process.procedure;
    let mut settings = RunSettings::from_procedure(procedure).map_err(|e| e.to_string())?;
    settings.reporting_interval = dt;
    settings.simulation.interrupt = super::interrupt::flag();
    if let Some(until) = args.until {
        settings.end_time = settings.end_time.min(until);
        if let Some(schedule) = &procedure.schedule {
            procedure.schedule = cut(schedule, &mut 0.0, until)?;
        }
    }
    Ok(settings)
}

/// Runs the scheme, writes its CSV and computes its metrics; every failure is recorded in
/// `s.error` (the rows up to a failed run's end are written all the same).
fn run_scheme(
    s: &mut Scheme,
    c: &mut Compiled,
    args: &StudyArgs,
    dt: f64,
    cvs: &[String],
    plan: &Plan,
    report_turn: &dyn Fn(),
) {
    let settings = match run_settings(c, args, dt) {
        Ok(settings) => settings,
        Err(e) => {
            s.error = Some(e);
            return;
        }
    };
    let sim_args = SimulateArgs {
        file: args.file.clone(),
        process: Some(s.process.clone()),
        out: None,
        format: ResultFormat::Csv,
        vars: None,
        metrics: None,
        dump_qp: None,
        verbose: 0,
    };
    let Ok(run) = simulate::execute(&c.lib, &c.process, &settings, &sim_args, None, report_turn)
    else {
        s.error = Some("the run could not start (diagnostics above)".into());
        return;
    };
    eprintln!(
        "{}",
        simulate::summary(&c.process.dae.name, &run.outcome, run.wall)
    );
    s.t_end = run.outcome.time;
    s.wall = run.wall.as_secs_f64();
    if let Some(e) = &run.outcome.error {
        s.error = Some(match (e.interrupted_at(), super::interrupt::received()) {
            (Some(t), Some(signal)) => {
                format!(
                    "interrupted by {} at t = {t}",
                    super::interrupt::name(signal)
                )
            }
            _ => format!("t = {}: {e}", run.outcome.time),
        });
    }
    let tr = &run.outcome.trajectory;
    let sources: Result<Vec<Setpoint>, String> = cvs
        .iter()
        .map(|cv| setpoint_of(cv, &c.configs, &plan.setpoints, tr))
        .collect();
    let sources = sources.unwrap_or_else(|e| {
        s.error.get_or_insert(e);
        Vec::new()
    });
    let manipulated = c.configs.iter().flat_map(|k| &k.manipulated);
    let wanted = cvs
        .iter()
        .chain(sources.iter().map(|p| &p.column))
        .chain(plan.figures.iter().map(|(_, v)| v))
        .chain(manipulated.map(|m| &m.name));
    for name in wanted {
        if !s.columns.contains(name) && tr.column_index(name).is_some() {
            s.columns.push(name.clone());
        }
    }
    if !tr.is_empty() {
        let written = simulate::select(tr, Some(&s.columns))
            .and_then(|table| table.write_csv(&s.csv).map_err(|e| e.to_string()));
        if let Err(e) = written {
            s.error.get_or_insert(format!("{}: {e}", s.csv.display()));
        }
    }
    if s.error.is_some() {
        return;
    }
    for (cv, sp) in cvs.iter().zip(&sources) {
        match sampled(tr, cv, &sp.column, dt) {
            Ok(samples) => s.metrics.push(CvMetrics {
                name: cv.clone(),
                setpoint: sp.column.clone(),
                windows: report::windows_after(&samples, dt, sp.initial),
            }),
            Err(e) => {
                s.error = Some(e);
                return;
            }
        }
    }
}

/// Where the scheme gets the set point of `cv` (see the module docs).
fn setpoint_of(
    cv: &str,
    configs: &[config::ControllerConfig],
    given: &[(String, String)],
    tr: &Trajectory,
) -> Result<Setpoint, String> {
    for k in configs {
        if let Some(c) = k.controlled.iter().find(|c| c.name == cv) {
            return Ok(Setpoint {
                column: format!("{}.{cv}.target", k.name),
                initial: Some(c.target),
            });
        }
    }
    let first = |column: &str| {
        tr.column_index(column)
            .filter(|_| !tr.is_empty())
            .map(|i| tr.row(0)[i])
    };
    if let Some((_, var)) = given.iter().find(|(c, _)| c == cv) {
        if tr.column_index(var).is_none() {
            return Err(format!("--setpoint {cv}={var}: no variable {var}"));
        }
        return Ok(Setpoint {
            column: var.clone(),
            initial: first(var),
        });
    }
    let y = tr
        .column(cv)
        .ok_or_else(|| format!("no controlled variable {cv}"))?;
    let same = |a: f64, b: f64| (a - b).abs() <= PV_SAME * (1.0 + a.abs().max(b.abs()));
    let found: Vec<String> = tr
        .names()
        .iter()
        .filter_map(|n| n.strip_suffix(".PV"))
        .filter(|unit| tr.column_index(&format!("{unit}.SP")).is_some())
        .filter(|unit| {
            tr.column(&format!("{unit}.PV"))
                .is_some_and(|pv| pv.iter().zip(&y).all(|(&a, &b)| same(a, b)))
        })
        .map(|unit| format!("{unit}.SP"))
        .collect();
    match found.as_slice() {
        [column] => Ok(Setpoint {
            column: column.clone(),
            initial: first(column),
        }),
        [] => Err(format!(
            "no set point of {cv}: no CONTROLLER of it and no unit X with X.PV = {cv} and X.SP; pass --setpoint {cv}=VAR"
        )),
        many => Err(format!(
            "the set point of {cv} is ambiguous ({}); pass --setpoint {cv}=VAR",
            many.join(", ")
        )),
    }
}

/// The samples of `cv` and its set point `target` on `t_k = k·dt` for every full interval of
/// the run: the last row at `t_k` (the value after the events there), the variable linearly
/// interpolated when no row falls on `t_k`. Samples before the set point is known (NaN: a
/// controller before its first sample) are left out.
fn sampled(
    tr: &Trajectory,
    cv: &str,
    target: &str,
    dt: f64,
) -> Result<Vec<report::Measurement>, String> {
    let (iy, ir) = match (tr.column_index(cv), tr.column_index(target)) {
        (Some(a), Some(b)) => (a, b),
        (None, _) => return Err(format!("no variable {cv}")),
        (_, None) => return Err(format!("no variable {target}")),
    };
    let times = tr.times();
    let Some(&t_last) = times.last() else {
        return Ok(Vec::new());
    };
    let near = |t: f64| SAME * t.abs().max(1.0);
    let mut out = Vec::new();
    let mut i = 0;
    for k in 0.. {
        let t = k as f64 * dt;
        if t + dt > t_last + near(t_last) {
            break;
        }
        while i + 1 < times.len() && times[i + 1] <= t + near(t) {
            i += 1;
        }
        let row = tr.row(i);
        let y = if (times[i] - t).abs() <= near(t) || i + 1 == times.len() {
            row[iy]
        } else {
            let next = tr.row(i + 1);
            let w = (t - times[i]) / (times[i + 1] - times[i]);
            row[iy] + w * (next[iy] - row[iy])
        };
        let r = row[ir];
        if r.is_nan() {
            continue;
        }
        out.push(report::Measurement {
            time: t,
            target: r,
            output: y,
        });
    }
    Ok(out)
}

/// The whole run's metrics: IAE and ISE summed, the largest overshoot, the longest settling
/// time (`None` when a window never settles).
fn total(windows: &[report::WindowMetrics]) -> (f64, f64, f64, Option<f64>) {
    let settling = windows
        .iter()
        .try_fold(0.0_f64, |acc, w| w.settling_time.map(|s| acc.max(s)));
    (
        windows.iter().map(|w| w.iae).sum(),
        windows.iter().map(|w| w.ise).sum(),
        windows.iter().map(|w| w.overshoot).fold(0.0, f64::max),
        settling,
    )
}

/// A time of the grid without the round-off of `k·Δt` (to the microsecond).
fn grid_time(t: f64) -> f64 {
    (t * 1e6).round() / 1e6
}

fn settle(s: Option<f64>) -> String {
    s.map_or_else(|| "never".into(), |v| format!("{v:.2}"))
}

/// The comparison table (Markdown): per controlled variable, per scheme, per window and total.
fn table(args: &StudyArgs, dt: f64, cvs: &[String], schemes: &[Scheme]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Study of {}\n", args.file.display());
    let _ = writeln!(
        s,
        "Metrics on the grid Δt = {dt} s{}; IAE = Σ|y−r|Δt, ISE = Σ(y−r)²Δt per window of constant \
         set point r; overshoot past r in the direction of the step; settling: from the window's \
         start into the 2 % band for good.\n",
        args.until.map_or_else(String::new, |t| format!(
            ", runs cut at t = {t} s (--until)"
        ))
    );
    let _ = writeln!(
        s,
        "| scheme | PROCESS | reached t [s] | wall [s] | status |"
    );
    let _ = writeln!(s, "|---|---|---:|---:|---|");
    for sc in schemes {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.2} | {} |",
            sc.label,
            sc.process,
            sc.t_end,
            sc.wall,
            sc.error.as_deref().map_or_else(
                || "ok".to_string(),
                |e| format!("FAILED: {}", e.replace('\n', " "))
            )
        );
    }
    for cv in cvs {
        let _ = writeln!(s, "\n## {cv}\n");
        let _ = writeln!(
            s,
            "| scheme | window [s] | set point | IAE | ISE | max overshoot | settling [s] |"
        );
        let _ = writeln!(s, "|---|---|---:|---:|---:|---:|---:|");
        for sc in schemes {
            let Some(m) = sc.metrics.iter().find(|m| &m.name == cv) else {
                continue;
            };
            for w in &m.windows {
                let _ = writeln!(
                    s,
                    "| {} | {}–{} | {} | {:.6e} | {:.6e} | {:.6e} | {} |",
                    sc.label,
                    grid_time(w.start),
                    grid_time(w.end),
                    w.target,
                    w.iae,
                    w.ise,
                    w.overshoot,
                    settle(w.settling_time)
                );
            }
            let (iae, ise, over, settling) = total(&m.windows);
            let _ = writeln!(
                s,
                "| {} | total | | {iae:.6e} | {ise:.6e} | {over:.6e} | {} |",
                sc.label,
                settle(settling)
            );
        }
    }
    s
}

fn study_json(args: &StudyArgs, dt: f64, schemes: &[Scheme]) -> Value {
    let schemes: Vec<Value> = schemes
        .iter()
        .map(|sc| {
            let cvs: Vec<Value> = sc
                .metrics
                .iter()
                .map(|m| {
                    let windows: Vec<Value> = m
                        .windows
                        .iter()
                        .map(|w| {
                            json!({"start": w.start, "end": w.end, "target": w.target,
                                   "iae": w.iae, "ise": w.ise, "max_overshoot": w.overshoot,
                                   "settling_time": w.settling_time})
                        })
                        .collect();
                    let (iae, ise, over, settling) = total(&m.windows);
                    json!({"name": m.name, "setpoint": m.setpoint, "windows": windows,
                           "total": {"iae": iae, "ise": ise, "max_overshoot": over,
                                     "settling_time": settling}})
                })
                .collect();
            json!({"label": sc.label, "process": sc.process, "csv": sc.csv,
                   "status": if sc.error.is_some() { "failed" } else { "ok" },
                   "error": sc.error, "t_end": sc.t_end, "wall_s": sc.wall,
                   "controlled": cvs})
        })
        .collect();
    json!({"file": args.file, "until": args.until, "interval": dt, "schemes": schemes})
}

#[cfg(test)]
mod tests {
    use super::*;
    use gmpc_lang::{FileId, Span};

    #[test]
    fn concurrent_jobs_all_run_and_report_in_order() {
        // Earlier jobs take longer, so later ones reach their report first and must wait.
        let jobs: Vec<usize> = (0..6).collect();
        let turns = Turns::new(jobs.len());
        let log = std::sync::Mutex::new(Vec::new());
        let threads = std::sync::Mutex::new(std::collections::HashSet::new());
        run_concurrently(jobs, |k| {
            threads.lock().unwrap().insert(std::thread::current().id());
            std::thread::sleep(std::time::Duration::from_millis(5 * (6 - k as u64)));
            turns.wait_for_earlier(k);
            log.lock().unwrap().push(k);
            turns.done(k);
        });
        assert_eq!(log.into_inner().unwrap(), (0..6).collect::<Vec<_>>());
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        assert_eq!(threads.into_inner().unwrap().len() > 1, cores > 1);
    }

    fn span() -> Span {
        Span::new(FileId(0), 0, 0)
    }

    #[test]
    fn cut_clips_the_continue_at_until_and_drops_what_follows() {
        let stop = FlatTask::Stop(span());
        let schedule = FlatTask::Sequence(vec![
            FlatTask::ContinueFor(100.0, span()),
            FlatTask::Message("a".into(), span()),
            FlatTask::ContinueFor(100.0, span()),
            stop.clone(),
        ]);
        let cut_at = |until| cut(&schedule, &mut 0.0, until).unwrap();
        assert_eq!(
            cut_at(36.0),
            Some(FlatTask::Sequence(vec![FlatTask::ContinueFor(
                36.0,
                span()
            )]))
        );
        let FlatTask::Sequence(kept) = cut_at(150.0).unwrap() else {
            panic!("not a sequence")
        };
        assert_eq!(kept.len(), 3);
        assert_eq!(kept[2], FlatTask::ContinueFor(50.0, span()));
        assert_eq!(cut_at(1000.0), Some(schedule.clone()));
        let until = FlatTask::Sequence(vec![
            FlatTask::ContinueFor(1.0, span()),
            FlatTask::ContinueUntil(gmpc_compiler::expr::CondId(0), span()),
        ]);
        assert!(cut(&until, &mut 0.0, 5.0).unwrap_err().contains("t = 1"));
        assert_eq!(
            cut(&until, &mut 0.0, 1.0).unwrap(),
            Some(FlatTask::Sequence(vec![FlatTask::ContinueFor(1.0, span())]))
        );
    }

    #[test]
    fn sampling_takes_the_last_row_at_each_grid_time_and_interpolates_between_rows() {
        let mut tr = Trajectory::new(vec!["y".into(), "r".into()]);
        for (t, y, r) in [
            (0.0, 0.0, 1.0),
            (0.0, 0.0, 2.0), // an event at t = 0: the set point after it counts
            (0.1, 1.0, 2.0),
            (0.4, 4.0, 2.0), // no row at 0.2 and 0.3: y interpolated, r held
            (0.5, 5.0, 3.0),
        ] {
            tr.push(t, &[y, r]);
        }
        let m = sampled(&tr, "y", "r", 0.1).unwrap();
        let got: Vec<(f64, f64)> = m.iter().map(|m| (m.output, m.target)).collect();
        let want = [(0.0, 2.0), (1.0, 2.0), (2.0, 2.0), (3.0, 2.0), (4.0, 2.0)];
        assert_eq!(got.len(), want.len());
        for ((y, r), (wy, wr)) in got.iter().zip(want) {
            assert!((y - wy).abs() < 1e-12 && *r == wr, "{got:?}");
        }
        assert!(
            sampled(&tr, "z", "r", 0.1)
                .unwrap_err()
                .contains("no variable z")
        );
    }
}
