//! Lowering syntax-tree expressions into the [`ExprArena`](crate::expr::ExprArena).
//!
//! A lowered expression is a [`Value`]: a scalar node or an array of nodes (a whole array
//! variable, `x` for `x AS ARRAY(3) OF …`). Arithmetic on arrays is element-wise with scalars
//! broadcast; SIGMA and PRODUCT reduce arrays to scalars (inside their operand, `T.q` over a
//! unit array `T` is the array of `q` of all units, see [`super::over_units`]). Structural expressions (array sizes,
//! FOR ranges, indices, parameter defaults, ASSIGN values) are lowered in [`Mode::Constant`],
//! where REAL parameters are inlined as their values and variables are errors; the folding
//! builder then leaves a constant. Division by a constant zero is diagnosed here (`E113`),
//! because the arena deliberately leaves `1/0` unfolded.

use super::Flattener;
use super::codes;
use super::scope::Target;
use crate::expr::{CmpOp, CondId, ExprId, UnaryOp};
use crate::resolve::codes as rcodes;
use gmpc_lang::ast::{BinaryOp, Builtin, Expr, ExprKind, Reduction, UnaryOp as AstUnary};

/// How names are lowered.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Mode {
    /// Equations: variables, derivatives, symbolic parameters.
    Equation,
    /// Compile-time values: parameters inlined, no variables.
    Constant,
    /// RESET values: like equations, and `OLD(v)` allowed.
    Reset,
}

/// Where an expression is lowered: the instance scope, the FOR indices in force, the mode.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Ctx<'s> {
    pub scope: u32,
    pub loops: &'s [(&'s str, f64)],
    pub mode: Mode,
}

impl<'s> Ctx<'s> {
    /// The same scope and loops in another mode.
    pub fn with_mode(self, mode: Mode) -> Ctx<'s> {
        Ctx { mode, ..self }
    }
}

/// A lowered expression: a scalar or a row-major array.
#[derive(Clone, Debug)]
pub(crate) enum Value {
    Scalar(ExprId),
    Array(Vec<usize>, Vec<ExprId>),
}

impl Value {
    fn dims(&self) -> &[usize] {
        match self {
            Value::Scalar(_) => &[],
            Value::Array(d, _) => d,
        }
    }
    /// The elements (one for a scalar).
    pub fn elements(&self) -> &[ExprId] {
        match self {
            Value::Scalar(e) => std::slice::from_ref(e),
            Value::Array(_, v) => v,
        }
    }
}

impl<'a> Flattener<'a> {
    /// Lowers an expression that must be a scalar.
    pub(crate) fn lower_scalar(&mut self, ctx: &Ctx<'_>, e: &Expr) -> Option<ExprId> {
        match self.lower(ctx, e)? {
            Value::Scalar(x) => Some(x),
            Value::Array(dims, _) => {
                self.error(
                    codes::SHAPE_MISMATCH,
                    e.span,
                    format!("an array of shape {dims:?} is used where a scalar is expected"),
                );
                None
            }
        }
    }

    /// Evaluates a compile-time constant.
    pub(crate) fn eval_const(&mut self, ctx: &Ctx<'_>, e: &Expr, what: &str) -> Option<f64> {
        let x = self.lower_scalar(&ctx.with_mode(Mode::Constant), e)?;
        match self.arena.as_constant(x) {
            Some(v) => Some(v),
            None => {
                self.error(
                    codes::NOT_CONSTANT,
                    e.span,
                    format!("{what} must be a finite value known at compile time"),
                );
                None
            }
        }
    }

    /// Evaluates a compile-time integer (`E115` when the value is not an integer).
    pub(crate) fn eval_int(&mut self, ctx: &Ctx<'_>, e: &Expr, what: &str) -> Option<i64> {
        let v = self.eval_const(ctx, e, what)?;
        if v.fract() != 0.0 || v.abs() > 1e15 {
            self.error(
                codes::NON_INTEGER_RANGE,
                e.span,
                format!("{what} must be an integer, but is {v}"),
            );
            return None;
        }
        Some(v as i64)
    }

    /// Lowers an expression to a scalar or array value.
    pub(crate) fn lower(&mut self, ctx: &Ctx<'_>, e: &Expr) -> Option<Value> {
        match &e.kind {
            ExprKind::Number(v) => Some(Value::Scalar(self.arena.constant(*v))),
            ExprKind::String(_) => {
                self.error(codes::BAD_VALUE, e.span, "a string is not a number");
                None
            }
            ExprKind::Bool(_) => {
                self.not_a_number(e);
                None
            }
            ExprKind::Time => {
                if ctx.mode == Mode::Constant {
                    self.error(
                        codes::NOT_CONSTANT,
                        e.span,
                        "TIME is not known at compile time",
                    );
                    return None;
                }
                Some(Value::Scalar(self.arena.time()))
            }
            ExprKind::Path(path) => {
                let target = self.resolve(ctx, path)?;
                self.target_value(ctx, target, e)
            }
            ExprKind::Derivative(path) => self.lower_derivative(ctx, path, e),
            ExprKind::Unary { op, operand } => match op {
                AstUnary::Neg => {
                    let v = self.lower(ctx, operand)?;
                    Some(self.map(v, |f, x| f.arena.neg(x)))
                }
                AstUnary::Plus => self.lower(ctx, operand),
                AstUnary::Not => {
                    self.not_a_number(e);
                    None
                }
            },
            ExprKind::Binary { op, lhs, rhs } => self.lower_binary(ctx, *op, lhs, rhs, e),
            ExprKind::Call { function, args, .. } => self.lower_call(ctx, *function, args, e),
            ExprKind::Reduce { op, operand, .. } => {
                self.reductions += 1;
                let v = self.lower(ctx, operand);
                self.reductions -= 1;
                let v = v?;
                let elems = v.elements().to_vec();
                Some(Value::Scalar(match op {
                    Reduction::Sigma => self.arena.sum(elems),
                    Reduction::Product => self.arena.product(elems),
                }))
            }
        }
    }

    fn not_a_number(&mut self, e: &Expr) {
        self.error(
            codes::NOT_A_NUMBER,
            e.span,
            "a condition is used where a number is expected",
        );
    }

    fn target_value(&mut self, ctx: &Ctx<'_>, target: Target, e: &Expr) -> Option<Value> {
        let constant = ctx.mode == Mode::Constant;
        let shaped = |dims: Vec<usize>, elems: Vec<ExprId>| {
            if dims.is_empty() {
                Value::Scalar(elems[0])
            } else {
                Value::Array(dims, elems)
            }
        };
        match target {
            Target::Const(v) => Some(Value::Scalar(self.arena.constant(v))),
            Target::Consts { dims, values } => {
                let elems = values.iter().map(|&v| self.arena.constant(v)).collect();
                Some(shaped(dims, elems))
            }
            Target::Params { dims, ids, values } => {
                let elems = if constant {
                    values.iter().map(|&v| self.arena.constant(v)).collect()
                } else {
                    ids.iter().map(|&p| self.arena.param(p)).collect()
                };
                Some(shaped(dims, elems))
            }
            Target::Vars { dims, ids } => {
                if constant {
                    self.error(
                        codes::NOT_CONSTANT,
                        e.span,
                        "a variable is not known at compile time",
                    );
                    return None;
                }
                if let Some(&v) = ids.iter().find(|&&v| self.selector_of(v).is_some()) {
                    self.refuse_selector(
                        v,
                        e.span,
                        "used as a value (switch equations on it with CASE)",
                    );
                    return None;
                }
                let elems = ids.iter().map(|&v| self.arena.var(v)).collect();
                Some(shaped(dims, elems))
            }
            Target::Port | Target::Instance(_) => {
                self.error(
                    rcodes::WRONG_KIND,
                    e.span,
                    "a port or unit is used where a value is expected",
                );
                None
            }
        }
    }

    fn lower_derivative(
        &mut self,
        ctx: &Ctx<'_>,
        path: &gmpc_lang::ast::Path,
        e: &Expr,
    ) -> Option<Value> {
        if ctx.mode == Mode::Constant {
            self.error(
                codes::NOT_CONSTANT,
                e.span,
                "a derivative is not known at compile time",
            );
            return None;
        }
        match self.resolve(ctx, path)? {
            Target::Vars { dims, ids } => {
                let elems: Vec<ExprId> = ids.iter().map(|&v| self.arena.der(v)).collect();
                Some(if dims.is_empty() {
                    Value::Scalar(elems[0])
                } else {
                    Value::Array(dims, elems)
                })
            }
            _ => {
                self.error(
                    codes::DERIVATIVE_OF_NON_VARIABLE,
                    path.span,
                    format!("`${}`: `$` applies to variables only", path.dotted()),
                );
                None
            }
        }
    }

    fn map(&mut self, v: Value, mut f: impl FnMut(&mut Self, ExprId) -> ExprId) -> Value {
        match v {
            Value::Scalar(x) => Value::Scalar(f(self, x)),
            Value::Array(d, xs) => Value::Array(d, xs.into_iter().map(|x| f(self, x)).collect()),
        }
    }

    /// Element-wise combination with scalar broadcasting.
    pub(crate) fn zip(
        &mut self,
        a: Value,
        b: Value,
        span: gmpc_lang::Span,
        mut f: impl FnMut(&mut Self, ExprId, ExprId) -> ExprId,
    ) -> Option<Value> {
        match (a, b) {
            (Value::Scalar(x), Value::Scalar(y)) => Some(Value::Scalar(f(self, x, y))),
            (Value::Scalar(x), Value::Array(d, ys)) => Some(Value::Array(
                d,
                ys.into_iter().map(|y| f(self, x, y)).collect(),
            )),
            (Value::Array(d, xs), Value::Scalar(y)) => Some(Value::Array(
                d,
                xs.into_iter().map(|x| f(self, x, y)).collect(),
            )),
            (Value::Array(d, xs), Value::Array(d2, ys)) => {
                if d != d2 {
                    self.error(
                        codes::SHAPE_MISMATCH,
                        span,
                        format!("arrays of shapes {d:?} and {d2:?} are combined element-wise"),
                    );
                    return None;
                }
                Some(Value::Array(
                    d,
                    xs.into_iter().zip(ys).map(|(x, y)| f(self, x, y)).collect(),
                ))
            }
        }
    }

    fn lower_binary(
        &mut self,
        ctx: &Ctx<'_>,
        op: BinaryOp,
        lhs: &Expr,
        rhs: &Expr,
        e: &Expr,
    ) -> Option<Value> {
        let combine: fn(&mut crate::expr::ExprArena, ExprId, ExprId) -> ExprId = match op {
            BinaryOp::Add => |a, x, y| a.add(x, y),
            BinaryOp::Sub => |a, x, y| a.sub(x, y),
            BinaryOp::Mul => |a, x, y| a.mul(x, y),
            BinaryOp::Div => |a, x, y| a.div(x, y),
            BinaryOp::Pow => |a, x, y| a.pow(x, y),
            _ => {
                self.not_a_number(e);
                return None;
            }
        };
        let a = self.lower(ctx, lhs);
        let b = self.lower(ctx, rhs);
        let (a, b) = (a?, b?);
        if op == BinaryOp::Div
            && b.elements()
                .iter()
                .any(|&y| self.arena.as_constant(y) == Some(0.0))
        {
            self.push(
                gmpc_lang::Diagnostic::error(codes::DIVISION_BY_ZERO, rhs.span, "division by zero")
                    .with_label("this divisor is the constant 0"),
            );
            return None;
        }
        let _ = a.dims();
        self.zip(a, b, e.span, |f, x, y| combine(&mut f.arena, x, y))
    }

    fn lower_call(
        &mut self,
        ctx: &Ctx<'_>,
        function: Builtin,
        args: &[Expr],
        e: &Expr,
    ) -> Option<Value> {
        let unary = match function {
            Builtin::Exp => Some(UnaryOp::Exp),
            Builtin::Log => Some(UnaryOp::Ln),
            Builtin::Log10 => Some(UnaryOp::Log10),
            Builtin::Sqrt => Some(UnaryOp::Sqrt),
            Builtin::Abs => Some(UnaryOp::Abs),
            Builtin::Sgn => Some(UnaryOp::Sgn),
            Builtin::Sin => Some(UnaryOp::Sin),
            Builtin::Cos => Some(UnaryOp::Cos),
            Builtin::Tan => Some(UnaryOp::Tan),
            Builtin::Tanh => Some(UnaryOp::Tanh),
            Builtin::Min | Builtin::Max | Builtin::Old => None,
        };
        if let Some(op) = unary {
            if args.len() != 1 {
                self.bad_arity(function, "one argument", args.len(), e);
                return None;
            }
            let v = self.lower(ctx, &args[0])?;
            return Some(self.map(v, |f, x| f.arena.unary(op, x)));
        }
        match function {
            Builtin::Min | Builtin::Max => {
                if args.len() < 2 {
                    self.bad_arity(function, "at least two arguments", args.len(), e);
                    return None;
                }
                let mut acc = self.lower(ctx, &args[0])?;
                for arg in &args[1..] {
                    let v = self.lower(ctx, arg)?;
                    acc = self.zip(acc, v, e.span, |f, x, y| {
                        if function == Builtin::Min {
                            f.arena.min(x, y)
                        } else {
                            f.arena.max(x, y)
                        }
                    })?;
                }
                Some(acc)
            }
            _ => self.lower_old(ctx, args, e),
        }
    }

    /// `OLD(v)` inside RESET: the pre-reset value, i.e. the variable itself evaluated before the
    /// reset is applied.
    fn lower_old(&mut self, ctx: &Ctx<'_>, args: &[Expr], e: &Expr) -> Option<Value> {
        if ctx.mode != Mode::Reset {
            self.error(
                codes::BAD_CALL,
                e.span,
                "OLD(…) is only allowed in RESET values",
            );
            return None;
        }
        if args.len() != 1 {
            self.bad_arity(Builtin::Old, "one argument", args.len(), e);
            return None;
        }
        match &args[0].kind {
            ExprKind::Path(_) => self.lower(&ctx.with_mode(Mode::Equation), &args[0]),
            _ => {
                self.error(codes::BAD_CALL, args[0].span, "OLD takes a variable");
                None
            }
        }
    }

    fn bad_arity(&mut self, function: Builtin, expected: &str, got: usize, e: &Expr) {
        self.error(
            codes::BAD_CALL,
            e.span,
            format!("{} takes {expected}, {got} given", function.keyword()),
        );
    }

    /// Lowers a condition (IF, CONTINUE UNTIL).
    pub(crate) fn lower_cond(&mut self, ctx: &Ctx<'_>, e: &Expr) -> Option<CondId> {
        match &e.kind {
            ExprKind::Bool(b) => Some(self.arena.bool_const(*b)),
            ExprKind::Unary {
                op: AstUnary::Not,
                operand,
            } => {
                let c = self.lower_cond(ctx, operand)?;
                Some(self.arena.not(c))
            }
            ExprKind::Binary { op, lhs, rhs } => {
                if matches!(op, BinaryOp::And | BinaryOp::Or) {
                    let a = self.lower_cond(ctx, lhs);
                    let b = self.lower_cond(ctx, rhs);
                    let (a, b) = (a?, b?);
                    return Some(if *op == BinaryOp::And {
                        self.arena.and(a, b)
                    } else {
                        self.arena.or(a, b)
                    });
                }
                let cmp = match op {
                    BinaryOp::Eq => CmpOp::Eq,
                    BinaryOp::Ne => CmpOp::Ne,
                    BinaryOp::Lt => CmpOp::Lt,
                    BinaryOp::Le => CmpOp::Le,
                    BinaryOp::Gt => CmpOp::Gt,
                    BinaryOp::Ge => CmpOp::Ge,
                    _ => return self.cond_expected(e),
                };
                let a = self.lower_scalar(ctx, lhs);
                let b = self.lower_scalar(ctx, rhs);
                let (a, b) = (a?, b?);
                Some(self.arena.compare(cmp, a, b))
            }
            ExprKind::Path(path) => match self.resolve(ctx, path)? {
                // A LOGICAL parameter (structural, stored as 0/1).
                Target::Const(v) => Some(self.arena.bool_const(v != 0.0)),
                _ => self.cond_expected(e),
            },
            _ => self.cond_expected(e),
        }
    }

    fn cond_expected(&mut self, e: &Expr) -> Option<CondId> {
        self.error(
            codes::NOT_A_NUMBER,
            e.span,
            "a number is used where a condition is expected",
        );
        None
    }
}
