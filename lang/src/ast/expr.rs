//! Expressions and paths.
//!
//! Precedence, loosest first: `OR` < `AND` < `NOT` (prefix) < comparisons (`=`, `<>`, `<`, `<=`,
//! `>`, `>=`; non-chaining) < `+ -` < `* /` < unary `-`/`+` < `^` (right-associative). So
//! `-x^2` is `-(x^2)`, `a/b/c` is `(a/b)/c`, `2^3^2` is `2^(3^2)`. Parentheses leave no node;
//! the printer re-inserts them where precedence needs them.
//!
//! A path such as `P.R101.T`, `Drum.x(3)` or `x(i+1)` is a list of segments, each a name with
//! optional index expressions. A call of a user name (`f(x)`) is syntactically a path with an
//! index; only keyword functions ([`Builtin`]) and `SIGMA`/`PRODUCT` ([`Reduction`]) are calls.

use super::Ident;
use crate::span::Span;
use serde::Serialize;

/// An expression node.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Expr {
    /// What kind of expression.
    pub kind: ExprKind,
    /// The source range (inside any surrounding parentheses).
    pub span: Span,
}

/// The expression forms.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum ExprKind {
    /// A number literal (`2`, `0.5`, `2E-3`). Integers are not distinguished from reals here.
    Number(f64),
    /// A string literal, contents without quotes.
    String(String),
    /// `TRUE` or `FALSE`.
    Bool(bool),
    /// `TIME`, the independent variable.
    Time,
    /// A reference to a parameter, variable, port member, loop index, … (resolved later).
    Path(Path),
    /// `$path`: the time derivative of a variable (variables only, never expressions).
    Derivative(Path),
    /// A prefix operator.
    Unary {
        /// The operator.
        op: UnaryOp,
        /// Its operand.
        operand: Box<Expr>,
    },
    /// An infix operator.
    Binary {
        /// The operator.
        op: BinaryOp,
        /// Left operand.
        lhs: Box<Expr>,
        /// Right operand.
        rhs: Box<Expr>,
    },
    /// A call of a built-in function (`EXP(x)`, `MIN(a, b)`, `OLD(x)`).
    Call {
        /// Which function.
        function: Builtin,
        /// The span of the function name.
        name_span: Span,
        /// The arguments (arity is checked by later stages).
        args: Vec<Expr>,
    },
    /// `SIGMA(e)` or `PRODUCT(e)`: the sum or product over the elements of an array expression.
    Reduce {
        /// Sum or product.
        op: Reduction,
        /// The span of the keyword.
        name_span: Span,
        /// The array expression.
        operand: Box<Expr>,
    },
}

/// Prefix operators.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub enum UnaryOp {
    /// `-e`
    Neg,
    /// `+e`
    Plus,
    /// `NOT e`
    Not,
}

/// Infix operators.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub enum BinaryOp {
    /// `+`
    Add,
    /// `-`
    Sub,
    /// `*`
    Mul,
    /// `/`
    Div,
    /// `^`
    Pow,
    /// `=` inside a condition (an equation's own `=` is not an operator).
    Eq,
    /// `<>`
    Ne,
    /// `<`
    Lt,
    /// `<=`
    Le,
    /// `>`
    Gt,
    /// `>=`
    Ge,
    /// `AND`
    And,
    /// `OR`
    Or,
}

impl BinaryOp {
    /// The operator as written in canonical source.
    pub fn symbol(self) -> &'static str {
        match self {
            BinaryOp::Add => "+",
            BinaryOp::Sub => "-",
            BinaryOp::Mul => "*",
            BinaryOp::Div => "/",
            BinaryOp::Pow => "^",
            BinaryOp::Eq => "=",
            BinaryOp::Ne => "<>",
            BinaryOp::Lt => "<",
            BinaryOp::Le => "<=",
            BinaryOp::Gt => ">",
            BinaryOp::Ge => ">=",
            BinaryOp::And => "AND",
            BinaryOp::Or => "OR",
        }
    }
}

/// The keyword functions of v1.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub enum Builtin {
    /// `MIN(a, b, …)`
    Min,
    /// `MAX(a, b, …)`
    Max,
    /// `EXP(x)`
    Exp,
    /// `LOG(x)`, natural logarithm
    Log,
    /// `LOG10(x)`
    Log10,
    /// `SQRT(x)`
    Sqrt,
    /// `ABS(x)`
    Abs,
    /// `SGN(x)`
    Sgn,
    /// `SIN(x)`
    Sin,
    /// `COS(x)`
    Cos,
    /// `TAN(x)`
    Tan,
    /// `TANH(x)`
    Tanh,
    /// `OLD(path)`: the value before a `RESET` (only meaningful inside `RESET`).
    Old,
}

impl Builtin {
    /// Every built-in, for lookups.
    pub const ALL: &[Builtin] = &[
        Builtin::Min,
        Builtin::Max,
        Builtin::Exp,
        Builtin::Log,
        Builtin::Log10,
        Builtin::Sqrt,
        Builtin::Abs,
        Builtin::Sgn,
        Builtin::Sin,
        Builtin::Cos,
        Builtin::Tan,
        Builtin::Tanh,
        Builtin::Old,
    ];

    /// The keyword, upper case.
    pub fn keyword(self) -> &'static str {
        match self {
            Builtin::Min => "MIN",
            Builtin::Max => "MAX",
            Builtin::Exp => "EXP",
            Builtin::Log => "LOG",
            Builtin::Log10 => "LOG10",
            Builtin::Sqrt => "SQRT",
            Builtin::Abs => "ABS",
            Builtin::Sgn => "SGN",
            Builtin::Sin => "SIN",
            Builtin::Cos => "COS",
            Builtin::Tan => "TAN",
            Builtin::Tanh => "TANH",
            Builtin::Old => "OLD",
        }
    }

    /// The built-in named by `word` (case-insensitive).
    pub fn from_keyword(word: &str) -> Option<Builtin> {
        Builtin::ALL
            .iter()
            .copied()
            .find(|b| b.keyword().eq_ignore_ascii_case(word))
    }
}

/// `SIGMA` or `PRODUCT`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub enum Reduction {
    /// `SIGMA(e)`: sum of the elements.
    Sigma,
    /// `PRODUCT(e)`: product of the elements.
    Product,
}

impl Reduction {
    /// The keyword, upper case.
    pub fn keyword(self) -> &'static str {
        match self {
            Reduction::Sigma => "SIGMA",
            Reduction::Product => "PRODUCT",
        }
    }
}

/// A dotted name with optional indices: `P.R101.T`, `Drum.x(3)`, `x(i+1, j)`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Path {
    /// At least one segment.
    pub segments: Vec<PathSegment>,
    /// The whole path.
    pub span: Span,
}

impl Path {
    /// The path without indices, segments joined by `.` (e.g. `"P.R101.T"`).
    pub fn dotted(&self) -> String {
        let names: Vec<&str> = self.segments.iter().map(|s| s.name.name.as_str()).collect();
        names.join(".")
    }
}

/// One segment of a [`Path`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PathSegment {
    /// The name.
    pub name: Ident,
    /// Index expressions in `( … )`, empty when absent.
    pub indices: Vec<Expr>,
    /// Name and indices.
    pub span: Span,
}
