//! DAE lowering: a [`FlatModel`] → a [`DaeSystem`] `F(x', x, z, u, p, t) = 0`.
//!
//! The variable partition (CasADi `DaeBuilder` categories):
//! - **u, inputs**: the ASSIGNed variables (any variable may be ASSIGNed — gPROMS-style flexible
//!   specification); their values are data, they are not unknowns;
//! - **x, differential states**: variables that appear under `$` in some equation (and are not
//!   ASSIGNed); `x'` are unknowns of the residual, `x` is known from integration;
//! - **z, algebraic**: every other variable;
//! - **p, parameters**: the symbolic REAL parameters with their values; **t**: `TIME`.
//!
//! Each residual `F_i` is one flat equation; unknowns are `(x', z)`, so the count check is
//! `#eqs = #x + #z`, i.e. `#vars − #eqs = #ASSIGN`. The DAE is *lean* (rumoca's rule): it holds
//! no Jacobians, matchings or orderings — those live in [`analysis::Analysis`], computed by
//! [`analyze`] with the structure module (matching, Dulmage–Mendelsohn, BLT, index check).
//!
//! **Invariant:** `vars[i]` and `kinds[i]` describe `VarId(i)`, the same id space as the flat
//! model, so expressions of the arena need no renumbering.

pub mod analysis;
mod balance;
mod branches;
pub mod hoist;
mod reduce;

pub use analysis::{Analysis, Unknown, analyze, analyze_or_reduce};
pub use branches::analyze_branches;
pub use hoist::{FixError, FixedUnknown, ParameterBlock, ParameterBlocks, parameter_blocks};

use crate::expr::{ExprArena, Leaf, VarId};
use crate::flat::{
    FlatEq, FlatInstance, FlatModel, FlatParam, FlatSelector, FlatTransition, FlatVar, Initial,
    Procedure,
};
use crate::tape::{SlotKind, SlotLayout};
use gmpc_lang::{Diagnostic, Span};

/// Diagnostic codes of the DAE and structure stage (`E2xx`).
pub mod codes {
    use gmpc_lang::Code;
    /// More equations than unknowns in a subset (Dulmage–Mendelsohn over-determined part).
    pub const OVERDETERMINED: Code = Code("E201");
    /// More unknowns than equations in a subset (Dulmage–Mendelsohn under-determined part).
    pub const UNDERDETERMINED: Code = Code("E202");
    /// As many equations as unknowns, but structurally singular.
    pub const STRUCTURALLY_SINGULAR: Code = Code("E203");
    /// The DAE has index above 1 (constraint equations must be differentiated).
    pub const HIGH_INDEX: Code = Code("E204");
    /// An ASSIGNed variable appears under `$`.
    pub const ASSIGNED_DERIVATIVE: Code = Code("E205");
    /// The INITIAL equations are not as many as the differential states.
    pub const INITIAL_COUNT: Code = Code("E206");
    /// A high-index DAE was reduced to index 1 (warning: states and dummy derivatives listed).
    pub const INDEX_REDUCED: Code = Code("E207");
    /// A PROCESS with differential states has no INITIAL section (warning: the states start at
    /// their TYPE defaults; the states and how to write INITIAL are given).
    pub const NO_INITIAL: Code = Code("E208");
    /// A MODEL holds more equations than variables (warning: local balance).
    pub const MODEL_OVERDETERMINED: Code = Code("E210");

    /// Every E2xx code with a one-line description, for documentation and tidy tests.
    pub const ALL: &[(Code, &str)] = &[
        (
            OVERDETERMINED,
            "over-determined equations (with the subset)",
        ),
        (
            UNDERDETERMINED,
            "under-determined variables (with the subset)",
        ),
        (STRUCTURALLY_SINGULAR, "structurally singular system"),
        (HIGH_INDEX, "index above 1 (with the constraint equations)"),
        (ASSIGNED_DERIVATIVE, "an ASSIGNed variable appears under $"),
        (INITIAL_COUNT, "INITIAL equations not as many as the states"),
        (
            INDEX_REDUCED,
            "high index reduced by dummy derivatives (warning)",
        ),
        (
            NO_INITIAL,
            "states without an INITIAL section start at their defaults (warning)",
        ),
        (
            MODEL_OVERDETERMINED,
            "model with more equations than variables (warning)",
        ),
    ];
}

/// The role of a variable in the DAE.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum VarKind {
    /// Differential state x (its derivative x' is an unknown).
    State,
    /// Algebraic unknown z.
    Algebraic,
    /// Input u (ASSIGNed).
    Input,
}

/// A flat PROCESS as a DAE `F(x', x, z, u, p, t) = 0`, lean: no solver work products.
#[derive(Clone, Debug)]
pub struct DaeSystem {
    /// The PROCESS name.
    pub name: String,
    /// The PROCESS declaration.
    pub span: Span,
    /// Every expression (residuals, initial equations, RESET values, conditions).
    pub arena: ExprArena,
    /// All variables, indexed by [`VarId`].
    pub vars: Vec<FlatVar>,
    /// The kind of each variable, indexed by [`VarId`].
    pub kinds: Vec<VarKind>,
    /// States x, ascending.
    pub states: Vec<VarId>,
    /// Algebraic unknowns z, ascending.
    pub algebraics: Vec<VarId>,
    /// Inputs u, in ASSIGN order.
    pub inputs: Vec<VarId>,
    /// The ASSIGNed value of each input (parallel to `inputs`).
    pub input_values: Vec<f64>,
    /// The ASSIGN statement of each input (parallel to `inputs`), for diagnostics.
    pub input_spans: Vec<Span>,
    /// Parameters p with values, indexed by [`crate::expr::ParamId`].
    pub params: Vec<FlatParam>,
    /// The residuals `F`, one per flat equation.
    pub equations: Vec<FlatEq>,
    /// The INITIAL section.
    pub initial: Initial,
    /// The instance hierarchy (for names and per-model reports).
    pub instances: Vec<FlatInstance>,
    /// The selectors (each an input whose value is its state's 1-based index).
    pub selectors: Vec<FlatSelector>,
    /// The `SWITCH TO` transitions the runtime watches.
    pub transitions: Vec<FlatTransition>,
}

impl DaeSystem {
    /// Number of unknowns `#x' + #z` (equal to the number of equations when balanced).
    pub fn n_unknowns(&self) -> usize {
        self.states.len() + self.algebraics.len()
    }

    /// Degrees of freedom before ASSIGN: `#vars − #eqs` (must equal `#inputs`).
    pub fn degrees_of_freedom(&self) -> i64 {
        self.vars.len() as i64 - self.equations.len() as i64
    }

    /// The variable `v`.
    pub fn var(&self, v: VarId) -> &FlatVar {
        &self.vars[v.0 as usize]
    }

    /// The tape layout in the order x', x, z, u, p, t (each group ascending by id, inputs in
    /// ASSIGN order, then every parameter, then time).
    pub fn slot_layout(&self) -> SlotLayout {
        let mut layout = SlotLayout::new();
        let mut push = |leaf, kind| {
            layout
                .push(leaf, kind)
                .expect("invariant: every leaf appears once in the DAE layout");
        };
        for &x in &self.states {
            push(Leaf::Der(x), SlotKind::Derivative);
        }
        for &x in &self.states {
            push(Leaf::Var(x), SlotKind::State);
        }
        for &z in &self.algebraics {
            push(Leaf::Var(z), SlotKind::Algebraic);
        }
        for &u in &self.inputs {
            push(Leaf::Var(u), SlotKind::Input);
        }
        for p in 0..self.params.len() {
            push(
                Leaf::Param(crate::expr::ParamId(p as u32)),
                SlotKind::Parameter,
            );
        }
        push(Leaf::Time, SlotKind::Time);
        layout
    }
}

/// `n` and the noun in agreement: `1 equation`, `2 equations`, `0 equations`.
pub(crate) fn count(n: usize, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

/// `E208` (a warning) when the PROCESS has differential states but no INITIAL section: the
/// run would start them silently at their TYPE defaults (or PRESETs), where gPROMS asks for
/// initial conditions (language item 10: one INITIAL equation per state, or STEADY_STATE).
///
/// Called on the index-1 DAE ([`analysis::analyze_or_reduce`]), so that the states listed are
/// those that need an initial condition: after an index reduction, the states that became
/// dummy derivatives' algebraics are fixed by the differentiated constraints, not by the user
/// (an index-3 pendulum written with x, y, u, v under `$` has two states left).
pub(crate) fn no_initial(dae: &DaeSystem) -> Option<Diagnostic> {
    if !matches!(dae.initial, Initial::None) {
        return None;
    }
    let states: Vec<&FlatVar> = dae.states.iter().map(|&x| dae.var(x)).collect();
    let first = states.first()?;
    let shown: Vec<String> = states
        .iter()
        .take(12)
        .map(|x| format!("{} = {}", x.name, x.default))
        .collect();
    let more = if states.len() > shown.len() {
        format!(", … ({} in all)", states.len())
    } else {
        String::new()
    };
    Some(
        Diagnostic::warning(
            codes::NO_INITIAL,
            dae.span,
            format!(
                "no INITIAL section: {} ({}{more})",
                if states.len() == 1 {
                    "the state starts at its default"
                } else {
                    "the states start at their defaults"
                },
                shown.join(", ")
            ),
        )
        .with_label("this PROCESS has no INITIAL section")
        .with_secondary(
            first.span,
            format!("`{}` is a differential state", first.name),
        )
        .with_hint(format!(
            "give one initial condition per state in the PROCESS, e.g. `INITIAL {} = {} ;`, or \
             `INITIAL STEADY_STATE` to start at rest",
            first.name, first.default
        )),
    )
}

/// `E206` when explicit INITIAL equations are not exactly one per differential state (the
/// index-1 count of language item 10), naming the states that need an initial condition.
fn initial_count(flat: &FlatModel, kinds: &[VarKind]) -> Option<Diagnostic> {
    let Initial::Equations(eqs) = &flat.initial else {
        return None;
    };
    let states: Vec<&str> = (0..kinds.len())
        .filter(|&v| kinds[v] == VarKind::State)
        .map(|v| flat.vars[v].name.as_str())
        .collect();
    if eqs.len() == states.len() {
        return None;
    }
    let span = eqs.first().map_or(flat.span, |e| e.span);
    let shown: Vec<&str> = states.iter().copied().take(12).collect();
    let more = if states.len() > shown.len() {
        ", …"
    } else {
        ""
    };
    Some(
        Diagnostic::error(
            codes::INITIAL_COUNT,
            span,
            format!(
                "INITIAL has {} but the DAE has {} ({}{more})",
                count(eqs.len(), "equation", "equations"),
                count(states.len(), "state", "states"),
                shown.join(", ")
            ),
        )
        .with_label("initial conditions")
        .with_hint("give one initial condition per state, or use INITIAL STEADY_STATE"),
    )
}

/// Classifies the variables of `flat` and checks local balance. Returns the DAE, the procedure
/// (controllers, schedule, solution parameters) and warnings.
///
/// # Errors
/// `E205` when an ASSIGNed variable appears under `$`.
pub fn lower(flat: FlatModel) -> Result<(DaeSystem, Procedure, Vec<Diagnostic>), Vec<Diagnostic>> {
    let n = flat.vars.len();
    let mut kinds = vec![VarKind::Algebraic; n];
    for s in &flat.assigned {
        kinds[s.var.0 as usize] = VarKind::Input;
    }
    let mut errors = Vec::new();
    let mut seen_der = vec![false; n];
    let mut first_eq_of_der: Vec<Option<Span>> = vec![None; n];
    for eq in &flat.eqs {
        for leaf in flat.arena.leaves(&[eq.residual]) {
            if let Leaf::Der(v) = leaf
                && !seen_der[v.0 as usize]
            {
                seen_der[v.0 as usize] = true;
                first_eq_of_der[v.0 as usize] = Some(eq.span);
            }
        }
    }
    for v in 0..n {
        if !seen_der[v] {
            continue;
        }
        match kinds[v] {
            VarKind::Input => {
                let span = first_eq_of_der[v].unwrap_or(flat.vars[v].span);
                errors.push(
                    Diagnostic::error(
                        codes::ASSIGNED_DERIVATIVE,
                        span,
                        format!(
                            "ASSIGNed variable `{}` appears under `$`",
                            flat.vars[v].name
                        ),
                    )
                    .with_secondary(flat.vars[v].span, "declared here")
                    .with_hint("a differentiated variable is a state; ASSIGN another variable"),
                );
            }
            _ => kinds[v] = VarKind::State,
        }
    }
    if let Some(d) = initial_count(&flat, &kinds) {
        errors.push(d);
    }
    if !errors.is_empty() {
        return Err(errors);
    }
    // `E208` comes from the structure analysis, which knows the states after index reduction.
    let warnings = balance::model_balance(&flat);
    let mut flat = flat;
    for s in &flat.assigned {
        flat.vars[s.var.0 as usize].default = s.value;
    }
    let ids = |k: VarKind| -> Vec<VarId> {
        (0..n)
            .filter(|&v| kinds[v] == k)
            .map(|v| VarId(v as u32))
            .collect()
    };
    let dae = DaeSystem {
        name: flat.name,
        span: flat.span,
        states: ids(VarKind::State),
        algebraics: ids(VarKind::Algebraic),
        inputs: flat.assigned.iter().map(|s| s.var).collect(),
        input_values: flat.assigned.iter().map(|s| s.value).collect(),
        input_spans: flat.assigned.iter().map(|s| s.span).collect(),
        arena: flat.arena,
        vars: flat.vars,
        kinds,
        params: flat.params,
        equations: flat.eqs,
        initial: flat.initial,
        instances: flat.instances,
        selectors: flat.selectors,
        transitions: flat.transitions,
    };
    Ok((dae, flat.procedure, warnings))
}
