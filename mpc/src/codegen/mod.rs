//! Embedded C code generation for the CDAL controller (`mpc.md` §6): from a fixed linear MPC
//! problem (model, weights, bounds, horizon, CDAL settings) and its metadata (names, units,
//! linearisation point) this module returns the text of `<name>_mpc.h` and `<name>_mpc.c`.
//!
//! Why CDAL: it needs no matrix library, no factorisation and no dynamic memory, so the
//! generated file is C99 with only `static const` data, a fixed static workspace, a fixed
//! iteration budget, no recursion and no libm beyond `sqrt` and `fabs`.
//!
//! **Exactness**: every per-model quantity of the CDAL stage form (the scaled Ã, B̃, Q̃, R in
//! packed columns, the preconditioner E, the squared column norms, the scaled bounds) is
//! computed here by the Rust [`crate::cdal`] code itself and printed with Rust's shortest
//! round-trip `{:e}` format, so the C data are bit-identical to the Rust data. The per-sample
//! quantities (s̃₀, q̃) and the iteration (sweep order, multiplier and Nesterov/restart logic,
//! KKT certificate, infeasibility test, warm start, output clipping) are transcribed operation
//! by operation in the same order, so with IEEE double arithmetic and no floating-point
//! contraction (the default of `gcc -std=c99`) the C moves equal the Rust moves.
//!
//! **Interface**: absolute values in and out. The entry point subtracts the linearisation
//! point (x − x_lin, u_prev − u_lin, r − y_lin), solves the deviation QP of `mpc.md` §1 and
//! returns the absolute input to apply, u = u_lin + ((u_prev − u_lin) + Δu₀).
//!
//! The output is deterministic: the same spec gives byte-identical files.
//!
//! [`generate_active_set`] (module `active_set`) writes the same interface for the condensed
//! dual active-set solver instead of CDAL (`gmpc codegen --solver active-set`).

#![allow(non_snake_case)]

mod active_set;
mod active_set_c;
mod csource;
mod emit;
mod header_doc;

pub use active_set::generate_active_set;

use crate::cdal::Settings;
use crate::cdal::stage::{OutputMap, StageData};
use crate::{MpcError, MpcProblem};
use thiserror::Error;

/// Everything the generator needs: the fixed MPC problem and its metadata.
#[derive(Clone, Debug)]
pub struct ControllerSpec {
    /// The C identifier prefix: files `<name>_mpc.h/.c`, entry point `<name>_mpc_step`.
    pub name: String,
    /// The fixed model, weights, bounds and horizon, in deviation variables around the
    /// linearisation point; its `x0`, `u_prev` and `dr` are ignored (they are the step inputs).
    pub problem: MpcProblem,
    /// The CDAL settings (iteration budget, tolerances, ρ, …), as for [`crate::cdal::Cdal`].
    pub settings: Settings,
    /// State, input and output names (nx, nu, ny; empty for `x0…`, `u0…`, `y0…`).
    pub state_names: Vec<String>,
    /// See `state_names`.
    pub input_names: Vec<String>,
    /// See `state_names`.
    pub output_names: Vec<String>,
    /// Units per state, input, output (same lengths as the names, or empty).
    pub state_units: Vec<String>,
    /// See `state_units`.
    pub input_units: Vec<String>,
    /// See `state_units`.
    pub output_units: Vec<String>,
    /// The linearisation point: absolute state, input and output (nx, nu, ny; empty = zero).
    pub x_lin: Vec<f64>,
    /// See `x_lin`.
    pub u_lin: Vec<f64>,
    /// See `x_lin`.
    pub y_lin: Vec<f64>,
    /// Sample time in seconds, if known (documentation only).
    pub sample_time: Option<f64>,
    /// Where the model came from (one line, documentation only).
    pub source: String,
}

impl ControllerSpec {
    /// A spec with default names, a zero linearisation point and no units.
    pub fn new(name: &str, problem: MpcProblem, settings: Settings) -> Self {
        Self {
            name: name.to_string(),
            problem,
            settings,
            state_names: Vec::new(),
            input_names: Vec::new(),
            output_names: Vec::new(),
            state_units: Vec::new(),
            input_units: Vec::new(),
            output_units: Vec::new(),
            x_lin: Vec::new(),
            u_lin: Vec::new(),
            y_lin: Vec::new(),
            sample_time: None,
            source: String::new(),
        }
    }
}

/// The generated files.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GeneratedCode {
    /// `<name>_mpc.h`.
    pub header_name: String,
    /// Its contents.
    pub header: String,
    /// `<name>_mpc.c`.
    pub source_name: String,
    /// Its contents.
    pub source: String,
    /// A test `main.c` reading states from stdin and printing moves (see [`test_main`]).
    pub test_main: String,
}

/// Why no code could be generated.
#[derive(Debug, Error, PartialEq)]
pub enum CodegenError {
    /// The name is not a usable C identifier.
    #[error(
        "controller name `{0}` is not a C identifier (letters, digits, `_`, not starting with a digit)"
    )]
    Name(String),
    /// The problem is invalid.
    #[error(transparent)]
    Problem(#[from] MpcError),
    /// Metadata of the wrong length, bad settings, or a structure the C code does not support.
    #[error("{0}")]
    Invalid(String),
}

/// Status codes of the generated `<name>_mpc_step` (also `#define`d in the header).
pub mod status {
    /// Converged to the tolerances.
    pub const SOLVED: i32 = 0;
    /// The iteration budget ran out; the best iterate's moves (clipped) are applied.
    pub const MAX_ITERATIONS: i32 = 1;
    /// The QP is infeasible; zero moves are applied.
    pub const INFEASIBLE: i32 = 2;
    /// Numerical breakdown; the best iterate's moves (clipped) are applied.
    pub const NUMERICAL_ERROR: i32 = 3;
    /// Converged, but a soft output bound is violated by more than `RELAXED_TOLERANCE`
    /// (the Rust `SolveStatus::Relaxed`); the moves are applied.
    pub const RELAXED: i32 = 4;
    /// A non-finite input; u = u_prev is returned and the warm start is kept.
    pub const BAD_INPUT: i32 = -1;
}

fn check_len(what: &str, v: usize, n: usize) -> Result<(), CodegenError> {
    if v != 0 && v != n {
        return Err(CodegenError::Invalid(format!(
            "`{what}` has {v} entries, the model needs {n}"
        )));
    }
    Ok(())
}

fn is_c_identifier(s: &str) -> bool {
    let mut chars = s.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// Checks the spec: name, problem, metadata lengths, settings and non-empty state boxes.
fn validate(spec: &ControllerSpec) -> Result<(), CodegenError> {
    validate_metadata(spec)?;
    validate_cdal_settings(&spec.settings)
}

/// Checks the name, the problem, the metadata lengths and the linearisation point.
fn validate_metadata(spec: &ControllerSpec) -> Result<(), CodegenError> {
    if !is_c_identifier(&spec.name) {
        return Err(CodegenError::Name(spec.name.clone()));
    }
    let p = &spec.problem;
    p.validate()?;
    let (nx, nu, ny) = (p.nx(), p.nu(), p.ny());
    if nx == 0 || nu == 0 || ny == 0 {
        return Err(CodegenError::Invalid(format!(
            "the generated controller needs at least one state, input and output (nx = {nx}, nu = {nu}, ny = {ny})"
        )));
    }
    check_len("state_names", spec.state_names.len(), nx)?;
    check_len("input_names", spec.input_names.len(), nu)?;
    check_len("output_names", spec.output_names.len(), ny)?;
    check_len("state_units", spec.state_units.len(), nx)?;
    check_len("input_units", spec.input_units.len(), nu)?;
    check_len("output_units", spec.output_units.len(), ny)?;
    check_len("x_lin", spec.x_lin.len(), nx)?;
    check_len("u_lin", spec.u_lin.len(), nu)?;
    check_len("y_lin", spec.y_lin.len(), ny)?;
    for (what, v) in [
        ("x_lin", &spec.x_lin),
        ("u_lin", &spec.u_lin),
        ("y_lin", &spec.y_lin),
    ] {
        if v.iter().any(|x| !x.is_finite()) {
            return Err(CodegenError::Invalid(format!(
                "`{what}` has a non-finite entry"
            )));
        }
    }
    Ok(())
}

/// Checks the CDAL settings the generated CDAL code takes.
fn validate_cdal_settings(s: &Settings) -> Result<(), CodegenError> {
    if s.max_iter == 0 || s.max_iter > i32::MAX as usize {
        return Err(CodegenError::Invalid(format!(
            "max_iter = {} must be in 1..=2^31-1",
            s.max_iter
        )));
    }
    if s.inner_sweeps == 0 || s.inner_sweeps > 1_000_000 || s.max_inner_sweeps > 1_000_000 {
        return Err(CodegenError::Invalid(
            "inner_sweeps must be in 1..=1e6 (and max_inner_sweeps ≤ 1e6)".into(),
        ));
    }
    if s.kkt_interval > 1_000_000 || s.rho_adapt_interval > 1_000_000 {
        return Err(CodegenError::Invalid(
            "kkt_interval and rho_adapt_interval must be ≤ 1e6".into(),
        ));
    }
    for (what, x) in [
        ("rho", s.rho),
        ("eps_primal", s.eps_primal),
        ("eps_dual", s.eps_dual),
        ("restart", s.restart),
    ] {
        if !(x.is_finite() && x > 0.0) {
            return Err(CodegenError::Invalid(format!(
                "setting `{what}` = {x} must be finite and positive"
            )));
        }
    }
    if s.anderson_memory > 1000 {
        return Err(CodegenError::Invalid(format!(
            "anderson_memory = {} must be ≤ 1000",
            s.anderson_memory
        )));
    }
    if s.anderson_memory > 0 && !(s.anderson_safeguard.is_finite() && s.anderson_safeguard > 0.0) {
        return Err(CodegenError::Invalid(format!(
            "setting `anderson_safeguard` = {} must be finite and positive",
            s.anderson_safeguard
        )));
    }
    if !s.coupling.is_finite() {
        return Err(CodegenError::Invalid(
            "setting `coupling` must be finite".into(),
        ));
    }
    Ok(())
}

/// The scaled stage data of `spec`'s problem, as [`crate::cdal::Cdal`] builds them.
fn stage_data(spec: &ControllerSpec) -> Result<StageData, CodegenError> {
    let mut d = StageData::new(&spec.problem);
    d.load(
        &spec.problem,
        spec.settings.precondition,
        spec.settings.cost_weight,
    );
    for j in 0..d.ns {
        if d.s_lo[j] > d.s_hi[j] {
            return Err(CodegenError::Invalid(format!(
                "the input and output bounds leave an empty box on stage coordinate {j}"
            )));
        }
    }
    if d.map == OutputMap::Generic {
        return Err(CodegenError::Invalid("not an MPC problem".into()));
    }
    Ok(d)
}

/// Generates `<name>_mpc.h`, `<name>_mpc.c` and the test `main.c` for `spec`.
///
/// # Errors
/// A bad name, an invalid problem, metadata of the wrong length, settings out of range, or
/// input and output bounds that leave an empty box.
pub fn generate(spec: &ControllerSpec) -> Result<GeneratedCode, CodegenError> {
    validate(spec)?;
    let data = stage_data(spec)?;
    let header = csource::header(spec, &data);
    let source = csource::source(spec, &data);
    Ok(GeneratedCode {
        header_name: format!("{}_mpc.h", spec.name),
        header,
        source_name: format!("{}_mpc.c", spec.name),
        source,
        test_main: test_main(&spec.name),
    })
}

/// A `main.c` for the generated controller: reads records of NX states, NU previous inputs
/// and NY references (whitespace-separated) from stdin, or the word `reset` (drops the warm
/// start), and prints per record one line `status iterations u[0..NU] moves[0..NH·NU]` with 17
/// significant digits, flushing after each line so that it can run in a closed loop over a pipe.
pub fn test_main(name: &str) -> String {
    csource::test_main(name)
}
