//! `PROCESS`: the operating procedure — units, values (`SET`, `ASSIGN`, `PRESET`), `INITIAL`
//! conditions, `SOLUTIONPARAMETERS`, `CONTROLLER`s and the `SCHEDULE` of tasks.

use super::expr::{Expr, Path};
use super::model::{Equation, Section, Spec, UnitDecl};
use super::{Ident, StringLit};
use crate::span::Span;
use serde::Serialize;

/// `PROCESS name psection* END`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Process {
    /// The process name.
    pub name: Ident,
    /// Sections in source order.
    pub sections: Vec<ProcessSection>,
    /// From `PROCESS` to `END`.
    pub span: Span,
}

/// A section of a `PROCESS`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum ProcessSection {
    /// `UNIT udecl*`
    Unit(Section<UnitDecl>),
    /// `SET spec*`: parameter values.
    Set(Section<Spec>),
    /// `ASSIGN spec*`: fixed inputs (the degrees of freedom).
    Assign(Section<Spec>),
    /// `PRESET spec*`: initial guesses.
    Preset(Section<Spec>),
    /// `INITIAL (STEADY_STATE | eqn*)`
    Initial(Initial),
    /// `INITIALSELECTOR spec*`: the initial states of selectors (`R.Regime := Turbulent ;`).
    InitialSelector(Section<Spec>),
    /// `SOLUTIONPARAMETERS spec*`
    SolutionParameters(Section<Spec>),
    /// `CONTROLLER name … END`
    Controller(Controller),
    /// `SCHEDULE task`
    Schedule(Schedule),
}

/// The `INITIAL` section.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Initial {
    /// Steady state or explicit equations.
    pub kind: InitialKind,
    /// The `INITIAL` keyword.
    pub keyword_span: Span,
    /// The whole section.
    pub span: Span,
}

/// The forms of `INITIAL`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum InitialKind {
    /// `STEADY_STATE`: every `$x = 0`.
    SteadyState,
    /// Equations that hold at the initial time.
    Equations(Vec<Equation>),
}

/// `CONTROLLER name citem* END`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Controller {
    /// The controller's name (used by `ACTIVATE`, `DEACTIVATE` and `RESET name.target`).
    pub name: Ident,
    /// Items in source order.
    pub items: Vec<ControllerItem>,
    /// From `CONTROLLER` to `END`.
    pub span: Span,
}

/// One controller item.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ControllerItem {
    /// Which item.
    pub kind: ControllerItemKind,
    /// The whole item.
    pub span: Span,
}

/// The controller items.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum ControllerItemKind {
    /// `SAMPLE Ts ;`
    Sample(Expr),
    /// `PREDICTION Np ;`
    Prediction(Expr),
    /// `CONTROL Nc ;`
    Control(Expr),
    /// `MANIPULATED|CONTROLLED|DISTURBANCE path cattr* ;`
    Variable {
        /// The variable's role.
        role: ControllerRole,
        /// The variable.
        variable: Path,
        /// Bounds, weights and targets in source order.
        attrs: Vec<ControlAttr>,
    },
    /// `OPTIONS spec*`
    Options(Vec<Spec>),
}

/// The role of a controller variable.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub enum ControllerRole {
    /// `MANIPULATED`: a move variable (must be ASSIGNed).
    Manipulated,
    /// `CONTROLLED`: a tracked output.
    Controlled,
    /// `DISTURBANCE`: a measured, ASSIGNed disturbance.
    Disturbance,
}

impl ControllerRole {
    /// The keyword, upper case.
    pub fn keyword(self) -> &'static str {
        match self {
            ControllerRole::Manipulated => "MANIPULATED",
            ControllerRole::Controlled => "CONTROLLED",
            ControllerRole::Disturbance => "DISTURBANCE",
        }
    }
}

/// An attribute of a controller variable.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ControlAttr {
    /// Which attribute.
    pub kind: ControlAttrKind,
    /// Keyword and value.
    pub span: Span,
}

/// The controller-variable attributes.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum ControlAttrKind {
    /// `LOWER e`
    Lower(Expr),
    /// `UPPER e`
    Upper(Expr),
    /// `RATE e`: bound on the move per sample.
    Rate(Expr),
    /// `MOVE_WEIGHT e`
    MoveWeight(Expr),
    /// `WEIGHT e`
    Weight(Expr),
    /// `SOFT e`: penalty of the slack on the output bounds.
    Soft(Expr),
    /// `TARGET name := e`: a named set point (RESET-able as `controller.name`).
    Target {
        /// The set point's name.
        name: Ident,
        /// Its initial value.
        value: Expr,
    },
}

/// `SCHEDULE task`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Schedule {
    /// The task (usually a `SEQUENCE`).
    pub task: Task,
    /// The whole section.
    pub span: Span,
}

/// A schedule task.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Task {
    /// Which task.
    pub kind: TaskKind,
    /// The whole task.
    pub span: Span,
}

/// The schedule tasks.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum TaskKind {
    /// `SEQUENCE task* END`: in order.
    Sequence(Vec<Task>),
    /// `CONTINUE FOR duration`
    ContinueFor(Expr),
    /// `CONTINUE UNTIL condition`
    ContinueUntil(Expr),
    /// `RESET spec* END`
    Reset(Vec<Spec>),
    /// `LINEARISE name lin* END`
    Linearise(Linearise),
    /// `ACTIVATE controller`
    Activate(Ident),
    /// `DEACTIVATE controller`
    Deactivate(Ident),
    /// `MESSAGE "text"`
    Message(StringLit),
    /// `STOP`
    Stop,
}

/// `LINEARISE name lin* END`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Linearise {
    /// The result's name (usable as a controller model).
    pub name: Ident,
    /// `INPUTS`, `OUTPUTS`, `FILE` items in source order.
    pub items: Vec<LinItem>,
}

/// One `LINEARISE` item.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LinItem {
    /// Which item.
    pub kind: LinItemKind,
    /// The item including its `;`.
    pub span: Span,
}

/// The `LINEARISE` items.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum LinItemKind {
    /// `INPUTS p, q ;` (must be ASSIGNed variables)
    Inputs(Vec<Path>),
    /// `OUTPUTS p, q ;`
    Outputs(Vec<Path>),
    /// `FILE "name" ;`
    File(StringLit),
}
