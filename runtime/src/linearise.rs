//! LINEARISE at a point of a run: the compiler's prepared [`Linearizer`] at the runtime's
//! `(t, y = [x; x'; z], u)`, with every row and column named, its JSON, and the schedule task.
//!
//! Why in the runtime: the schedule runner executes the `LINEARISE` task itself at the current
//! point of the run (no hook needed, so plain and controller runs both have it), and
//! `gmpc linearize` uses the same [`linear_model`] and [`to_json`], so both write the same
//! document. A task's `FILE` (default `NAME.json`) is relative to the working directory, like
//! the default results file of `gmpc simulate`. Failures carry the linearizer's `E3xx` code and a
//! message in model terms (full dotted names and equation texts instead of slots and rows).

use gmpc_compiler::dae::DaeSystem;
use gmpc_compiler::expr::{Leaf, VarId};
use gmpc_compiler::flat::FlatLinearise;
use gmpc_compiler::linearize::{
    DaeOutput, LinearModel, LinearizeError, LinearizeOptions, Linearizer, StateSelection,
    guess_point,
};
use gmpc_compiler::tape::{SlotId, SlotLayout};
use gmpc_lang::Code;
use serde_json::{Value, json};

use crate::compiled::CompiledDae;

/// A linearisation that could not be made, in model terms.
#[derive(Debug, Clone, PartialEq)]
pub struct LineariseFailure {
    /// The linearizer's code (`E301`–`E311`), or [`WRITE_FAILED`].
    pub code: Code,
    pub message: String,
    pub hint: Option<String>,
}

/// The linearisation file of a LINEARISE task could not be written.
pub const WRITE_FAILED: Code = Code("E421");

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

/// Linearises `model` at the runtime point `(t, y, u)` for the given inputs and outputs.
pub fn linear_model(
    model: &CompiledDae<'_>,
    inputs: &[VarId],
    outputs: &[VarId],
    all_states: bool,
    t: f64,
    y: &[f64],
    u: &[f64],
) -> Result<NamedLinearModel, LineariseFailure> {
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
        .map_err(|e| names.failure(&e, None))?;
    let point = runtime_point(dae, &layout, t, y, u);
    let linear = linearizer
        .at(&point)
        .map_err(|e| names.failure(&e, Some(&layout)))?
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
    fn failure(&self, e: &LinearizeError, layout: Option<&SlotLayout>) -> LineariseFailure {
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
        let hint = match e {
            LinearizeError::NotAnInput { .. } => Some(format!(
                "the ASSIGNed variables are: {}",
                dae.inputs
                    .iter()
                    .map(|&u| dae.var(u).name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )),
            LinearizeError::OutputWithoutState { .. } => {
                Some("choose outputs that some state influences".into())
            }
            _ => None,
        };
        LineariseFailure {
            code: e.code(),
            message,
            hint,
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

/// Writes the JSON of `model` to `path` atomically.
pub fn write_json(model: &NamedLinearModel, path: &std::path::Path) -> Result<(), String> {
    let mut text = serde_json::to_string_pretty(&to_json(model)).map_err(|e| e.to_string())?;
    text.push('\n');
    crate::trajectory::write_atomic(path, text.as_bytes()).map_err(|e| e.to_string())
}

/// The `LINEARISE` task at `(t, y, u)`: linearise and write the JSON to its FILE (default
/// `NAME.json`). Returns the one-line report of what was written.
pub fn run_task(
    model: &CompiledDae<'_>,
    task: &FlatLinearise,
    t: f64,
    y: &[f64],
    u: &[f64],
) -> Result<String, LineariseFailure> {
    let named = linear_model(model, &task.inputs, &task.outputs, false, t, y, u)?;
    let file = task
        .file
        .clone()
        .unwrap_or_else(|| format!("{}.json", task.name));
    write_json(&named, std::path::Path::new(&file)).map_err(|message| LineariseFailure {
        code: WRITE_FAILED,
        message: format!("cannot write {file}: {message}"),
        hint: None,
    })?;
    Ok(format!(
        "LINEARISE {}: {} states ({} dropped), {} inputs, {} outputs written to {file}",
        task.name,
        named.states.len(),
        named.dropped.len(),
        named.inputs.len(),
        named.outputs.len()
    ))
}
