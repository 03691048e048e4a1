//! Equations and connections: FOR unrolling, IF as switched residuals, WITHIN rescoping, array
//! equations element by element, and TOPOLOGY member-wise equalities.

use super::Flattener;
use super::codes;
use super::lower::Ctx;
use super::scope::{Member, Target};
use crate::expr::ExprId;
use crate::flat::{EqOrigin, FlatEq};
use crate::resolve::codes as rcodes;
use gmpc_lang::ast::{Connection, Equation, EquationKind, PortDirection};
use gmpc_lang::{Diagnostic, Span};

/// Largest number of iterations of one FOR loop.
const MAX_ITERATIONS: i64 = 10_000_000;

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
        let lo = self.eval_int(ctx, from, "a FOR range");
        let hi = self.eval_int(ctx, to, "a FOR range");
        let st = match step {
            Some(s) => self.eval_int(ctx, s, "a FOR step"),
            None => Some(1),
        };
        let (Some(lo), Some(hi), Some(st)) = (lo, hi, st) else {
            return;
        };
        if st == 0 {
            let span = step.map_or(index.span, |s| s.span);
            self.error(codes::NON_INTEGER_RANGE, span, "FOR STEP must not be zero");
            return;
        }
        let count = if st > 0 {
            (hi - lo) / st + 1
        } else {
            (lo - hi) / -st + 1
        };
        if count > MAX_ITERATIONS {
            self.error(codes::NON_INTEGER_RANGE, index.span, "FOR loop too long");
            return;
        }
        let mut loops: Vec<(&str, f64)> = ctx.loops.to_vec();
        loops.push((index.name.as_str(), 0.0));
        let mut i = lo;
        while (st > 0 && i <= hi) || (st < 0 && i >= hi) {
            let last = loops.len() - 1;
            loops[last].1 = i as f64;
            let inner = Ctx {
                loops: &loops,
                ..*ctx
            };
            self.lower_equations(&inner, body, out);
            i += st;
        }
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
        self.lower_equations(ctx, then_body, &mut then_eqs);
        if let Some(e) = else_body {
            self.lower_equations(ctx, e, &mut else_eqs);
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
                .with_secondary(condition.span, "this condition switches between them"),
            );
            return;
        }
        for ((a, a_span), (b, _)) in then_eqs.into_iter().zip(else_eqs) {
            let r = self.arena.select(c, a, b);
            out.push((r, a_span));
        }
    }

    /// One TOPOLOGY connection `from -> to` in instance `id`.
    pub(crate) fn connect(&mut self, id: u32, c: &'a Connection) {
        let ctx = Ctx {
            scope: id,
            loops: &[],
            mode: super::lower::Mode::Equation,
        };
        let from = self.port(&ctx, &c.from);
        let to = self.port(&ctx, &c.to);
        let (Some(from), Some(to)) = (from, to) else {
            return;
        };
        if from.1 != PortDirection::Outlet || to.1 != PortDirection::Inlet {
            let (bad, path) = if from.1 != PortDirection::Outlet {
                (from.4, &c.from)
            } else {
                (to.4, &c.to)
            };
            self.push(
                Diagnostic::error(
                    codes::CONNECTION_DIRECTION,
                    path.span,
                    format!("`{}` is connected against its direction", path.dotted()),
                )
                .with_label("a connection goes from an OUTLET to an INLET")
                .with_secondary(bad, "port declared here"),
            );
            return;
        }
        if from.2 != to.2 {
            self.push(
                Diagnostic::error(
                    codes::PORT_TYPE_MISMATCH,
                    c.span,
                    format!(
                        "port type mismatch: `{}` is {} but `{}` is {}",
                        c.from.dotted(),
                        from.2,
                        c.to.dotted(),
                        to.2
                    ),
                )
                .with_secondary(from.4, format!("{} port", from.2))
                .with_secondary(to.4, format!("{} port", to.2)),
            );
            return;
        }
        for (key, path) in [(&from.0, &c.from), (&to.0, &c.to)] {
            if let Some(first) = self.connected.get(key) {
                let first = *first;
                self.push(
                    Diagnostic::error(
                        codes::PORT_CONNECTED_TWICE,
                        path.span,
                        format!("port `{}` is connected twice", path.dotted()),
                    )
                    .with_label("one OUTLET connects to one INLET")
                    .with_secondary(first, "first connection")
                    .with_hint("use a Mixer or Splitter model to branch streams"),
                );
                return;
            }
        }
        self.connected.insert(from.0.clone(), c.span);
        self.connected.insert(to.0.clone(), c.span);
        for (a, b) in from.3.iter().zip(&to.3) {
            let (x, y) = (self.arena.var(*b), self.arena.var(*a));
            let residual = self.arena.sub(x, y);
            self.eqs.push(FlatEq {
                residual,
                span: c.span,
                origin: EqOrigin::Connection,
                instance: id,
            });
        }
    }

    /// Resolves a port: (unique key, direction, port type, member variables, declaration span).
    #[allow(clippy::type_complexity)]
    fn port(
        &mut self,
        ctx: &Ctx<'_>,
        path: &gmpc_lang::ast::Path,
    ) -> Option<(String, PortDirection, String, Vec<crate::expr::VarId>, Span)> {
        match self.resolve(ctx, path)? {
            Target::Port { instance, name } => {
                let (member, _) = &self.instances[instance as usize].members[&name];
                let Member::Port {
                    direction,
                    port_type,
                    members,
                    span,
                } = member
                else {
                    return None;
                };
                let vars = members
                    .values()
                    .flat_map(|s| {
                        let n: usize = s.dims.iter().product();
                        (0..n as u32).map(move |k| crate::expr::VarId(s.first.0 + k))
                    })
                    .collect();
                let key = self.instances[instance as usize].child_name(&name);
                Some((key, *direction, port_type.clone(), vars, *span))
            }
            _ => {
                self.error(
                    rcodes::WRONG_KIND,
                    path.span,
                    format!("`{}` is not a port", path.dotted()),
                );
                None
            }
        }
    }
}
