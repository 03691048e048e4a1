//! `gmpc linearize FILE.gpm --inputs a,b --outputs c,d [--process NAME] [--at-time t]
//! [--all-states] [--out lin.json]`: the state-space model `δx' = A δx + B δu + xdot`,
//! `δy = C δx + D δu` of a PROCESS at its consistent initial point or at a time of its run.
//!
//! Why here and not in a library crate: the numbers come from the compiler's prepared
//! [`Linearizer`] and the point from the runtime (its initialisation, incl. STEADY_STATE, or a
//! run of the schedule up to `--at-time`); this module only joins the two, names everything by
//! its full dotted name, and writes the JSON (atomically) or a readable summary. The model and
//! its JSON come from `gmpc_runtime::linearise`, which also runs the `LINEARISE` schedule task
//! of `gmpc simulate`, so both write the same document.
//!
//! The point at `--at-time t` is reached open loop: the schedule runs with its RESETs of
//! ASSIGNed variables (also those exactly at `t`) and its CONTINUE FOR durations cut at `t`;
//! LINEARISE, ACTIVATE/DEACTIVATE, controller-target RESETs and MESSAGEs are skipped, a
//! CONTINUE UNTIL or STOP before `t` is an error (`E420`), and past the schedule's end the run
//! continues with the last inputs. Errors are coded diagnostics: usage errors (exit 2) `E301`
//! input not ASSIGNed, `E302` unknown name (with a did-you-mean), `E420` `--at-time` not
//! reachable, an unwritable `--out`; model errors (exit 1) `E304` output without state, `E306`
//! input derivative, `E308` singular `[F_x' F_z]`, and the compiler's and runtime's own codes.

// Diagnostics travel by value: each error path runs at most once per invocation.
#![allow(clippy::result_large_err)]

use gmpc_compiler::dae::DaeSystem;
use gmpc_compiler::expr::VarId;
use gmpc_compiler::flat::{FlatTask, Procedure, ResetTarget};
use gmpc_compiler::linearize::codes;
use gmpc_lang::{Code, Diagnostic};
use gmpc_runtime::linearise::{NamedLinearModel, linear_model, write_json};
use gmpc_runtime::{CompiledDae, InitSpec, InitialSystem, RunSettings, initialise};
use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

/// `--at-time` cannot be reached open loop (CONTINUE UNTIL or STOP before it, negative time).
pub const AT_TIME_UNREACHABLE: Code = Code("E420");
/// The run to the point failed, or the JSON could not be written.
pub const LINEARIZE_FAILED: Code = gmpc_runtime::linearise::WRITE_FAILED;

/// Arguments of `gmpc linearize`.
#[derive(clap::Args)]
pub struct LinearizeArgs {
    /// The `.gpm` file.
    pub file: PathBuf,
    /// Inputs U: ASSIGNed variables (full dotted names, comma-separated, `G.n(1,2)` one name),
    /// the columns of B and D.
    #[arg(long, required = true)]
    pub inputs: Vec<String>,
    /// Outputs Y: any variables (full dotted names, comma-separated, `G.n(1,2)` one name), the
    /// rows of C and D.
    #[arg(long, required = true)]
    pub outputs: Vec<String>,
    /// The PROCESS (default: the last one in the file).
    #[arg(long)]
    pub process: Option<String>,
    /// Linearise at this time of the (open-loop) run instead of the initial point.
    #[arg(long)]
    pub at_time: Option<f64>,
    /// Keep every state instead of the minimal subset moved by U and seen by Y.
    #[arg(long)]
    pub all_states: bool,
    /// Write the JSON here (atomically) instead of printing a summary.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Runs `gmpc linearize`.
pub fn run(args: &LinearizeArgs) -> ExitCode {
    let (lib, compiled) = match super::compile::compile_file(&args.file, args.process.as_deref()) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let emit = |diagnostics: &[Diagnostic]| super::compile::emit_human(&lib, diagnostics);
    let dae = &compiled.dae;
    let result = (|| {
        let inputs = resolve_inputs(dae, &args.inputs)?;
        let outputs = resolve_names(dae, &args.outputs, "output")?;
        let model = CompiledDae::new(dae)
            .map_err(|e| Diagnostic::error(LINEARIZE_FAILED, dae.span, e.to_string()))?;
        let (t, y, u) = operating_point(&model, &compiled.procedure, args.at_time)?;
        linear_model(&model, &inputs, &outputs, args.all_states, t, &y, &u).map_err(|f| {
            let d = Diagnostic::error(f.code, dae.span, f.message);
            match f.hint {
                Some(h) => d.with_hint(h),
                None => d,
            }
        })
    })();
    let named = match result {
        Ok(m) => m,
        Err(d) => {
            let code = failure_code(&d);
            emit(&[d]);
            return code;
        }
    };
    match &args.out {
        Some(path) => {
            if let Err(e) = write_json(&named, path) {
                emit(&[Diagnostic::error(LINEARIZE_FAILED, dae.span, e)]);
                return ExitCode::from(2);
            }
            eprintln!(
                "{}: {} states ({} dropped), {} inputs, {} outputs at t = {} written to {}",
                named.process,
                named.states.len(),
                named.dropped.len(),
                named.inputs.len(),
                named.outputs.len(),
                named.time,
                path.display()
            );
        }
        None => print!("{}", summary(&named)),
    }
    ExitCode::SUCCESS
}

/// The exit code of a failed linearisation: 2 (usage) for an argument the model refuses (an
/// unknown name, an input that is not ASSIGNed, an `--at-time` outside the open-loop run), 1
/// for the model's and the run's own errors.
fn failure_code(d: &Diagnostic) -> ExitCode {
    let usage = [
        codes::UNKNOWN_SLOT,
        codes::NOT_AN_INPUT,
        AT_TIME_UNREACHABLE,
    ];
    ExitCode::from(if usage.contains(&d.code) { 2 } else { 1 })
}

/// Full dotted names → variable ids; unknown names are `E302` with a did-you-mean hint.
fn resolve_names(dae: &DaeSystem, names: &[String], role: &str) -> Result<Vec<VarId>, Diagnostic> {
    let names = super::split_names(names);
    if names.is_empty() {
        return Err(Diagnostic::error(
            codes::UNKNOWN_SLOT,
            dae.span,
            format!("no {role}s given"),
        ));
    }
    names
        .iter()
        .map(|&name| {
            dae.vars
                .iter()
                .position(|v| v.name == name)
                .map(|i| VarId(i as u32))
                .ok_or_else(|| {
                    let d = Diagnostic::error(
                        codes::UNKNOWN_SLOT,
                        dae.span,
                        format!("{role} `{name}` is not a variable of PROCESS {}", dae.name),
                    );
                    let candidates = dae.vars.iter().map(|v| v.name.as_str());
                    match gmpc_compiler::resolve::did_you_mean(name, candidates) {
                        Some(best) => d.with_hint(format!("did you mean `{best}`?")),
                        None => d,
                    }
                })
        })
        .collect()
}

/// Inputs must be ASSIGNed variables (`E301`).
fn resolve_inputs(dae: &DaeSystem, names: &[String]) -> Result<Vec<VarId>, Diagnostic> {
    let inputs = resolve_names(dae, names, "input")?;
    for &v in &inputs {
        if !dae.inputs.contains(&v) {
            let assigned: Vec<&str> = dae
                .inputs
                .iter()
                .map(|&u| dae.var(u).name.as_str())
                .collect();
            return Err(Diagnostic::error(
                codes::NOT_AN_INPUT,
                dae.span,
                format!(
                    "input `{}` is not ASSIGNed; only ASSIGNed variables can be linearisation inputs",
                    dae.var(v).name
                ),
            )
            .with_hint(format!("the ASSIGNed variables are: {}", assigned.join(", "))));
        }
    }
    Ok(inputs)
}

/// `(t, y, u)` of the runtime (y = [x; x'; z]) at the initial point or at `at_time`.
fn operating_point(
    model: &CompiledDae<'_>,
    procedure: &Procedure,
    at_time: Option<f64>,
) -> Result<(f64, Vec<f64>, Vec<f64>), Diagnostic> {
    let span = model.system().span;
    let t = at_time.unwrap_or(0.0);
    if !(t.is_finite() && t >= 0.0) {
        return Err(Diagnostic::error(
            AT_TIME_UNREACHABLE,
            span,
            format!("--at-time {t} is not a time of the run (it starts at 0)"),
        ));
    }
    let run_failed = |e: &gmpc_runtime::RunError| {
        let d = Diagnostic::error(
            LINEARIZE_FAILED,
            e.span().unwrap_or(span),
            format!("cannot reach the point: {e}"),
        );
        match e.hint() {
            Some(h) => d.with_hint(h),
            None => d,
        }
    };
    let settings = RunSettings::from_procedure(procedure).map_err(|e| run_failed(&e))?;
    if t == 0.0 {
        // The runtime's consistent initialisation only: no integrator is built, so a point
        // where the integrator's matrix would be singular still reaches the linearizer's check.
        let init_failed = |e: gmpc_runtime::SimError| {
            Diagnostic::error(
                LINEARIZE_FAILED,
                span,
                format!("no consistent initial point: {e}"),
            )
        };
        let system = InitialSystem::new(model).map_err(init_failed)?;
        let blocks = system.blocks();
        let mut y = model.default_guess();
        let u = model.system().input_values.clone();
        initialise(
            &system,
            0.0,
            &mut y,
            &u,
            &InitSpec::fixed(0),
            blocks.as_deref(),
            &settings.simulation.init,
        )
        .map_err(init_failed)?;
        return Ok((0.0, y, u));
    }
    let mut tasks = Vec::new();
    let mut now = 0.0;
    {
        if let Some(schedule) = &procedure.schedule {
            open_loop_prefix(schedule, t, &mut now, &mut tasks)?;
        }
        if now < t {
            tasks.push(FlatTask::ContinueFor(t - now, span));
        }
    }
    let truncated = Procedure {
        schedule: Some(FlatTask::Sequence(tasks)),
        ..procedure.clone()
    };
    let outcome = gmpc_runtime::run(model, &truncated, &settings, &mut |_| {});
    if let Some(e) = &outcome.error {
        return Err(run_failed(e));
    }
    let rows = outcome.trajectory.len();
    if rows == 0 {
        return Err(Diagnostic::error(
            LINEARIZE_FAILED,
            span,
            "the run recorded no point",
        ));
    }
    let time = outcome.trajectory.times()[rows - 1];
    let row = outcome.trajectory.row(rows - 1);
    let ny = 2 * model.n_states() + model.system().algebraics.len();
    Ok((time, row[..ny].to_vec(), row[ny..].to_vec()))
}

/// Appends the tasks of `task` that move the open-loop run up to time `t` (see the module
/// docs); true once a CONTINUE FOR was cut at `t` (nothing after it belongs to the point).
fn open_loop_prefix(
    task: &FlatTask,
    t: f64,
    now: &mut f64,
    out: &mut Vec<FlatTask>,
) -> Result<bool, Diagnostic> {
    match task {
        FlatTask::Sequence(ts) => {
            for s in ts {
                if open_loop_prefix(s, t, now, out)? {
                    return Ok(true);
                }
            }
        }
        FlatTask::ContinueFor(d, span) => {
            let d = d.max(0.0);
            if *now + d > t {
                out.push(FlatTask::ContinueFor(t - *now, *span));
                *now = t;
                return Ok(true);
            }
            out.push(FlatTask::ContinueFor(d, *span));
            *now += d;
        }
        FlatTask::Reset(specs, span) => {
            let specs: Vec<_> = specs
                .iter()
                .filter(|s| matches!(s.target, ResetTarget::Var(_)))
                .cloned()
                .collect();
            if !specs.is_empty() {
                out.push(FlatTask::Reset(specs, *span));
            }
        }
        FlatTask::ContinueUntil(_, span) | FlatTask::Stop(span) if *now < t => {
            return Err(Diagnostic::error(
                AT_TIME_UNREACHABLE,
                *span,
                if matches!(task, FlatTask::Stop(_)) {
                    format!("--at-time {t}: the schedule STOPs at t = {now}, before it")
                } else {
                    format!(
                        "--at-time {t}: the schedule reaches this CONTINUE UNTIL at t = {now}, and where it ends is only known by running it"
                    )
                },
            )
            .with_label("before --at-time")
            .with_hint("use an --at-time up to this task, or a LINEARISE task in the SCHEDULE"));
        }
        FlatTask::ContinueUntil(..) | FlatTask::Stop(_) => return Ok(true),
        _ => {}
    }
    Ok(false)
}

/// A matrix with row and column names.
fn matrix(
    out: &mut String,
    title: &str,
    m: faer::MatRef<'_, f64>,
    rows: &[String],
    cols: &[String],
) {
    let _ = writeln!(out, "\n{title} ({} x {}):", m.nrows(), m.ncols());
    if m.nrows() == 0 || m.ncols() == 0 {
        let _ = writeln!(out, "  (empty)");
        return;
    }
    let width = rows.iter().map(String::len).max().unwrap_or(0);
    let _ = write!(out, "  {:width$}", "");
    for c in cols {
        let _ = write!(out, " {c:>13}");
    }
    out.push('\n');
    for (i, r) in rows.iter().enumerate() {
        let _ = write!(out, "  {r:width$}");
        for j in 0..m.ncols() {
            let _ = write!(out, " {:>13.6e}", m[(i, j)]);
        }
        out.push('\n');
    }
}

/// The readable summary printed without `--out`.
pub fn summary(n: &NamedLinearModel) -> String {
    let m = &n.model;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{} linearised at t = {}: {} states, {} inputs, {} outputs",
        n.process,
        n.time,
        n.states.len(),
        n.inputs.len(),
        n.outputs.len()
    );
    let _ = writeln!(out, "\nkept states (x at the point, xdot):");
    for (k, s) in n.states.iter().enumerate() {
        let _ = writeln!(out, "  {s} = {:.6e}, xdot = {:.6e}", m.x[k], m.xdot[k]);
    }
    if n.dropped.is_empty() {
        let _ = writeln!(out, "dropped states: none");
    } else {
        let _ = writeln!(out, "dropped states:");
        for (s, reason) in &n.dropped {
            let _ = writeln!(out, "  {s}: {reason}");
        }
    }
    let _ = writeln!(out, "inputs (u at the point):");
    for (k, s) in n.inputs.iter().enumerate() {
        let _ = writeln!(out, "  {s} = {:.6e}", m.u[k]);
    }
    let _ = writeln!(out, "outputs (y at the point):");
    for (k, s) in n.outputs.iter().enumerate() {
        let _ = writeln!(out, "  {s} = {:.6e}", m.y0[k]);
    }
    matrix(&mut out, "A", m.a.as_ref(), &n.states, &n.states);
    matrix(&mut out, "B", m.b.as_ref(), &n.states, &n.inputs);
    matrix(&mut out, "C", m.c.as_ref(), &n.outputs, &n.states);
    matrix(&mut out, "D", m.d.as_ref(), &n.outputs, &n.inputs);
    let _ = writeln!(out, "\neigenvalues of A:");
    for &(re, im) in &n.eigenvalues {
        let _ = writeln!(
            out,
            "  {re:.6e} {} {:.6e}i",
            if im < 0.0 { '-' } else { '+' },
            im.abs()
        );
    }
    out
}
