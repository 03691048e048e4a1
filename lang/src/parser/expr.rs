//! Expressions: operator precedence by precedence climbing over the flat `expr`/`cond`
//! sequences of the grammar (prefix operators, primaries, infix operators), and the primaries
//! (numbers, paths, calls, …). Recursion depth is bounded by the pre-scan's limits.

use super::Rule;
use super::build::Builder;
use crate::ast::{BinaryOp, Builtin, Expr, ExprKind, Ident, Path, PathSegment, Reduction, UnaryOp};
use crate::diagnostic::{Diagnostic, codes};
use pest::iterators::Pair;
use std::iter::Peekable;

// Binding powers, loosest first (see the `ast::expr` module docs).
pub(super) const NOT_POWER: u8 = 3;
pub(super) const NEG_POWER: u8 = 7;

/// The binding power of an infix operator.
pub(super) fn power(op: BinaryOp) -> u8 {
    match op {
        BinaryOp::Or => 1,
        BinaryOp::And => 2,
        BinaryOp::Eq | BinaryOp::Ne | BinaryOp::Lt | BinaryOp::Le | BinaryOp::Gt | BinaryOp::Ge => {
            4
        }
        BinaryOp::Add | BinaryOp::Sub => 5,
        BinaryOp::Mul | BinaryOp::Div => 6,
        BinaryOp::Pow => 8,
    }
}

fn binary_op(text: &str) -> BinaryOp {
    match text {
        "+" => BinaryOp::Add,
        "-" => BinaryOp::Sub,
        "*" => BinaryOp::Mul,
        "/" => BinaryOp::Div,
        "^" => BinaryOp::Pow,
        "=" => BinaryOp::Eq,
        "<>" => BinaryOp::Ne,
        "<" => BinaryOp::Lt,
        "<=" => BinaryOp::Le,
        ">" => BinaryOp::Gt,
        ">=" => BinaryOp::Ge,
        t if t.eq_ignore_ascii_case("AND") => BinaryOp::And,
        t if t.eq_ignore_ascii_case("OR") => BinaryOp::Or,
        other => panic!("invariant: `{other}` is not an infix operator of the grammar"),
    }
}

/// True for the comparison operators, which do not chain (`a < b < c` is an error).
pub(crate) fn is_comparison(op: BinaryOp) -> bool {
    matches!(
        op,
        BinaryOp::Eq | BinaryOp::Ne | BinaryOp::Lt | BinaryOp::Le | BinaryOp::Gt | BinaryOp::Ge
    )
}

type Operands<'i> = Peekable<pest::iterators::Pairs<'i, Rule>>;

impl Builder<'_> {
    /// Builds an `expr` or `cond` pair.
    pub(crate) fn expr(&mut self, pair: Pair<'_, Rule>) -> Expr {
        debug_assert!(matches!(pair.as_rule(), Rule::expr | Rule::cond));
        let mut operands = pair.into_inner().peekable();
        self.climb(&mut operands, 0)
    }

    /// Parses operands and operators binding at least as tightly as `min_power`.
    fn climb(&mut self, operands: &mut Operands<'_>, min_power: u8) -> Expr {
        let mut lhs = self.unary(operands);
        while let Some(op_pair) = operands.peek() {
            let op = binary_op(op_pair.as_str());
            let own = power(op);
            if own < min_power {
                break;
            }
            let op_span = self.span(op_pair);
            operands.next();
            // `^` is right-associative; everything else is left-associative.
            let rhs = self.climb(operands, if op == BinaryOp::Pow { own } else { own + 1 });
            if is_comparison(op) {
                let chained = [&lhs, &rhs].into_iter().any(|side| {
                    matches!(side.kind, ExprKind::Binary { op: inner, .. } if is_comparison(inner))
                });
                if chained {
                    self.diags.push(
                        Diagnostic::error(codes::SYNTAX, op_span, "comparisons do not chain")
                            .with_label("second comparison here")
                            .with_hint("combine the comparisons with AND"),
                    );
                }
            }
            lhs = Expr {
                span: lhs.span.to(rhs.span),
                kind: ExprKind::Binary {
                    op,
                    lhs: Box::new(lhs),
                    rhs: Box::new(rhs),
                },
            };
        }
        lhs
    }

    /// A primary, or a prefix operator applied to what binds tighter than it.
    fn unary(&mut self, operands: &mut Operands<'_>) -> Expr {
        let first = operands
            .next()
            .expect("invariant: an expression starts with an operand or a prefix operator");
        if first.as_rule() != Rule::prefix {
            return self.primary(first);
        }
        let op_span = self.span(&first);
        let (op, own) = match first.as_str() {
            "-" => (UnaryOp::Neg, NEG_POWER),
            "+" => (UnaryOp::Plus, NEG_POWER),
            _ => (UnaryOp::Not, NOT_POWER),
        };
        let operand = self.climb(operands, own + 1);
        Expr {
            span: op_span.to(operand.span),
            kind: ExprKind::Unary {
                op,
                operand: Box::new(operand),
            },
        }
    }

    fn primary(&mut self, pair: Pair<'_, Rule>) -> Expr {
        let span = self.span(&pair);
        let kind = match pair.as_rule() {
            Rule::number => ExprKind::Number(self.number(&pair)),
            Rule::string => ExprKind::String(self.string(pair).value),
            Rule::bool_lit => ExprKind::Bool(pair.as_str().eq_ignore_ascii_case("TRUE")),
            Rule::time => ExprKind::Time,
            Rule::path => ExprKind::Path(self.path(pair)),
            Rule::derivative => {
                let path = pair
                    .into_inner()
                    .next()
                    .expect("invariant: $ is followed by a path");
                ExprKind::Derivative(self.path(path))
            }
            Rule::builtin_call => {
                let mut inner = pair.into_inner();
                let name = inner
                    .next()
                    .expect("invariant: a call starts with its name");
                let function = Builtin::from_keyword(name.as_str())
                    .expect("invariant: builtin_name matches a Builtin keyword");
                let name_span = self.span(&name);
                let args = inner.map(|a| self.expr(a)).collect();
                ExprKind::Call {
                    function,
                    name_span,
                    args,
                }
            }
            Rule::reduce => {
                let mut inner = pair.into_inner();
                let name = inner
                    .next()
                    .expect("invariant: a reduction starts with its name");
                let op = if name.as_str().eq_ignore_ascii_case("SIGMA") {
                    Reduction::Sigma
                } else {
                    Reduction::Product
                };
                let name_span = self.span(&name);
                let operand = inner.next().expect("invariant: a reduction has an operand");
                ExprKind::Reduce {
                    op,
                    name_span,
                    operand: Box::new(self.expr(operand)),
                }
            }
            // A parenthesised condition: parentheses leave no node.
            Rule::cond => return self.expr(pair),
            other => panic!("invariant: {other:?} is not a primary of the grammar"),
        };
        Expr { kind, span }
    }

    fn number(&mut self, pair: &Pair<'_, Rule>) -> f64 {
        let value: f64 = pair
            .as_str()
            .parse()
            .expect("invariant: the number rule only matches Rust float syntax");
        if value.is_finite() {
            value
        } else {
            let span = self.span(pair);
            self.diags.push(
                Diagnostic::error(
                    codes::NUMBER_OUT_OF_RANGE,
                    span,
                    "number literal is too large",
                )
                .with_label("does not fit a 64-bit float")
                .with_hint("the largest finite value is about 1.8E308"),
            );
            0.0
        }
    }

    /// Builds a `path` pair: `segment` names, each optionally followed by its `indices`.
    pub(crate) fn path(&mut self, pair: Pair<'_, Rule>) -> Path {
        let span = self.span(&pair);
        let parts = pair.into_inner();
        let mut segments: Vec<PathSegment> = Vec::with_capacity(parts.len());
        for part in parts {
            if part.as_rule() == Rule::segment {
                let span = self.span(&part);
                segments.push(PathSegment {
                    name: Ident {
                        name: part.as_str().to_owned(),
                        span,
                    },
                    indices: Vec::new(),
                    span,
                });
            } else {
                debug_assert_eq!(part.as_rule(), Rule::indices);
                let indices_span = self.span(&part);
                let indices = part.into_inner().map(|e| self.expr(e)).collect();
                let segment = segments
                    .last_mut()
                    .expect("invariant: indices follow a segment name");
                segment.span = segment.span.to(indices_span);
                segment.indices = indices;
            }
        }
        Path { segments, span }
    }
}
