//! The syntax tree of a `.gpm` file. It mirrors the source closely (no name resolution, no
//! desugaring beyond operator precedence): a [`File`] is a list of [`Item`]s — `USE`, `TYPE`
//! blocks, `PORT_TYPE`s, `MODEL`s and `PROCESS`es. Every node carries a [`Span`]; keywords are
//! case-insensitive in the source and normalised here, identifiers keep their case.
//!
//! Stability: after the first release of this module the tree only grows (new variants or
//! fields); nothing is renamed, so later stages can rely on it.
//!
//! Layout: [`expr`] holds expressions and paths, [`model`] the declarations of `TYPE`,
//! `PORT_TYPE` and `MODEL` with equations and specifications, [`process`] the `PROCESS` sections
//! with controllers and schedules.

pub mod expr;
pub mod model;
pub mod process;

pub use expr::{BinaryOp, Builtin, Expr, ExprKind, Path, PathSegment, Reduction, UnaryOp};
pub use model::{
    Attr, AttrKind, Connection, ConnectionLoop, Equation, EquationKind, Model, ModelSection,
    ParamDecl, ParamKind, PortDecl, PortDirection, PortType, Section, SelectorDecl, Spec, SpecKind,
    SwitchTo, TopologyItem, TypeBlock, TypeDef, UnitDecl, VarDecl, WhenBranch,
};
pub use process::{
    ControlAttr, ControlAttrKind, Controller, ControllerItem, ControllerItemKind, ControllerRole,
    Initial, InitialKind, LinItem, LinItemKind, Linearise, Process, ProcessSection, Schedule, Task,
    TaskKind,
};

use crate::span::Span;
use serde::Serialize;

/// A whole source file.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct File {
    /// Top-level items in source order.
    pub items: Vec<Item>,
    /// The whole file.
    pub span: Span,
}

/// A top-level item.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum Item {
    /// `USE "lib.gpm" ;`
    Use(Use),
    /// `TYPE … END`: a block of variable types.
    Types(TypeBlock),
    /// `PORT_TYPE name … END`.
    PortType(PortType),
    /// `MODEL name [EXTENDS base] … END`.
    Model(Model),
    /// `PROCESS name … END`.
    Process(Process),
}

impl Item {
    /// The item's span.
    pub fn span(&self) -> Span {
        match self {
            Item::Use(u) => u.span,
            Item::Types(t) => t.span,
            Item::PortType(p) => p.span,
            Item::Model(m) => m.span,
            Item::Process(p) => p.span,
        }
    }
}

/// `USE "path" ;` — imports a library file.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Use {
    /// The library path as written (quotes removed).
    pub path: StringLit,
    /// From `USE` to `;`.
    pub span: Span,
}

/// A name as written (case-sensitive).
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize)]
pub struct Ident {
    /// The identifier text.
    pub name: String,
    /// Where it is written.
    pub span: Span,
}

/// A string literal. `value` holds the contents without the quotes; `""` inside a string
/// stands for one `"`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct StringLit {
    /// The decoded contents.
    pub value: String,
    /// The literal including its quotes.
    pub span: Span,
}
