//! Dimensional analysis over an abstract expression interface.
//!
//! Why a trait: the expression arena belongs to another stage; it implements [`DimensionalExpr`]
//! (one method that shows a node), and this engine infers dimensions without knowing its types.
//! Errors carry the offending node's id so the caller can point at its source span.
//!
//! Rules: `+`, `-`, `MIN`, `MAX` and the two sides of an equation need equal dimensions; `*` and `/`
//! combine them; `a^b` needs a dimensionless `b`, and when `a` has a dimension, `b` must be a
//! constant that is a small rational (so `x^0.5` works, `x^y` does not); `EXP`, `LOG`, `LOG10`,
//! `SIN`, `COS`, `TAN`, `TANH` need dimensionless arguments; `SQRT` halves exponents; `ABS` keeps
//! the dimension, `SGN` is dimensionless; `$x` has the dimension of `x` per second; `TIME` is in
//! seconds. Literals are dimensionless, with one deliberate exception: the literal `0` takes any
//! dimension ([`Inferred::Zero`]), so `F_in - F_out = 0` checks without writing units on zero.
//!
//! The traversal is iterative (explicit stacks), so deep expression chains (long `SIGMA` sums)
//! cannot overflow the stack.

use std::fmt;

use super::dimension::Dimension;
use super::rational::Rational;

/// Built-in functions with dimension rules.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Function {
    /// `EXP`
    Exp,
    /// `LOG`
    Log,
    /// `LOG10`
    Log10,
    /// `SQRT`
    Sqrt,
    /// `ABS`
    Abs,
    /// `SGN`
    Sgn,
    /// `SIN`
    Sin,
    /// `COS`
    Cos,
    /// `TAN`
    Tan,
    /// `TANH`
    Tanh,
    /// `MIN`
    Min,
    /// `MAX`
    Max,
}

impl Function {
    /// The language keyword.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Exp => "EXP",
            Self::Log => "LOG",
            Self::Log10 => "LOG10",
            Self::Sqrt => "SQRT",
            Self::Abs => "ABS",
            Self::Sgn => "SGN",
            Self::Sin => "SIN",
            Self::Cos => "COS",
            Self::Tan => "TAN",
            Self::Tanh => "TANH",
            Self::Min => "MIN",
            Self::Max => "MAX",
        }
    }

    fn evaluate(self, args: &[f64]) -> f64 {
        let x = args[0];
        match self {
            Self::Exp => x.exp(),
            Self::Log => x.ln(),
            Self::Log10 => x.log10(),
            Self::Sqrt => x.sqrt(),
            Self::Abs => x.abs(),
            Self::Sgn => x.signum(),
            Self::Sin => x.sin(),
            Self::Cos => x.cos(),
            Self::Tan => x.tan(),
            Self::Tanh => x.tanh(),
            Self::Min => args.iter().copied().fold(f64::INFINITY, f64::min),
            Self::Max => args.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        }
    }
}

impl fmt::Display for Function {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One expression node as the engine sees it; children are the implementor's ids.
#[derive(Debug, Clone, Copy)]
pub enum DimNode<'a, Id> {
    /// A numeric literal (dimensionless; `0` takes any dimension).
    Number(f64),
    /// A variable or parameter of known dimension, with its value if it is a known constant
    /// (needed when it is used as an exponent).
    Quantity {
        /// Its dimension.
        dimension: Dimension,
        /// Its value, if constant.
        value: Option<f64>,
    },
    /// `TIME` (seconds).
    Time,
    /// `$x`: the time derivative of the child.
    Derivative(Id),
    /// Unary minus.
    Neg(Id),
    /// `a + b`
    Add(Id, Id),
    /// `a - b`
    Sub(Id, Id),
    /// `a * b`
    Mul(Id, Id),
    /// `a / b`
    Div(Id, Id),
    /// `a ^ b`
    Pow(Id, Id),
    /// A built-in function applied to arguments.
    Call(Function, &'a [Id]),
}

/// An expression store the engine can read.
pub trait DimensionalExpr {
    /// Node handle (e.g. an arena index).
    type Id: Copy;
    /// The node `id`.
    fn node(&self, id: Self::Id) -> DimNode<'_, Self::Id>;
}

/// The inferred dimension of an expression.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Inferred {
    /// A literal zero (or a product with one): compatible with every dimension.
    Zero,
    /// A definite dimension and, when the expression is constant, its value.
    Dim {
        /// The dimension.
        dimension: Dimension,
        /// The value, when constant.
        value: Option<f64>,
    },
}

impl Inferred {
    /// The dimension, `None` for [`Inferred::Zero`].
    #[must_use]
    pub fn dimension(&self) -> Option<Dimension> {
        match self {
            Self::Zero => None,
            Self::Dim { dimension, .. } => Some(*dimension),
        }
    }

    fn value(&self) -> Option<f64> {
        match self {
            Self::Zero => Some(0.0),
            Self::Dim { value, .. } => *value,
        }
    }

    fn dim_or_one(&self) -> Dimension {
        self.dimension().unwrap_or(Dimension::DIMENSIONLESS)
    }

    fn is_dimensionless(&self) -> bool {
        self.dimension().is_none_or(|d| d.is_dimensionless())
    }
}

/// A dimension error at node `at` of the caller's expression store.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DimensionError<Id> {
    /// The operands of `+`, `-`, `MIN` or `MAX` differ.
    #[error("dimension mismatch in '{operation}': {left} versus {right}")]
    Mismatch {
        /// The node.
        at: Id,
        /// `+`, `-`, `MIN` or `MAX`.
        operation: &'static str,
        /// Dimension of the left (first) operand.
        left: Dimension,
        /// Dimension of the offending operand.
        right: Dimension,
    },
    /// The two sides of an equation differ.
    #[error("the two sides of the equation differ: left side is {lhs}, right side is {rhs}")]
    Equation {
        /// Dimension of the left side.
        lhs: Dimension,
        /// Dimension of the right side.
        rhs: Dimension,
    },
    /// A function that needs a dimensionless argument got a dimension.
    #[error("the argument of {function} must be dimensionless, but is {dimension}")]
    NotDimensionless {
        /// The call node.
        at: Id,
        /// The function.
        function: Function,
        /// The argument's dimension.
        dimension: Dimension,
    },
    /// An exponent with a dimension.
    #[error("an exponent must be dimensionless, but is {exponent}")]
    DimensionedExponent {
        /// The power node.
        at: Id,
        /// The exponent's dimension.
        exponent: Dimension,
    },
    /// A dimensioned base raised to a non-constant exponent.
    #[error("{base} raised to a non-constant exponent has no fixed dimension")]
    NonConstantExponent {
        /// The power node.
        at: Id,
        /// The base's dimension.
        base: Dimension,
    },
    /// A dimensioned base raised to a constant that is not a small rational.
    #[error("{base} raised to {exponent} is not a rational power")]
    IrrationalExponent {
        /// The power node.
        at: Id,
        /// The base's dimension.
        base: Dimension,
        /// The exponent value.
        exponent: f64,
    },
    /// A function called with the wrong number of arguments.
    #[error("{function} takes {expected} argument(s), got {found}")]
    Arity {
        /// The call node.
        at: Id,
        /// The function.
        function: Function,
        /// Expected count (minimum for MIN/MAX).
        expected: usize,
        /// Given count.
        found: usize,
    },
    /// An exponent grew beyond the representable range.
    #[error("dimension exponent overflow")]
    Overflow {
        /// The node.
        at: Id,
    },
}

/// Infers the dimension of `root`.
///
/// # Errors
/// The first dimension error found, in evaluation order (left to right).
pub fn infer<E: DimensionalExpr>(
    store: &E,
    root: E::Id,
) -> Result<Inferred, DimensionError<E::Id>> {
    enum Task<Id> {
        Visit(Id),
        Combine(Id),
    }
    let mut tasks = vec![Task::Visit(root)];
    let mut values: Vec<Inferred> = Vec::new();
    while let Some(task) = tasks.pop() {
        match task {
            Task::Visit(id) => {
                let node = store.node(id);
                if let Some(leaf) = leaf_value(&node) {
                    values.push(leaf);
                    continue;
                }
                tasks.push(Task::Combine(id));
                // Children pushed in reverse so they are evaluated (and pushed) left to right.
                match node {
                    DimNode::Derivative(a) | DimNode::Neg(a) => tasks.push(Task::Visit(a)),
                    DimNode::Add(a, b)
                    | DimNode::Sub(a, b)
                    | DimNode::Mul(a, b)
                    | DimNode::Div(a, b)
                    | DimNode::Pow(a, b) => {
                        tasks.push(Task::Visit(b));
                        tasks.push(Task::Visit(a));
                    }
                    DimNode::Call(_, args) => {
                        tasks.extend(args.iter().rev().map(|&a| Task::Visit(a)));
                    }
                    DimNode::Number(_) | DimNode::Quantity { .. } | DimNode::Time => {}
                }
            }
            Task::Combine(id) => {
                let node = store.node(id);
                let arity = match node {
                    DimNode::Derivative(_) | DimNode::Neg(_) => 1,
                    DimNode::Call(_, args) => args.len(),
                    _ => 2,
                };
                let operands = values.split_off(values.len() - arity);
                values.push(combine(id, &node, &operands)?);
            }
        }
    }
    Ok(values.pop().expect("invariant: the root leaves one value"))
}

/// Checks that both sides of `lhs = rhs` have the same dimension and returns it
/// (`None` when both sides are literal zeros).
///
/// # Errors
/// An error inside either side, or [`DimensionError::Equation`] naming both dimensions.
pub fn check_equation<E: DimensionalExpr>(
    store: &E,
    lhs: E::Id,
    rhs: E::Id,
) -> Result<Option<Dimension>, DimensionError<E::Id>> {
    let left = infer(store, lhs)?;
    let right = infer(store, rhs)?;
    match (left.dimension(), right.dimension()) {
        (Some(l), Some(r)) if l != r => Err(DimensionError::Equation { lhs: l, rhs: r }),
        (l, r) => Ok(l.or(r)),
    }
}

fn leaf_value<Id>(node: &DimNode<'_, Id>) -> Option<Inferred> {
    match *node {
        DimNode::Number(0.0) => Some(Inferred::Zero),
        DimNode::Number(v) => Some(Inferred::Dim {
            dimension: Dimension::DIMENSIONLESS,
            value: Some(v),
        }),
        DimNode::Quantity { dimension, value } => Some(Inferred::Dim { dimension, value }),
        DimNode::Time => Some(Inferred::Dim {
            dimension: Dimension::TIME,
            value: None,
        }),
        _ => None,
    }
}

fn dim(dimension: Dimension, value: Option<f64>) -> Inferred {
    Inferred::Dim { dimension, value }
}

fn both(a: &Inferred, b: &Inferred, f: impl Fn(f64, f64) -> f64) -> Option<f64> {
    Some(f(a.value()?, b.value()?))
}

fn combine<Id: Copy>(
    at: Id,
    node: &DimNode<'_, Id>,
    operands: &[Inferred],
) -> Result<Inferred, DimensionError<Id>> {
    let overflow = || DimensionError::Overflow { at };
    match *node {
        DimNode::Neg(_) => Ok(match operands[0] {
            Inferred::Zero => Inferred::Zero,
            Inferred::Dim { dimension, value } => dim(dimension, value.map(|v| -v)),
        }),
        DimNode::Derivative(_) => Ok(dim(
            operands[0]
                .dim_or_one()
                .checked_div(&Dimension::TIME)
                .ok_or_else(overflow)?,
            None,
        )),
        DimNode::Add(..) => unify(at, "+", operands, |a, b| a + b),
        DimNode::Sub(..) => unify(at, "-", operands, |a, b| a - b),
        DimNode::Mul(..) => {
            let (a, b) = (&operands[0], &operands[1]);
            if matches!(a, Inferred::Zero) || matches!(b, Inferred::Zero) {
                return Ok(Inferred::Zero);
            }
            let d = a
                .dim_or_one()
                .checked_mul(&b.dim_or_one())
                .ok_or_else(overflow)?;
            Ok(dim(d, both(a, b, |x, y| x * y)))
        }
        DimNode::Div(..) => {
            let (a, b) = (&operands[0], &operands[1]);
            if matches!(a, Inferred::Zero) {
                return Ok(Inferred::Zero);
            }
            let d = a
                .dim_or_one()
                .checked_div(&b.dim_or_one())
                .ok_or_else(overflow)?;
            Ok(dim(d, both(a, b, |x, y| x / y)))
        }
        DimNode::Pow(..) => power(at, &operands[0], &operands[1]),
        DimNode::Call(function, _) => call(at, function, operands),
        DimNode::Number(_) | DimNode::Quantity { .. } | DimNode::Time => {
            Ok(leaf_value(node).expect("invariant: leaves always have a value"))
        }
    }
}

fn unify<Id: Copy>(
    at: Id,
    operation: &'static str,
    operands: &[Inferred],
    f: impl Fn(f64, f64) -> f64,
) -> Result<Inferred, DimensionError<Id>> {
    let mut acc = operands[0];
    for b in &operands[1..] {
        acc = match (acc, *b) {
            (Inferred::Zero, Inferred::Zero) => Inferred::Zero,
            (Inferred::Zero, Inferred::Dim { dimension, value }) => {
                dim(dimension, value.map(|v| f(0.0, v)))
            }
            (Inferred::Dim { dimension, value }, Inferred::Zero) => {
                dim(dimension, value.map(|v| f(v, 0.0)))
            }
            (
                Inferred::Dim {
                    dimension: l,
                    value: lv,
                },
                Inferred::Dim {
                    dimension: r,
                    value: rv,
                },
            ) => {
                if l != r {
                    return Err(DimensionError::Mismatch {
                        at,
                        operation,
                        left: l,
                        right: r,
                    });
                }
                dim(l, lv.zip(rv).map(|(x, y)| f(x, y)))
            }
        };
    }
    Ok(acc)
}

fn power<Id: Copy>(
    at: Id,
    base: &Inferred,
    exponent: &Inferred,
) -> Result<Inferred, DimensionError<Id>> {
    if let Some(e) = exponent.dimension()
        && !e.is_dimensionless()
    {
        return Err(DimensionError::DimensionedExponent { at, exponent: e });
    }
    let value = both(base, exponent, f64::powf);
    let base_dim = match base {
        Inferred::Zero => return Ok(Inferred::Zero),
        Inferred::Dim { dimension, .. } if dimension.is_dimensionless() => {
            return Ok(dim(Dimension::DIMENSIONLESS, value));
        }
        Inferred::Dim { dimension, .. } => *dimension,
    };
    let Some(e) = exponent.value() else {
        return Err(DimensionError::NonConstantExponent { at, base: base_dim });
    };
    let rational = Rational::approximate(e, 1000).ok_or(DimensionError::IrrationalExponent {
        at,
        base: base_dim,
        exponent: e,
    })?;
    let d = base_dim
        .checked_pow(rational)
        .ok_or(DimensionError::Overflow { at })?;
    Ok(dim(d, value))
}

fn call<Id: Copy>(
    at: Id,
    function: Function,
    operands: &[Inferred],
) -> Result<Inferred, DimensionError<Id>> {
    let variadic = matches!(function, Function::Min | Function::Max);
    if (variadic && operands.is_empty()) || (!variadic && operands.len() != 1) {
        return Err(DimensionError::Arity {
            at,
            function,
            expected: 1,
            found: operands.len(),
        });
    }
    let values: Option<Vec<f64>> = operands.iter().map(Inferred::value).collect();
    let value = values.map(|v| function.evaluate(&v));
    let arg = &operands[0];
    match function {
        Function::Exp
        | Function::Log
        | Function::Log10
        | Function::Sin
        | Function::Cos
        | Function::Tan
        | Function::Tanh => {
            if !arg.is_dimensionless() {
                return Err(DimensionError::NotDimensionless {
                    at,
                    function,
                    dimension: arg.dim_or_one(),
                });
            }
            Ok(dim(Dimension::DIMENSIONLESS, value))
        }
        Function::Sgn => Ok(dim(Dimension::DIMENSIONLESS, value)),
        Function::Abs => Ok(match arg {
            Inferred::Zero => Inferred::Zero,
            Inferred::Dim { dimension, .. } => dim(*dimension, value),
        }),
        Function::Sqrt => Ok(match arg {
            Inferred::Zero => Inferred::Zero,
            Inferred::Dim { dimension, .. } => dim(
                dimension
                    .checked_pow(Rational::new(1, 2).expect("invariant: 1/2 is a rational"))
                    .ok_or(DimensionError::Overflow { at })?,
                value,
            ),
        }),
        Function::Min | Function::Max => {
            let name = function.name();
            let unified = unify(at, name, operands, |a, _| a)?;
            Ok(match unified {
                Inferred::Zero => Inferred::Zero,
                Inferred::Dim { dimension, .. } => dim(dimension, value),
            })
        }
    }
}
