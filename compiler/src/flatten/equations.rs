//! Equations: FOR unrolling, IF as switched residuals, WITHIN rescoping, array equations element
//! by element (TOPOLOGY connections are in [`super::topology`], CASE in [`super::selectors`]).

use super::Flattener;
use super::codes;
use super::lower::Ctx;
use super::scope::Target;
use crate::expr::ExprId;
use crate::flat::{EqOrigin, FlatEq};
use crate::resolve::codes as rcodes;
use gmpc_lang::ast::{Equation, EquationKind};
use gmpc_lang::{Diagnostic, Span};

/// Largest number of iterations of one FOR loop.
const MAX_ITERATIONS: i64 = 10_000_000;

/// The values `next, next + step, …` up to `last` (inclusive) of a FOR index.
pub(crate) struct ForRange {
    next: i64,
    last: i64,
    step: i64,
}

impl Iterator for ForRange {
    type Item = i64;
    fn next(&mut self) -> Option<i64> {
        let i = self.next;
        let inside = if self.step > 0 {
            i <= self.last
        } else {
            i >= self.last
        };
        inside.then(|| {
            self.next = i + self.step; // |values| <= 1e15 (`eval_int`): no overflow
            i
        })
    }
}

impl<'a> Flattener<'a> {
    /// Lowers the equations of a model section into flat equations of instance `ctx.scope`.
    pub(crate) fn model_equations(&mut self, ctx: &Ctx<'_>, eqs: &'a [Equation]) {
        let mut out = Vec::new();
        self.lower_equations(ctx, eqs, &mut out);
        let instance = ctx.scope;
        self.eqs
            .extend(out.into_iter().map(|(residual, span)| FlatEq {
                residual,
                span,
                origin: EqOrigin::Equation,
                instance,
            }));
    }

    /// Lowers equations to scalar residuals with their statement spans.
    pub(crate) fn lower_equations(
        &mut self,
        ctx: &Ctx<'_>,
        eqs: &'a [Equation],
        out: &mut Vec<(ExprId, Span)>,
    ) {
        for eq in eqs {
            match &eq.kind {
                EquationKind::Simple { lhs, rhs } => {
                    let a = self.lower(ctx, lhs);
                    let b = self.lower(ctx, rhs);
                    if let (Some(a), Some(b)) = (a, b)
                        && let Some(r) = self.zip(a, b, eq.span, |f, x, y| f.arena.sub(x, y))
                    {
                        out.extend(r.elements().iter().map(|&e| (e, eq.span)));
                    }
                }
                EquationKind::For {
                    index,
                    from,
                    to,
                    step,
                    body,
                } => self.lower_for(ctx, index, from, to, step.as_ref(), body, out),
                EquationKind::If {
                    condition,
                    then_body,
                    else_body,
                } => self.lower_if(
                    ctx,
                    condition,
                    then_body,
                    else_body.as_deref(),
                    eq.span,
                    out,
                ),
                EquationKind::Case { selector, branches } => {
                    self.lower_case(ctx, selector, branches, eq.span, out);
                }
                EquationKind::Within { scope, body } => match self.resolve(ctx, scope) {
                    Some(Target::Instance(inner)) => {
                        let inner_ctx = Ctx {
                            scope: inner,
                            ..*ctx
                        };
                        self.lower_equations(&inner_ctx, body, out);
                    }
                    Some(_) => self.error(
                        rcodes::WRONG_KIND,
                        scope.span,
                        "WITHIN needs a unit instance",
                    ),
                    None => {}
                },
            }
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn lower_for(
        &mut self,
        ctx: &Ctx<'_>,
        index: &'a gmpc_lang::ast::Ident,
        from: &gmpc_lang::ast::Expr,
        to: &gmpc_lang::ast::Expr,
        step: Option<&gmpc_lang::ast::Expr>,
        body: &'a [Equation],
        out: &mut Vec<(ExprId, Span)>,
    ) {
        let Some(range) = self.for_range(ctx, index, from, to, step) else {
            return;
        };
        let mut loops: Vec<(&str, f64)> = ctx.loops.to_vec();
        loops.push((index.name.as_str(), 0.0));
        for i in range {
            let last = loops.len() - 1;
            loops[last].1 = i as f64;
            let inner = Ctx {
                loops: &loops,
                ..*ctx
            };
            self.lower_equations(&inner, body, out);
        }
    }

    /// The values of a FOR index (`from`, `to` and `step` structural integers), or `None` after
    /// a diagnostic (not an integer, a zero STEP, too many iterations).
    pub(crate) fn for_range(
        &mut self,
        ctx: &Ctx<'_>,
        index: &gmpc_lang::ast::Ident,
        from: &gmpc_lang::ast::Expr,
        to: &gmpc_lang::ast::Expr,
        step: Option<&gmpc_lang::ast::Expr>,
    ) -> Option<ForRange> {
        let lo = self.eval_int(ctx, from, "a FOR range");
        let hi = self.eval_int(ctx, to, "a FOR range");
        let st = match step {
            Some(s) => self.eval_int(ctx, s, "a FOR step"),
            None => Some(1),
        };
        let (lo, hi, st) = (lo?, hi?, st?);
        if st == 0 {
            let span = step.map_or(index.span, |s| s.span);
            self.error(codes::NON_INTEGER_RANGE, span, "FOR STEP must not be zero");
            return None;
        }
        let count = if st > 0 {
            (hi - lo) / st + 1
        } else {
            (lo - hi) / -st + 1
        };
        if count > MAX_ITERATIONS {
            self.error(codes::NON_INTEGER_RANGE, index.span, "FOR loop too long");
            return None;
        }
        Some(ForRange {
            next: lo,
            last: hi,
            step: st,
        })
    }

    fn lower_if(
        &mut self,
        ctx: &Ctx<'_>,
        condition: &gmpc_lang::ast::Expr,
        then_body: &'a [Equation],
        else_body: Option<&'a [Equation]>,
        span: Span,
        out: &mut Vec<(ExprId, Span)>,
    ) {
        let Some(c) = self.lower_cond(ctx, condition) else {
            return;
        };
        // A structural condition (parameters only) selects a branch at compile time.
        if let Some(b) = self.arena.as_bool(c) {
            match (b, else_body) {
                (true, _) => self.lower_equations(ctx, then_body, out),
                (false, Some(e)) => self.lower_equations(ctx, e, out),
                (false, None) => {}
            }
            return;
        }
        let mut then_eqs = Vec::new();
        let mut else_eqs = Vec::new();
        let before = self.diags.len();
        self.switched_depth += 1;
        self.lower_equations(ctx, then_body, &mut then_eqs);
        if let Some(e) = else_body {
            self.lower_equations(ctx, e, &mut else_eqs);
        }
        self.switched_depth -= 1;
        // An equation that failed to lower is already reported; the branches cannot be counted.
        if self.diags[before..].iter().any(Diagnostic::is_error) {
            return;
        }
        if then_eqs.len() != else_eqs.len() {
            self.push(
                Diagnostic::error(
                    codes::IF_BRANCH_COUNT,
                    span,
                    format!(
                        "IF branches hold {} and {} scalar equations",
                        then_eqs.len(),
                        else_eqs.len()
                    ),
                )
                .with_label("both branches must have the same number of equations")
                .with_secondary(condition.span, "this condition switches between them")
                .with_hint(if else_body.is_none() {
                    "an IF swaps equations, it cannot remove them: add an ELSE branch with \
                     as many equations (e.g. `ELSE F = 0 ;`)"
                } else {
                    "the model must stay square in either branch: give the shorter branch the \
                     missing equation, or move an equation both need out of the IF"
                }),
            );
            return;
        }
        for ((a, a_span), (b, _)) in then_eqs.into_iter().zip(else_eqs) {
            let r = self.arena.select(c, a, b);
            out.push((r, a_span));
        }
    }
}
