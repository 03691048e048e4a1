//! CONTROLLER section → a validated controller configuration (`language.md` item 14,
//! `mpc.md` §1), with coded diagnostics (E41x) for what cannot run.
//!
//! Why a separate step: every check that does not need the plant's numbers (roles, horizons,
//! options, bound order) happens before the simulation starts, so a bad controller is reported
//! once with its source span instead of failing at the first sample.

use gmpc_compiler::dae::{DaeSystem, VarKind};
use gmpc_compiler::expr::VarId;
use gmpc_compiler::flat::{
    ControlVariable, ControllerRole, FlatController, FlatTask, SolutionValue,
};
use gmpc_lang::{Code, Diagnostic, Span};

/// A controller that cannot run as written.
pub const BAD_CONTROLLER: Code = Code("E410");
/// An unknown or badly typed OPTIONS entry.
pub const BAD_OPTION: Code = Code("E411");
/// `Models` names something that is not a LINEARISE task of the schedule.
pub const UNKNOWN_MODEL: Code = Code("E414");

/// The OPTIONS keys a CONTROLLER accepts.
pub const OPTION_KEYS: &[&str] = &[
    "Linearisation",
    "LinearisationPeriod",
    "Discretisation",
    "Solver",
    "Tolerance",
    "MaxIterations",
    "WarmStart",
    "Models",
];

/// When the prediction model is re-linearised.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Linearisation {
    /// At every sample at (x_k, u_{k−1}): successive-linearisation MPC (the default).
    EverySample,
    /// Once at activation: linear MPC with state deviations from that point.
    AtStart,
    /// Every n samples (n ≥ 1), linear MPC between re-linearisations.
    Every(usize),
    /// Several fixed models, the operating points of named LINEARISE tasks
    /// ([`ControllerConfig::models`]); at each sample the nearest one (scaled state distance,
    /// see `bank::models`) is used as linear MPC.
    Named,
}

/// Discretisation of the continuous linear model.
pub use gmpc_mpc::discretize::Discretization;

/// The QP solver.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SolverKind {
    /// CDAL (sparse, construction-free; slow on stiff SL-MPC models, so not the default).
    Cdal,
    /// Condensed dense dual active set, warm started (the default).
    ActiveSet,
    /// Clarabel interior point (reference).
    Clarabel,
}

/// A MANIPULATED variable.
#[derive(Clone, Debug, PartialEq)]
pub struct Manipulated {
    pub var: VarId,
    pub name: String,
    /// Index into the DAE's inputs.
    pub input: usize,
    pub lower: f64,
    pub upper: f64,
    /// |Δu| per sample.
    pub rate: f64,
    pub move_weight: f64,
}

/// A CONTROLLED variable.
#[derive(Clone, Debug, PartialEq)]
pub struct Controlled {
    pub var: VarId,
    pub name: String,
    /// Index of this entry in the FlatController's `variables` (for RESET of its TARGET).
    pub flat_index: u32,
    pub target_name: Option<String>,
    pub target: f64,
    pub weight: f64,
    pub lower: f64,
    pub upper: f64,
    /// `SOFT penalty`: the exact ℓ1 weight of the bound slack (quadratic weight 1e-3 of it).
    pub soft: Option<f64>,
}

/// One controller, ready to run.
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerConfig {
    pub name: String,
    pub sample: f64,
    pub horizon: usize,
    /// `CONTROL Nc` when shorter than PREDICTION: moves Nc.. are held at zero (move blocking).
    pub control: Option<usize>,
    pub manipulated: Vec<Manipulated>,
    pub controlled: Vec<Controlled>,
    /// Measured disturbances (indices into the DAE's inputs), in U of the linearisation.
    pub disturbances: Vec<(VarId, usize)>,
    pub linearisation: Linearisation,
    /// `Models := "Lin1, Lin2"`: the LINEARISE tasks of [`Linearisation::Named`].
    pub models: Vec<String>,
    /// Where `Models` is given (for diagnostics about the names).
    pub models_span: Span,
    pub discretisation: Discretization,
    pub solver: SolverKind,
    pub tolerance: Option<f64>,
    pub max_iterations: Option<usize>,
    pub warm_start: bool,
    pub span: Span,
}

/// Builds every controller of `controllers`; errors and warnings are returned together.
pub fn configure(
    dae: &DaeSystem,
    controllers: &[FlatController],
) -> (Vec<ControllerConfig>, Vec<Diagnostic>) {
    let mut out = Vec::new();
    let mut diags = Vec::new();
    for c in controllers {
        if let Some(cfg) = configure_one(dae, c, &mut diags) {
            out.push(cfg);
        }
    }
    (out, diags)
}

fn configure_one(
    dae: &DaeSystem,
    c: &FlatController,
    diags: &mut Vec<Diagnostic>,
) -> Option<ControllerConfig> {
    let errors_before = diags.iter().filter(|d| d.is_error()).count();
    let err = |diags: &mut Vec<Diagnostic>, span: Span, msg: String| {
        diags.push(Diagnostic::error(BAD_CONTROLLER, span, msg));
    };
    let (sample, horizon, control) = timing(c, diags);
    let (manipulated, controlled, disturbances) = variables(dae, c, diags);
    if manipulated.is_empty() {
        err(
            diags,
            c.span,
            format!("CONTROLLER {} has no MANIPULATED variable", c.name),
        );
    }
    if controlled.is_empty() {
        err(
            diags,
            c.span,
            format!("CONTROLLER {} has no CONTROLLED variable", c.name),
        );
    }
    let mut cfg = ControllerConfig {
        name: c.name.clone(),
        sample,
        horizon,
        control,
        manipulated,
        controlled,
        disturbances,
        linearisation: Linearisation::EverySample,
        models: Vec::new(),
        models_span: c.span,
        discretisation: Discretization::Euler,
        // The condensed active set is the default: CDAL is 300× slower on the CSTR loop
        // (BENCHMARKS.md, closed loop), as mpc.md §2.4 prescribes for that case.
        solver: SolverKind::ActiveSet,
        tolerance: None,
        max_iterations: None,
        warm_start: true,
        span: c.span,
    };
    options(&mut cfg, c, diags);
    for cv in &mut cfg.controlled {
        if cv.target.is_nan() {
            // No TARGET: regulate at the value at activation is not defined here; say so.
            diags.push(Diagnostic::error(
                BAD_CONTROLLER,
                c.span,
                format!("CONTROLLED {} needs a TARGET", cv.name),
            ));
        }
    }
    let errors_after = diags.iter().filter(|d| d.is_error()).count();
    (errors_after == errors_before).then_some(cfg)
}

fn options(cfg: &mut ControllerConfig, c: &FlatController, diags: &mut Vec<Diagnostic>) {
    let mut period = None;
    let mut every = false;
    let mut named = false;
    let mut models: Option<Vec<String>> = None;
    for (key, value, span) in &c.options {
        let bad = |diags: &mut Vec<Diagnostic>, msg: String| {
            diags.push(Diagnostic::error(BAD_OPTION, *span, msg));
        };
        let text = match value {
            SolutionValue::Text(t) => Some(t.to_ascii_lowercase()),
            SolutionValue::Number(_) => None,
        };
        let number = match value {
            SolutionValue::Number(v) => Some(*v),
            SolutionValue::Text(_) => None,
        };
        match key.as_str() {
            "Linearisation" | "Linearization" => match text.as_deref() {
                Some("every_sample") => cfg.linearisation = Linearisation::EverySample,
                Some("at_start") => cfg.linearisation = Linearisation::AtStart,
                Some("every") => every = true,
                Some("named") => named = true,
                _ => bad(
                    diags,
                    "Linearisation: expected \"every_sample\", \"at_start\", \"every\" or \"named\""
                        .into(),
                ),
            },
            "Models" => {
                if let Some(names) = parse_models(value, *span, diags) {
                    cfg.models_span = *span;
                    models = Some(names);
                }
            }
            "LinearisationPeriod" => match number {
                Some(n) if n >= 1.0 && n.fract() == 0.0 => period = Some(n as usize),
                _ => bad(
                    diags,
                    "LinearisationPeriod: expected a positive integer".into(),
                ),
            },
            "Discretisation" | "Discretization" => match text.as_deref() {
                Some("euler") => cfg.discretisation = Discretization::Euler,
                Some("zoh") => cfg.discretisation = Discretization::ZeroOrderHold,
                _ => bad(
                    diags,
                    "Discretisation: expected \"euler\" or \"zoh\"".into(),
                ),
            },
            "Solver" => match text.as_deref() {
                Some("cdal") => cfg.solver = SolverKind::Cdal,
                Some("active_set" | "condensed") => cfg.solver = SolverKind::ActiveSet,
                Some("clarabel") => cfg.solver = SolverKind::Clarabel,
                _ => bad(
                    diags,
                    "Solver: expected \"cdal\", \"active_set\" or \"clarabel\"".into(),
                ),
            },
            "Tolerance" => match number {
                Some(v) if v > 0.0 && v.is_finite() => cfg.tolerance = Some(v),
                _ => bad(diags, "Tolerance: expected a positive number".into()),
            },
            "MaxIterations" => match number {
                Some(n) if n >= 1.0 && n.fract() == 0.0 => cfg.max_iterations = Some(n as usize),
                _ => bad(diags, "MaxIterations: expected a positive integer".into()),
            },
            "WarmStart" => match (number, text.as_deref()) {
                (Some(v), _) => cfg.warm_start = v != 0.0,
                (_, Some("true" | "on" | "yes")) => cfg.warm_start = true,
                (_, Some("false" | "off" | "no")) => cfg.warm_start = false,
                _ => bad(
                    diags,
                    "WarmStart: expected 1/0 or \"true\"/\"false\"".into(),
                ),
            },
            other => diags.push(
                Diagnostic::error(
                    BAD_OPTION,
                    *span,
                    format!("unknown controller option `{other}`"),
                )
                .with_hint(format!("the options are: {}", OPTION_KEYS.join(", "))),
            ),
        }
    }
    resolve_named(cfg, c, named, models, diags);
    if every {
        match period {
            Some(n) => cfg.linearisation = Linearisation::Every(n),
            None => diags.push(Diagnostic::error(
                BAD_OPTION,
                c.span,
                "Linearisation := \"every\" needs LinearisationPeriod := n",
            )),
        }
    }
}

/// `Models := "Lin1, Lin2"`: the names, or `None` after an E411 when the value is unusable.
fn parse_models(
    value: &SolutionValue,
    span: Span,
    diags: &mut Vec<Diagnostic>,
) -> Option<Vec<String>> {
    let mut bad = |msg: String| {
        diags.push(Diagnostic::error(BAD_OPTION, span, msg));
        None
    };
    let SolutionValue::Text(t) = value else {
        return bad("Models: expected a text of LINEARISE names, e.g. \"Lin1, Lin2\"".into());
    };
    let names: Vec<String> = t
        .split(',')
        .map(|n| n.trim().to_string())
        .filter(|n| !n.is_empty())
        .collect();
    if names.is_empty() {
        return bad("Models: expected LINEARISE names, e.g. \"Lin1, Lin2\"".into());
    }
    if let Some((_, twice)) = names
        .iter()
        .enumerate()
        .find(|(i, n)| names[..*i].contains(n))
    {
        return bad(format!("Models: `{twice}` is named twice"));
    }
    Some(names)
}

/// `Linearisation := "named"` and `Models` go together.
fn resolve_named(
    cfg: &mut ControllerConfig,
    c: &FlatController,
    named: bool,
    models: Option<Vec<String>>,
    diags: &mut Vec<Diagnostic>,
) {
    match (named, models) {
        (true, Some(names)) => {
            cfg.linearisation = Linearisation::Named;
            cfg.models = names;
        }
        (true, None) => diags.push(Diagnostic::error(
            BAD_OPTION,
            c.span,
            "Linearisation := \"named\" needs Models := \"Lin1, Lin2\" (LINEARISE task names)",
        )),
        (false, Some(_)) => diags.push(Diagnostic::error(
            BAD_OPTION,
            cfg.models_span,
            "Models is only used with Linearisation := \"named\"",
        )),
        (false, None) => {}
    }
}

/// The MANIPULATED, CONTROLLED and DISTURBANCE entries, checked.
type Variables = (Vec<Manipulated>, Vec<Controlled>, Vec<(VarId, usize)>);

fn variables(dae: &DaeSystem, c: &FlatController, diags: &mut Vec<Diagnostic>) -> Variables {
    let err = |diags: &mut Vec<Diagnostic>, span: Span, msg: String| {
        diags.push(Diagnostic::error(BAD_CONTROLLER, span, msg));
    };
    let name_of = |v: VarId| dae.var(v).name.clone();
    let input_of = |v: VarId| dae.inputs.iter().position(|&u| u == v);
    let mut manipulated = Vec::new();
    let mut controlled_vars = Vec::new();
    let mut disturbances = Vec::new();
    for (k, cv) in c.variables.iter().enumerate() {
        let lower = cv.lower.unwrap_or(f64::NEG_INFINITY);
        let upper = cv.upper.unwrap_or(f64::INFINITY);
        if lower > upper {
            err(
                diags,
                cv.span,
                format!("{}: LOWER {lower} is above UPPER {upper}", name_of(cv.var)),
            );
        }
        match cv.role {
            ControllerRole::Manipulated => {
                let Some(input) = input_of(cv.var) else {
                    diags.push(
                        Diagnostic::error(
                            BAD_CONTROLLER,
                            cv.span,
                            format!("MANIPULATED {} is not ASSIGNed", name_of(cv.var)),
                        )
                        .with_hint("only ASSIGNed variables can be moved by a controller"),
                    );
                    continue;
                };
                let rate = cv.rate.unwrap_or(f64::INFINITY);
                if rate.is_nan() || rate <= 0.0 {
                    err(
                        diags,
                        cv.span,
                        format!("{}: RATE must be positive", name_of(cv.var)),
                    );
                }
                let move_weight = cv.move_weight.unwrap_or(1.0);
                if !(move_weight.is_finite() && move_weight > 0.0) {
                    err(
                        diags,
                        cv.span,
                        format!("{}: MOVE_WEIGHT must be positive", name_of(cv.var)),
                    );
                }
                manipulated.push(Manipulated {
                    var: cv.var,
                    name: name_of(cv.var),
                    input,
                    lower,
                    upper,
                    rate,
                    move_weight,
                });
            }
            ControllerRole::Controlled => {
                if let Some(c) = controlled(dae, cv, k, diags) {
                    controlled_vars.push(c);
                }
            }
            ControllerRole::Disturbance => match input_of(cv.var) {
                Some(i) => disturbances.push((cv.var, i)),
                None => err(
                    diags,
                    cv.span,
                    format!("DISTURBANCE {} is not ASSIGNed", name_of(cv.var)),
                ),
            },
        }
    }
    (manipulated, controlled_vars, disturbances)
}

/// A CONTROLLED entry (`k`: its index among the controller's variables).
fn controlled(
    dae: &DaeSystem,
    cv: &ControlVariable,
    k: usize,
    diags: &mut Vec<Diagnostic>,
) -> Option<Controlled> {
    let err = |diags: &mut Vec<Diagnostic>, span: Span, msg: String| {
        diags.push(Diagnostic::error(BAD_CONTROLLER, span, msg));
    };
    let name_of = |v: VarId| dae.var(v).name.clone();
    let lower = cv.lower.unwrap_or(f64::NEG_INFINITY);
    let upper = cv.upper.unwrap_or(f64::INFINITY);
    if dae.kinds[cv.var.0 as usize] == VarKind::Input {
        err(
            diags,
            cv.span,
            format!(
                "CONTROLLED {} is ASSIGNed, not an output of the model's dynamics",
                name_of(cv.var)
            ),
        );
        return None;
    }
    let weight = cv.weight.unwrap_or(1.0);
    if !(weight.is_finite() && weight >= 0.0) {
        err(
            diags,
            cv.span,
            format!("{}: WEIGHT must be non-negative", name_of(cv.var)),
        );
    }
    if let Some(p) = cv.soft
        && !(p.is_finite() && p > 0.0)
    {
        err(
            diags,
            cv.span,
            format!("{}: SOFT must be a positive penalty", name_of(cv.var)),
        );
    }
    Some(Controlled {
        var: cv.var,
        name: name_of(cv.var),
        flat_index: k as u32,
        target_name: cv.target.as_ref().map(|t| t.name.clone()),
        target: cv.target.as_ref().map_or(f64::NAN, |t| t.value),
        weight,
        lower,
        upper,
        soft: cv.soft,
    })
}

/// SAMPLE, PREDICTION and CONTROL (`Some` only when shorter than PREDICTION), checked
/// (placeholders where they are wrong).
fn timing(c: &FlatController, diags: &mut Vec<Diagnostic>) -> (f64, usize, Option<usize>) {
    let err = |diags: &mut Vec<Diagnostic>, span: Span, msg: String| {
        diags.push(Diagnostic::error(BAD_CONTROLLER, span, msg));
    };
    let sample = match c.sample {
        Some(ts) if ts.is_finite() && ts > 0.0 => ts,
        Some(ts) => {
            err(
                diags,
                c.span,
                format!(
                    "CONTROLLER {}: SAMPLE must be a positive number, got {ts}",
                    c.name
                ),
            );
            1.0
        }
        None => {
            err(
                diags,
                c.span,
                format!("CONTROLLER {}: SAMPLE is required", c.name),
            );
            1.0
        }
    };
    let horizon = match c.prediction {
        Some(n) if n >= 1 => n as usize,
        _ => {
            err(
                diags,
                c.span,
                format!("CONTROLLER {}: PREDICTION (≥ 1) is required", c.name),
            );
            1
        }
    };
    let mut control = None;
    if let Some(nc) = c.control {
        // CONTROL 0 is refused by the parser (E124).
        if nc as usize > horizon {
            err(
                diags,
                c.span,
                format!(
                    "CONTROLLER {}: CONTROL {nc} exceeds PREDICTION {horizon}",
                    c.name
                ),
            );
        } else if (nc as usize) < horizon {
            control = Some(nc as usize);
        }
    }
    (sample, horizon, control)
}

/// The LINEARISE task names of `schedule`, in order.
pub fn linearise_tasks(schedule: Option<&FlatTask>) -> Vec<&str> {
    fn walk<'a>(t: &'a FlatTask, out: &mut Vec<&'a str>) {
        match t {
            FlatTask::Sequence(ts) => ts.iter().for_each(|t| walk(t, out)),
            FlatTask::Linearise(l, _) => out.push(&l.name),
            _ => {}
        }
    }
    let mut out = Vec::new();
    if let Some(t) = schedule {
        walk(t, &mut out);
    }
    out
}

/// E414 for every `Models` name that is not a LINEARISE task of `schedule`.
pub fn check_models(configs: &[ControllerConfig], schedule: Option<&FlatTask>) -> Vec<Diagnostic> {
    let tasks = linearise_tasks(schedule);
    let mut diags = Vec::new();
    for cfg in configs {
        for name in &cfg.models {
            if !tasks.contains(&name.as_str()) {
                let known = if tasks.is_empty() {
                    "the schedule has no LINEARISE task".to_string()
                } else {
                    format!("the LINEARISE tasks are: {}", tasks.join(", "))
                };
                diags.push(
                    Diagnostic::error(
                        UNKNOWN_MODEL,
                        cfg.models_span,
                        format!(
                            "CONTROLLER {}: Models names `{name}`, which is not a LINEARISE task of the schedule",
                            cfg.name
                        ),
                    )
                    .with_hint(known),
                );
            }
        }
    }
    diags
}
