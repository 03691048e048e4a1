//! `gmpc linearize FILE.gpm --inputs a,b --outputs c,d [--process NAME] [--at-time t]
//! [--all-states] [--out lin.json]`: the state-space model `δx' = A δx + B δu + xdot`,
//! `δy = C δx + D δu` of a PROCESS at its consistent initial point or at a time of its run.
//!
//! Why here and not in a library crate: the numbers come from the compiler's prepared
//! [`Linearizer`] and the point from the runtime (its initialisation, incl. STEADY_STATE, or a
//! run of the schedule up to `--at-time`); this module only joins the two, names everything by
//! its full dotted name, and writes the JSON (atomically) or a readable summary. The same
//! [`linear_model`] serves the `LINEARISE` schedule task of `gmpc simulate`.
//!
//! The point at `--at-time t` is reached open loop: the schedule runs with its RESETs of
//! ASSIGNed variables (also those exactly at `t`) and its CONTINUE FOR durations cut at `t`;
//! LINEARISE, ACTIVATE/DEACTIVATE, controller-target RESETs and MESSAGEs are skipped, a
//! CONTINUE UNTIL or STOP before `t` is an error (`E420`), and past the schedule's end the run
//! continues with the last inputs. Errors are coded diagnostics (exit 1): `E301` input not
//! ASSIGNed, `E302` unknown name (with a did-you-mean), `E304` output without state, `E306`
//! input derivative, `E308` singular `[F_x' F_z]`, and the compiler's and runtime's own codes.

// Diagnostics travel by value: each error path runs at most once per invocation.
#![allow(clippy::result_large_err)]

use crate::render::{self, Format};
use gmpc_compiler::dae::DaeSystem;
use gmpc_compiler::expr::{Leaf, VarId};
use gmpc_compiler::flat::{FlatTask, Procedure, ResetTarget};
use gmpc_compiler::linearize::{
    DaeOutput, LinearModel, LinearizeError, LinearizeOptions, Linearizer, StateSelection, codes,
    guess_point,
};
use gmpc_compiler::tape::{SlotId, SlotLayout};
use gmpc_lang::{Code, Diagnostic};
use gmpc_runtime::{CompiledDae, InitSpec, InitialSystem, RunSettings, initialise};
use serde_json::{Value, json};
use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

/// `--at-time` cannot be reached open loop (CONTINUE UNTIL or STOP before it, negative time).
pub const AT_TIME_UNREACHABLE: Code = Code("E420");
/// The run to the point failed, or the JSON could not be written.
pub const LINEARIZE_FAILED: Code = Code("E421");

/// Arguments of `gmpc linearize`.
#[derive(clap::Args)]
pub struct LinearizeArgs {
    /// The `.gpm` file.
    pub file: PathBuf,
    /// Inputs U: ASSIGNed variables (full dotted names, comma-separated), the columns of B and D.
    #[arg(long, value_delimiter = ',', required = true)]
    pub inputs: Vec<String>,
    /// Outputs Y: any variables (full dotted names, comma-separated), the rows of C and D.
    #[arg(long, value_delimiter = ',', required = true)]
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

/// A linear model with every row and column named.
#[derive(Debug, Clone)]
pub struct NamedLinearModel {
    pub process: String,
    pub time: f64,
    pub states: Vec<String>,
    pub inputs: Vec<String>,
    pub outputs: Vec<String>,
    /// Dropped states with their reasons.
    pub dropped: Vec<(String, String)>,
    pub model: LinearModel,
    /// Eigenvalues of A as (re, im), sorted by real part, then imaginary part.
    pub eigenvalues: Vec<(f64, f64)>,
}

/// Runs `gmpc linearize`.
pub fn run(args: &LinearizeArgs) -> ExitCode {
    let lib = match super::compile::load_library(&args.file) {
        Ok(lib) => lib,
        Err(message) => {
            eprintln!("error: {message}");
            return ExitCode::from(2);
        }
    };
    let emit = |diagnostics: &[Diagnostic]| {
        if let Err(e) = render::emit(lib.sources(), diagnostics, Format::Human) {
            eprintln!("error: cannot write diagnostics: {e}");
        }
    };
    let compiled = match gmpc_compiler::compile(&lib, args.process.as_deref()) {
        Ok(c) => c,
        Err(diagnostics) => {
            emit(&diagnostics);
            return ExitCode::from(1);
        }
    };
    emit(&compiled.warnings);
    let dae = &compiled.dae;
    let result = (|| {
        let inputs = resolve_inputs(dae, &args.inputs)?;
        let outputs = resolve_names(dae, &args.outputs, "output")?;
        let model = CompiledDae::new(dae)
            .map_err(|e| Diagnostic::error(LINEARIZE_FAILED, dae.span, e.to_string()))?;
        let (t, y, u) = operating_point(&model, &compiled.procedure, args.at_time)?;
        linear_model(&model, &inputs, &outputs, args.all_states, t, &y, &u)
    })();
    let named = match result {
        Ok(m) => m,
        Err(d) => {
            emit(&[d]);
            return ExitCode::from(1);
        }
    };
    match &args.out {
        Some(path) => {
            if let Err(e) = write_json(&named, path) {
                emit(&[Diagnostic::error(LINEARIZE_FAILED, dae.span, e)]);
                return ExitCode::from(1);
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

/// Writes the JSON of `model` to `path` atomically.
pub fn write_json(model: &NamedLinearModel, path: &std::path::Path) -> Result<(), String> {
    let mut text = serde_json::to_string_pretty(&to_json(model)).map_err(|e| e.to_string())?;
    text.push('\n');
    gmpc_runtime::write_atomic(path, text.as_bytes()).map_err(|e| e.to_string())
}

/// Full dotted names → variable ids; unknown names are `E302` with a did-you-mean hint.
fn resolve_names(dae: &DaeSystem, names: &[String], role: &str) -> Result<Vec<VarId>, Diagnostic> {
    let names: Vec<&str> = names
        .iter()
        .map(|s| s.trim())
        .filter(|s| !s.is_empty())
        .collect();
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
                format!(
                    "--at-time {t}: the schedule reaches this task at t = {now}, and where it ends is only known by running it"
                ),
            )
            .with_label("before --at-time")
            .with_hint("use an --at-time up to this task, or a LINEARISE task in the SCHEDULE"));
        }
        FlatTask::ContinueUntil(..) | FlatTask::Stop(_) => return Ok(true),
        _ => {}
    }
    Ok(false)
}

/// Linearises `model` at the runtime point `(t, y, u)` for the given inputs and outputs.
pub fn linear_model(
    model: &CompiledDae<'_>,
    inputs: &[VarId],
    outputs: &[VarId],
    all_states: bool,
    t: f64,
    y: &[f64],
    u: &[f64],
) -> Result<NamedLinearModel, Diagnostic> {
    let dae = model.system();
    let dae_outputs: Vec<DaeOutput> = outputs.iter().map(|&v| DaeOutput::Var(v)).collect();
    let options = LinearizeOptions {
        states: if all_states {
            StateSelection::All
        } else {
            StateSelection::Minimal
        },
        ..LinearizeOptions::default()
    };
    let names = Names { model, outputs };
    let (mut linearizer, layout) = Linearizer::for_dae(dae, inputs, &dae_outputs, options)
        .map_err(|e| names.diagnostic(&e, None))?;
    let point = runtime_point(dae, &layout, t, y, u);
    let linear = linearizer
        .at(&point)
        .map_err(|e| names.diagnostic(&e, Some(&layout)))?
        .clone();
    let slot_name = |s: SlotId| slot_name(dae, &layout, s);
    let subset = linearizer.state_subset();
    Ok(NamedLinearModel {
        process: dae.name.clone(),
        time: t,
        states: subset.kept.iter().map(|&s| slot_name(s)).collect(),
        inputs: inputs.iter().map(|&v| dae.var(v).name.clone()).collect(),
        outputs: outputs.iter().map(|&v| dae.var(v).name.clone()).collect(),
        dropped: subset
            .dropped
            .iter()
            .map(|d| (slot_name(d.state), d.reason.to_string()))
            .collect(),
        eigenvalues: eigenvalues(&linear),
        model: linear,
    })
}

/// The linearizer's point from the runtime's: `y = [x; x'; z]`, inputs `u`, time `t`.
fn runtime_point(dae: &DaeSystem, layout: &SlotLayout, t: f64, y: &[f64], u: &[f64]) -> Vec<f64> {
    let mut point = guess_point(dae, layout, t);
    let nx = dae.states.len();
    let mut set = |leaf: Leaf, value: f64| {
        if let Some(s) = layout.slot(leaf) {
            point[s.index()] = value;
        }
    };
    for (i, &x) in dae.states.iter().enumerate() {
        set(Leaf::Var(x), y[i]);
        set(Leaf::Der(x), y[nx + i]);
    }
    for (j, &z) in dae.algebraics.iter().enumerate() {
        set(Leaf::Var(z), y[2 * nx + j]);
    }
    for (k, &v) in dae.inputs.iter().enumerate() {
        set(Leaf::Var(v), u[k]);
    }
    point
}

fn slot_name(dae: &DaeSystem, layout: &SlotLayout, s: SlotId) -> String {
    match layout.leaf(s) {
        Leaf::Var(v) => dae.var(v).name.clone(),
        Leaf::Der(v) => format!("${}", dae.var(v).name),
        Leaf::Param(p) => dae.params[p.0 as usize].name.clone(),
        Leaf::Time => "TIME".into(),
    }
}

/// What a [`LinearizeError`] needs to be said in model terms.
struct Names<'a, 'm> {
    model: &'a CompiledDae<'m>,
    outputs: &'a [VarId],
}

impl Names<'_, '_> {
    fn diagnostic(&self, e: &LinearizeError, layout: Option<&SlotLayout>) -> Diagnostic {
        let dae = self.model.system();
        let own_layout;
        let layout = match layout {
            Some(l) => l,
            None => {
                own_layout = dae.slot_layout();
                &own_layout
            }
        };
        let slot = |s: SlotId| slot_name(dae, layout, s);
        let equation = |e: usize| self.model.model_equation_name(e);
        let output = |k: usize| {
            self.outputs
                .get(k)
                .map_or_else(|| format!("#{k}"), |&v| dae.var(v).name.clone())
        };
        let message = match e {
            LinearizeError::NotAnInput { slot: s, .. } => format!(
                "`{}` is not ASSIGNed; only ASSIGNed variables can be linearisation inputs",
                slot(*s)
            ),
            LinearizeError::DuplicateInput { slot: s } => {
                format!("input `{}` is listed twice", slot(*s))
            }
            LinearizeError::OutputWithoutState { output: k } => format!(
                "output `{}` depends on no state, so it cannot be an output of a state-space model",
                output(*k)
            ),
            LinearizeError::OutputNotAVariable { output: k, .. } => {
                format!("output `{}` is not a variable", output(*k))
            }
            LinearizeError::InputDerivativeNeeded {
                input,
                equation: row,
            } => format!(
                "the realisation needs the time derivative of input `{}`{}",
                slot(*input),
                row.map_or(String::new(), |r| format!(
                    " ({} relates it to states only)",
                    equation(r)
                ))
            ),
            LinearizeError::SingularAtPoint {
                unknown,
                equation: row,
                relative_pivot,
            } => format!(
                "[F_x' F_z] (g_z) is singular at the point: `{}` cannot be solved for{} (relative pivot {relative_pivot:e})",
                slot(*unknown),
                row.map_or(String::new(), |r| format!(" from {}", equation(r)))
            ),
            LinearizeError::NotConsistent {
                iterations,
                residual,
                equation: row,
            } => format!(
                "no consistent x', z at the point after {iterations} Newton iterations: residual {residual:e} in {}",
                equation(*row)
            ),
            other => {
                let text = other.to_string();
                text.split_once(": ")
                    .map_or(text.clone(), |(_, rest)| rest.to_string())
            }
        };
        let d = Diagnostic::error(e.code(), dae.span, message);
        match e {
            LinearizeError::NotAnInput { .. } => d.with_hint(format!(
                "the ASSIGNed variables are: {}",
                dae.inputs
                    .iter()
                    .map(|&u| dae.var(u).name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )),
            LinearizeError::OutputWithoutState { .. } => {
                d.with_hint("choose outputs that some state influences")
            }
            _ => d,
        }
    }
}

/// Eigenvalues of A (real Schur form via nalgebra), sorted by real part then imaginary part.
fn eigenvalues(m: &LinearModel) -> Vec<(f64, f64)> {
    let n = m.n_states();
    if n == 0 {
        return Vec::new();
    }
    let a = nalgebra::DMatrix::from_fn(n, n, |i, j| m.a[(i, j)]);
    let mut eig: Vec<(f64, f64)> = a
        .complex_eigenvalues()
        .iter()
        .map(|c| (c.re, c.im))
        .collect();
    eig.sort_by(|p, q| p.0.total_cmp(&q.0).then(p.1.total_cmp(&q.1)));
    eig
}

fn rows(m: faer::MatRef<'_, f64>) -> Value {
    Value::Array(
        (0..m.nrows())
            .map(|i| {
                (0..m.ncols())
                    .map(|j| m[(i, j)])
                    .collect::<Vec<f64>>()
                    .into()
            })
            .collect(),
    )
}

/// The JSON document of `gmpc linearize --out` and of the LINEARISE task.
pub fn to_json(n: &NamedLinearModel) -> Value {
    let m = &n.model;
    json!({
        "process": n.process,
        "time": n.time,
        "states": n.states,
        "inputs": n.inputs,
        "outputs": n.outputs,
        "A": rows(m.a.as_ref()),
        "B": rows(m.b.as_ref()),
        "C": rows(m.c.as_ref()),
        "D": rows(m.d.as_ref()),
        "xdot": m.xdot,
        "x": m.x,
        "u": m.u,
        "y": m.y0,
        "dropped_states": n.dropped.iter().map(|(name, reason)| json!({"name": name, "reason": reason})).collect::<Vec<_>>(),
        "eigenvalues": n.eigenvalues.iter().map(|&(re, im)| json!([re, im])).collect::<Vec<_>>(),
    })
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
