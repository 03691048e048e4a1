//! Expressions: operator precedence with pest's Pratt parser over the flat `expr`/`cond`
//! sequences of the grammar, and the primaries (numbers, paths, calls, …).

use super::Rule;
use super::build::Builder;
use crate::ast::{BinaryOp, Builtin, Expr, ExprKind, Path, PathSegment, Reduction, UnaryOp};
use crate::diagnostic::{Diagnostic, codes};
use pest::iterators::Pair;
use pest::pratt_parser::{Assoc, Op, PrattParser};
use std::sync::OnceLock;

/// The precedence table, loosest first (see the `ast::expr` module docs).
fn pratt() -> &'static PrattParser<Rule> {
    static PRATT: OnceLock<PrattParser<Rule>> = OnceLock::new();
    PRATT.get_or_init(|| {
        PrattParser::new()
            .op(Op::infix(Rule::op_or, Assoc::Left))
            .op(Op::infix(Rule::op_and, Assoc::Left))
            .op(Op::prefix(Rule::op_not))
            .op(Op::infix(Rule::op_eq, Assoc::Left)
                | Op::infix(Rule::op_ne, Assoc::Left)
                | Op::infix(Rule::op_lt, Assoc::Left)
                | Op::infix(Rule::op_le, Assoc::Left)
                | Op::infix(Rule::op_gt, Assoc::Left)
                | Op::infix(Rule::op_ge, Assoc::Left))
            .op(Op::infix(Rule::op_add, Assoc::Left) | Op::infix(Rule::op_sub, Assoc::Left))
            .op(Op::infix(Rule::op_mul, Assoc::Left) | Op::infix(Rule::op_div, Assoc::Left))
            .op(Op::prefix(Rule::op_neg) | Op::prefix(Rule::op_plus))
            .op(Op::infix(Rule::op_pow, Assoc::Right))
    })
}

fn binary_op(rule: Rule) -> BinaryOp {
    match rule {
        Rule::op_add => BinaryOp::Add,
        Rule::op_sub => BinaryOp::Sub,
        Rule::op_mul => BinaryOp::Mul,
        Rule::op_div => BinaryOp::Div,
        Rule::op_pow => BinaryOp::Pow,
        Rule::op_eq => BinaryOp::Eq,
        Rule::op_ne => BinaryOp::Ne,
        Rule::op_lt => BinaryOp::Lt,
        Rule::op_le => BinaryOp::Le,
        Rule::op_gt => BinaryOp::Gt,
        Rule::op_ge => BinaryOp::Ge,
        Rule::op_and => BinaryOp::And,
        Rule::op_or => BinaryOp::Or,
        other => panic!("invariant: {other:?} is not an infix operator of the grammar"),
    }
}

/// True for the comparison operators, which do not chain (`a < b < c` is an error).
pub(crate) fn is_comparison(op: BinaryOp) -> bool {
    matches!(
        op,
        BinaryOp::Eq | BinaryOp::Ne | BinaryOp::Lt | BinaryOp::Le | BinaryOp::Gt | BinaryOp::Ge
    )
}

impl Builder<'_> {
    /// Builds an `expr` or `cond` pair.
    pub(crate) fn expr(&mut self, pair: Pair<'_, Rule>) -> Expr {
        debug_assert!(matches!(pair.as_rule(), Rule::expr | Rule::cond));
        // The closures below all need the builder; a RefCell-free way is to collect the
        // diagnostics they raise and push them afterwards.
        let file = self.file;
        let base = self.base;
        let this = std::cell::RefCell::new(self);
        pratt()
            .map_primary(|p| this.borrow_mut().primary(p))
            .map_prefix(|op, operand| {
                let op_span = this.borrow().span(&op);
                let op = match op.as_rule() {
                    Rule::op_neg => UnaryOp::Neg,
                    Rule::op_plus => UnaryOp::Plus,
                    Rule::op_not => UnaryOp::Not,
                    other => panic!("invariant: {other:?} is not a prefix operator"),
                };
                Expr {
                    span: op_span.to(operand.span),
                    kind: ExprKind::Unary {
                        op,
                        operand: Box::new(operand),
                    },
                }
            })
            .map_infix(|lhs, op, rhs| {
                let op_start = op.as_span().start();
                let op = binary_op(op.as_rule());
                if is_comparison(op) {
                    let chained = [&lhs, &rhs].into_iter().any(|side| {
                        matches!(side.kind, ExprKind::Binary { op: inner, .. } if is_comparison(inner))
                    });
                    if chained {
                        let at = crate::span::Span::new(file, base + op_start, base + op_start + op.symbol().len());
                        this.borrow_mut().diags.push(
                            Diagnostic::error(codes::SYNTAX, at, "comparisons do not chain")
                                .with_label("second comparison here")
                                .with_hint("combine the comparisons with AND"),
                        );
                    }
                }
                Expr {
                    span: lhs.span.to(rhs.span),
                    kind: ExprKind::Binary {
                        op,
                        lhs: Box::new(lhs),
                        rhs: Box::new(rhs),
                    },
                }
            })
            .parse(pair.into_inner())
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

    /// Builds a `path` pair.
    pub(crate) fn path(&mut self, pair: Pair<'_, Rule>) -> Path {
        let span = self.span(&pair);
        let segments = pair
            .into_inner()
            .map(|segment| {
                let span = self.span(&segment);
                let mut inner = segment.into_inner();
                let name = self.ident(inner.next().expect("invariant: a segment has a name"));
                let indices = inner.map(|e| self.expr(e)).collect();
                PathSegment {
                    name,
                    indices,
                    span,
                }
            })
            .collect();
        Path { segments, span }
    }
}
