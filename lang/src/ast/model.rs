//! `TYPE` blocks, `PORT_TYPE`s and `MODEL`s: declarations, equations, specifications
//! (`path := expr ;`, used by model and process `SET`, `ASSIGN`, `PRESET`, `RESET`,
//! `SOLUTIONPARAMETERS` and controller `OPTIONS`) and `TOPOLOGY` connections.

use super::expr::{Expr, Path};
use super::{Ident, StringLit};
use crate::span::Span;
use serde::Serialize;

/// `TYPE … END`: any number of variable types.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TypeBlock {
    /// The types in source order.
    pub types: Vec<TypeDef>,
    /// From `TYPE` to `END`.
    pub span: Span,
}

/// `Name = default : lower : upper [UNIT = "u"]`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TypeDef {
    /// The type's name.
    pub name: Ident,
    /// Default value (the initial guess).
    pub default: Expr,
    /// Lower bound.
    pub lower: Expr,
    /// Upper bound.
    pub upper: Expr,
    /// The unit string, if given.
    pub unit: Option<StringLit>,
    /// The whole definition.
    pub span: Span,
}

/// `PORT_TYPE name decl* END`: the members a port of this type carries.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PortType {
    /// The port type's name.
    pub name: Ident,
    /// Member variables.
    pub members: Vec<VarDecl>,
    /// From `PORT_TYPE` to `END`.
    pub span: Span,
}

/// `MODEL name [EXTENDS base] section* END`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Model {
    /// The model's name.
    pub name: Ident,
    /// The base model of `EXTENDS`, if any.
    pub extends: Option<Ident>,
    /// Sections in source order (a kind may repeat).
    pub sections: Vec<ModelSection>,
    /// From `MODEL` to `END`.
    pub span: Span,
}

/// The items of one section, and where the section is.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Section<T> {
    /// The items in source order.
    pub items: Vec<T>,
    /// The section keyword.
    pub keyword_span: Span,
    /// The keyword and all items.
    pub span: Span,
}

/// A section of a `MODEL`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum ModelSection {
    /// `PARAMETER pdecl*`
    Parameter(Section<ParamDecl>),
    /// `VARIABLE decl*`
    Variable(Section<VarDecl>),
    /// `PORT portdecl*`
    Port(Section<PortDecl>),
    /// `UNIT udecl*`: sub-model instances.
    Unit(Section<UnitDecl>),
    /// `SET spec*`: defaults for sub-unit (or inherited) parameters.
    Set(Section<Spec>),
    /// `EQUATION eqn*`
    Equation(Section<Equation>),
    /// `TOPOLOGY (path -> path ; | FOR … DO … END)*`
    Topology(Section<TopologyItem>),
    /// `SELECTOR sdecl*`: discrete states switched by `CASE … SWITCH TO`.
    Selector(Section<SelectorDecl>),
}

/// `names AS (State1, State2, …) [DEFAULT State]` (a trailing `;` is optional): a discrete
/// state of the model, one of the listed states at any time.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SelectorDecl {
    /// One or more selector names sharing the declaration.
    pub names: Vec<Ident>,
    /// The states, in order (the selector's value in results is the 1-based position).
    pub states: Vec<Ident>,
    /// The initial state unless the PROCESS gives one (`None`: the first state).
    pub default: Option<Ident>,
    /// The whole declaration.
    pub span: Span,
}

/// `names AS [ARRAY(dims) OF] REAL|INTEGER|LOGICAL attr*` (a trailing `;` is optional).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ParamDecl {
    /// One or more names sharing the declaration.
    pub names: Vec<Ident>,
    /// Array dimensions, if `ARRAY( … ) OF` is given.
    pub dims: Option<Vec<Expr>>,
    /// The parameter's kind.
    pub kind: ParamKind,
    /// `DEFAULT`, `LOWER`, `UPPER`, `UNIT =` in source order.
    pub attrs: Vec<Attr>,
    /// The whole declaration.
    pub span: Span,
}

/// The kinds of parameter.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub enum ParamKind {
    /// `REAL`
    Real,
    /// `INTEGER` (structural when used in `ARRAY`, `FOR` or `IF`)
    Integer,
    /// `LOGICAL`
    Logical,
}

impl ParamKind {
    /// The keyword, upper case.
    pub fn keyword(self) -> &'static str {
        match self {
            ParamKind::Real => "REAL",
            ParamKind::Integer => "INTEGER",
            ParamKind::Logical => "LOGICAL",
        }
    }
}

/// `names AS [ARRAY(dims) OF] TypeName attr*` — a variable (or a port-type member).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct VarDecl {
    /// One or more names sharing the declaration.
    pub names: Vec<Ident>,
    /// Array dimensions, if `ARRAY( … ) OF` is given.
    pub dims: Option<Vec<Expr>>,
    /// The variable type (from a `TYPE` block).
    pub type_name: Ident,
    /// Overrides of the type's `DEFAULT`, `LOWER`, `UPPER`, `UNIT`.
    pub attrs: Vec<Attr>,
    /// The whole declaration.
    pub span: Span,
}

/// A declaration attribute.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Attr {
    /// Which attribute.
    pub kind: AttrKind,
    /// Keyword and value.
    pub span: Span,
}

/// The declaration attributes.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum AttrKind {
    /// `DEFAULT e`
    Default(Expr),
    /// `LOWER e`
    Lower(Expr),
    /// `UPPER e`
    Upper(Expr),
    /// `UNIT = "u"`
    Unit(StringLit),
}

/// `names AS [ARRAY(dims) OF] INLET|OUTLET PortType`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PortDecl {
    /// One or more port names.
    pub names: Vec<Ident>,
    /// Array dimensions, if `ARRAY( … ) OF` is given (an array of ports: a mixer's inlets).
    pub dims: Option<Vec<Expr>>,
    /// Inlet or outlet.
    pub direction: PortDirection,
    /// The `PORT_TYPE` name.
    pub port_type: Ident,
    /// The whole declaration.
    pub span: Span,
}

/// The direction of a port (directed streams in v1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub enum PortDirection {
    /// `INLET`
    Inlet,
    /// `OUTLET`
    Outlet,
}

/// `names AS [ARRAY(dims) OF] ModelName` — sub-model instances (in `MODEL` and `PROCESS`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct UnitDecl {
    /// One or more instance names.
    pub names: Vec<Ident>,
    /// Array dimensions, if `ARRAY( … ) OF` is given.
    pub dims: Option<Vec<Expr>>,
    /// The model instantiated.
    pub model: Ident,
    /// The whole declaration.
    pub span: Span,
}

/// A specification statement.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Spec {
    /// Which form.
    pub kind: SpecKind,
    /// The whole statement.
    pub span: Span,
}

/// The specification forms.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum SpecKind {
    /// `path := expr ;`
    Assign {
        /// What is specified.
        target: Path,
        /// Its value (may use `OLD(path)` inside `RESET`).
        value: Expr,
    },
    /// `WITHIN path DO spec* END`: the body's paths are relative to `scope`.
    Within {
        /// The scope prefix.
        scope: Path,
        /// Nested specifications.
        body: Vec<Spec>,
    },
}

/// An equation statement.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Equation {
    /// Which form.
    pub kind: EquationKind,
    /// The whole statement.
    pub span: Span,
}

/// The equation forms.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum EquationKind {
    /// `lhs = rhs ;` — the residual is `lhs - rhs`.
    Simple {
        /// Left-hand side.
        lhs: Expr,
        /// Right-hand side.
        rhs: Expr,
    },
    /// `FOR i := from TO to [STEP step] DO eqn* END` — unrolled when flattening.
    For {
        /// The loop index.
        index: Ident,
        /// First value.
        from: Expr,
        /// Last value (inclusive).
        to: Expr,
        /// The increment (1 when absent).
        step: Option<Expr>,
        /// The repeated equations.
        body: Vec<Equation>,
    },
    /// `IF cond THEN eqn* [ELSE eqn*] END`.
    If {
        /// The condition.
        condition: Expr,
        /// Equations when it holds.
        then_body: Vec<Equation>,
        /// Equations otherwise (`None` without `ELSE`).
        else_body: Option<Vec<Equation>>,
    },
    /// `WITHIN path DO eqn* END`: the body's names are relative to `scope`.
    Within {
        /// The scope prefix.
        scope: Path,
        /// Nested equations.
        body: Vec<Equation>,
    },
    /// `CASE selector OF WHEN state : … END`: the equations of the selector's current state.
    Case {
        /// The selector switched on.
        selector: Path,
        /// One branch per state, in source order.
        branches: Vec<WhenBranch>,
    },
}

/// `WHEN state : item*` in a `CASE`: the equations that hold in `state` and the transitions
/// out of it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WhenBranch {
    /// The state.
    pub state: Ident,
    /// The equations of the state, in source order.
    pub equations: Vec<Equation>,
    /// `SWITCH TO` transitions, in source order (the canonical printer writes them after the
    /// equations).
    pub switches: Vec<SwitchTo>,
    /// From `WHEN` to the branch's last item.
    pub span: Span,
}

/// `SWITCH TO state IF condition ;`: leave the enclosing `WHEN`'s state for `state` when the
/// condition becomes true.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SwitchTo {
    /// The state switched to.
    pub to: Ident,
    /// The condition (watched while the branch's state is active).
    pub condition: Expr,
    /// The whole statement.
    pub span: Span,
}

/// `from -> to ;` in `TOPOLOGY`: connects an OUTLET port to an INLET port.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Connection {
    /// The outlet port.
    pub from: Path,
    /// The inlet port.
    pub to: Path,
    /// The whole statement.
    pub span: Span,
}

/// A `TOPOLOGY` statement: a connection or a loop of them.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum TopologyItem {
    /// `from -> to ;`
    Connection(Connection),
    /// `FOR i := from TO to [STEP step] DO item* END`
    For(ConnectionLoop),
}

impl TopologyItem {
    /// The whole statement.
    pub fn span(&self) -> Span {
        match self {
            TopologyItem::Connection(c) => c.span,
            TopologyItem::For(l) => l.span,
        }
    }
}

/// `FOR i := from TO to [STEP step] DO item* END` in `TOPOLOGY`: the connections of the body for
/// every value of `i` (e.g. `T(i).Out -> T(i+1).In ;` along a train of units).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ConnectionLoop {
    /// The loop index.
    pub index: Ident,
    /// First value.
    pub from: Expr,
    /// Last value (inclusive).
    pub to: Expr,
    /// The increment (1 when absent).
    pub step: Option<Expr>,
    /// The repeated connections (and nested loops).
    pub body: Vec<TopologyItem>,
    /// From `FOR` to `END`.
    pub span: Span,
}
