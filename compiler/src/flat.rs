//! [`FlatModel`]: one PROCESS after resolution and flattening — data only.
//!
//! Why a separate IR: flattening (names, instances, arrays, loops, connections) and DAE lowering
//! (classification, counts, structure) are different concerns with different errors. The flat
//! model is the contract between them: every scalar variable has one [`VarId`] and a dotted name
//! (`P.R101.T`, `Drum.x(3)`), every scalar equation is a residual `lhs − rhs` in the shared
//! [`ExprArena`], and everything keeps the [`Span`] it came from so that later stages can name
//! source locations. REAL parameters stay symbolic ([`crate::expr::Leaf::Param`]) with their
//! values here; INTEGER and LOGICAL parameters are structural and inlined as constants.
//!
//! **Invariant:** `vars[i]` is the variable `VarId(i)`, `params[i]` is `ParamId(i)`; the
//! PROCESS sections refer to variables by id only.

use crate::expr::{CondId, ExprArena, ExprId, VarId};
use gmpc_lang::Span;

/// A flat scalar variable.
#[derive(Clone, Debug, PartialEq)]
pub struct FlatVar {
    /// Full dotted name, e.g. `P.R101.T` or `Drum.x(3)`.
    pub name: String,
    /// The variable type from the `TYPE` block (e.g. `Temperature`).
    pub type_name: String,
    /// Initial guess (type default, overridden by the declaration and by PRESET).
    pub default: f64,
    /// Lower bound.
    pub lower: f64,
    /// Upper bound.
    pub upper: f64,
    /// Unit string as written (`None`: dimensionless).
    pub unit: Option<String>,
    /// The declaring name in the source (model variable or port member).
    pub span: Span,
    /// The instance that owns the variable (index into [`FlatModel::instances`]).
    pub instance: u32,
}

/// A flat scalar REAL parameter (kept symbolic in expressions).
#[derive(Clone, Debug, PartialEq)]
pub struct FlatParam {
    /// Full dotted name, e.g. `P.R101.UA`.
    pub name: String,
    /// The bound value (PROCESS SET over model SET over DEFAULT).
    pub value: f64,
    /// Unit string as written (`None`: dimensionless).
    pub unit: Option<String>,
    /// The declaration.
    pub span: Span,
    /// Where the value came from (the SET statement or the DEFAULT attribute).
    pub value_span: Span,
}

/// Where a flat equation came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EqOrigin {
    /// An `EQUATION` statement.
    Equation,
    /// A `TOPOLOGY` connection (member-wise equality).
    Connection,
}

/// One scalar equation `residual = 0`.
#[derive(Clone, Debug, PartialEq)]
pub struct FlatEq {
    /// The residual `lhs − rhs`.
    pub residual: ExprId,
    /// The source statement.
    pub span: Span,
    /// Equation or connection.
    pub origin: EqOrigin,
    /// The instance whose model holds the statement.
    pub instance: u32,
}

/// A model instance of the hierarchy (the PROCESS itself is instance 0, named `""`).
#[derive(Clone, Debug, PartialEq)]
pub struct FlatInstance {
    /// Full dotted name (`P.R101`); empty for the process root.
    pub name: String,
    /// The model instantiated (the process name for the root).
    pub model: String,
    /// The parent instance; `None` for the root. Parents have smaller indices than children.
    pub parent: Option<u32>,
    /// The UNIT declaration (the PROCESS for the root).
    pub span: Span,
    /// Number of INLET port members of this instance (counted as inputs for local balance).
    pub inlet_members: u32,
}

/// A `SELECTOR`: a discrete state of a model instance. It is a flat variable (`var`, an
/// input: ASSIGNed its initial state, changed only by `SWITCH TO` and RESET) whose value is
/// the 1-based index of the current state in `states`.
#[derive(Clone, Debug, PartialEq)]
pub struct FlatSelector {
    /// The selector's variable (full dotted name in [`FlatVar::name`]).
    pub var: VarId,
    /// The state names, in declaration order (state `k` has the value `k + 1`).
    pub states: Vec<String>,
    /// The declaration.
    pub span: Span,
}

/// A `SWITCH TO` transition: while selector `selector` has the value `from`, the runtime
/// watches `condition`; when it becomes true the selector takes the value `to`.
#[derive(Clone, Debug, PartialEq)]
pub struct FlatTransition {
    /// The selector's variable.
    pub selector: VarId,
    /// The source state's value (1-based).
    pub from: f64,
    /// The target state's value (1-based).
    pub to: f64,
    /// The condition, in the arena.
    pub condition: CondId,
    /// The `SWITCH TO` statement.
    pub span: Span,
}

/// A value fixed by ASSIGN or given by PRESET.
#[derive(Clone, Debug, PartialEq)]
pub struct FlatSpec {
    /// The variable.
    pub var: VarId,
    /// The value (evaluated at compile time).
    pub value: f64,
    /// The statement.
    pub span: Span,
}

/// What a SET, ASSIGN or PRESET value is given to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ValueTarget {
    /// A variable (ASSIGN, PRESET).
    Var(VarId),
    /// A REAL parameter (SET, DEFAULT).
    Param(crate::expr::ParamId),
}

/// A compile-time value that involves parameters, kept symbolically for the unit check.
#[derive(Clone, Debug, PartialEq)]
pub struct ValueCheck {
    /// What the value is given to.
    pub target: ValueTarget,
    /// The value as an expression (parameters symbolic).
    pub value: ExprId,
    /// The statement.
    pub span: Span,
}

/// The INITIAL section.
#[derive(Clone, Debug, PartialEq, Default)]
pub enum Initial {
    /// No INITIAL section.
    #[default]
    None,
    /// `INITIAL STEADY_STATE`: every `$x = 0`.
    SteadyState {
        /// The section.
        span: Span,
    },
    /// Equations that hold at the initial time.
    Equations(Vec<FlatEq>),
}

/// A `SOLUTIONPARAMETERS` value.
#[derive(Clone, Debug, PartialEq)]
pub enum SolutionValue {
    /// A number.
    Number(f64),
    /// A string (e.g. `Solver := "bdf"`).
    Text(String),
}

/// One `SOLUTIONPARAMETERS` entry with a known key.
#[derive(Clone, Debug, PartialEq)]
pub struct SolutionParameter {
    /// The key as spelled in [`crate::flatten::SOLUTION_PARAMETER_KEYS`].
    pub key: &'static str,
    /// The value.
    pub value: SolutionValue,
    /// The statement.
    pub span: Span,
}

/// A controller variable's role.
pub use gmpc_lang::ast::ControllerRole;

/// A `TARGET name := value` of a controlled variable.
#[derive(Clone, Debug, PartialEq)]
pub struct ControlTarget {
    /// The set point's name (RESET-able as `controller.name`).
    pub name: String,
    /// Its initial value.
    pub value: f64,
    /// The attribute.
    pub span: Span,
}

/// A MANIPULATED, CONTROLLED or DISTURBANCE entry, resolved to a flat variable.
#[derive(Clone, Debug, PartialEq)]
pub struct ControlVariable {
    /// The role.
    pub role: ControllerRole,
    /// The variable.
    pub var: VarId,
    /// `LOWER`
    pub lower: Option<f64>,
    /// `UPPER`
    pub upper: Option<f64>,
    /// `RATE` (bound on the move per sample)
    pub rate: Option<f64>,
    /// `MOVE_WEIGHT`
    pub move_weight: Option<f64>,
    /// `WEIGHT`
    pub weight: Option<f64>,
    /// `SOFT` (slack penalty)
    pub soft: Option<f64>,
    /// `TARGET name := value`
    pub target: Option<ControlTarget>,
    /// The item.
    pub span: Span,
}

/// A `CONTROLLER … END` section with its variables resolved.
#[derive(Clone, Debug, PartialEq)]
pub struct FlatController {
    /// The controller's name.
    pub name: String,
    /// `SAMPLE Ts`
    pub sample: Option<f64>,
    /// `PREDICTION Np`
    pub prediction: Option<u32>,
    /// `CONTROL Nc`
    pub control: Option<u32>,
    /// Variables in source order.
    pub variables: Vec<ControlVariable>,
    /// `OPTIONS key := value` (validated by the MPC stage, which owns the option names).
    pub options: Vec<(String, SolutionValue, Span)>,
    /// The section.
    pub span: Span,
}

/// What a RESET changes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ResetTarget {
    /// An ASSIGNed variable.
    Var(VarId),
    /// A controller TARGET: (controller index, variable index within that controller).
    ControllerTarget {
        /// Index into [`Procedure::controllers`].
        controller: u32,
        /// Index into that controller's `variables` (the one holding the TARGET).
        variable: u32,
    },
}

/// One `target := value` of a RESET. `OLD(v)` in `value` is the leaf `Var(v)`: the value is
/// evaluated on the state just before the reset.
#[derive(Clone, Debug, PartialEq)]
pub struct ResetSpec {
    /// What changes.
    pub target: ResetTarget,
    /// The new value, an expression in the arena.
    pub value: ExprId,
    /// The statement.
    pub span: Span,
}

/// A `LINEARISE` task with its inputs and outputs resolved.
#[derive(Clone, Debug, PartialEq)]
pub struct FlatLinearise {
    /// The result's name.
    pub name: String,
    /// Inputs (ASSIGNed variables).
    pub inputs: Vec<VarId>,
    /// Outputs (any variables).
    pub outputs: Vec<VarId>,
    /// `FILE "…"`, if given.
    pub file: Option<String>,
}

/// A schedule task with names resolved.
#[derive(Clone, Debug, PartialEq)]
pub enum FlatTask {
    /// In order.
    Sequence(Vec<FlatTask>),
    /// Integrate for a duration.
    ContinueFor(f64, Span),
    /// Integrate until the condition holds (a condition in the arena).
    ContinueUntil(CondId, Span),
    /// Change ASSIGNed values or controller targets.
    Reset(Vec<ResetSpec>, Span),
    /// Linearise at the current point.
    Linearise(FlatLinearise, Span),
    /// Switch a controller on (index into [`Procedure::controllers`]).
    Activate(u32, Span),
    /// Switch a controller off.
    Deactivate(u32, Span),
    /// Print a message.
    Message(String, Span),
    /// Stop the simulation.
    Stop(Span),
}

/// The PROCESS sections that drive a run, resolved to flat ids.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Procedure {
    /// `SOLUTIONPARAMETERS`, in source order.
    pub solution_parameters: Vec<SolutionParameter>,
    /// `CONTROLLER`s in source order.
    pub controllers: Vec<FlatController>,
    /// The `SCHEDULE` task; `None` means the default `CONTINUE FOR EndTime`.
    pub schedule: Option<FlatTask>,
}

/// A flattened PROCESS.
#[derive(Clone, Debug)]
pub struct FlatModel {
    /// The PROCESS name.
    pub name: String,
    /// The PROCESS declaration.
    pub span: Span,
    /// Every expression of the model.
    pub arena: ExprArena,
    /// Scalar variables, indexed by [`VarId`].
    pub vars: Vec<FlatVar>,
    /// Symbolic REAL parameters, indexed by [`crate::expr::ParamId`].
    pub params: Vec<FlatParam>,
    /// Scalar equations in source (instantiation) order.
    pub eqs: Vec<FlatEq>,
    /// The instance hierarchy, parents first.
    pub instances: Vec<FlatInstance>,
    /// `ASSIGN`: fixed variables with their values, in source order.
    pub assigned: Vec<FlatSpec>,
    /// `PRESET`: initial guesses (already applied to `vars[..].default`).
    pub presets: Vec<FlatSpec>,
    /// The INITIAL section.
    pub initial: Initial,
    /// Solution parameters, controllers and schedule.
    pub procedure: Procedure,
    /// SET/DEFAULT/ASSIGN/PRESET values that involve parameters, for the unit check.
    pub value_checks: Vec<ValueCheck>,
    /// The selectors of every instance (their variables are among `assigned`).
    pub selectors: Vec<FlatSelector>,
    /// The `SWITCH TO` transitions of every CASE, in source (instantiation) order.
    pub transitions: Vec<FlatTransition>,
}

impl FlatModel {
    /// The variable with this full name, if any (linear search; for tests and tools).
    pub fn var_by_name(&self, name: &str) -> Option<VarId> {
        self.vars
            .iter()
            .position(|v| v.name == name)
            .map(|i| VarId(i as u32))
    }

    /// The variable `v`.
    pub fn var(&self, v: VarId) -> &FlatVar {
        &self.vars[v.0 as usize]
    }
}
