//! SELECTORs, CASE equations and SWITCH TO transitions.
//!
//! Why a selector is a flat variable: the runtime already has a discrete, piecewise-constant
//! kind of value that changes only at events and is recorded in the results — an input (an
//! ASSIGNed variable). A selector `Mode AS (Filling, Draining)` becomes the input `T.Mode`
//! whose value is the 1-based index of its state (ASSIGNed the DEFAULT state, or the PROCESS's
//! INITIALSELECTOR value). A `CASE Mode OF WHEN s1 : … WHEN sn : … END` with `m` scalar
//! equations per branch becomes `m` switched residuals
//! `Select(Mode == 1, r1, Select(Mode == 2, r2, … rn))`: the IF machinery (modes locked during
//! integration, switched at events with re-initialisation) then applies unchanged, and since the
//! selector is an input, no parameter-only hoisting or compile-time folding can freeze a branch.
//! Each `SWITCH TO s IF c ;` of branch `k` is a [`FlatTransition`] `(Mode, k, s, c)` that the
//! runtime watches while `Mode == k`; when `c` becomes true the input changes — hysteresis,
//! because the condition back is a different one.
//!
//! Structural analysis sees the union of the branches' incidences (a `Select` reads both
//! branches); `dae::analyze_branches` also checks each state on its own.

use super::Flattener;
use super::codes;
use super::lower::Ctx;
use super::scope::{Member, Shaped, Target};
use crate::expr::{CmpOp, ExprId, VarId};
use crate::flat::{FlatSelector, FlatSpec, FlatTransition, FlatVar};
use crate::resolve::did_you_mean;
use gmpc_lang::ast::{Expr, ExprKind, Ident, Path, SelectorDecl, Spec, SpecKind, WhenBranch};
use gmpc_lang::{Diagnostic, Span};

impl<'a> Flattener<'a> {
    /// Declares the selectors of `decl` in instance `id`: one input variable each.
    pub(crate) fn declare_selectors(&mut self, id: u32, decl: &'a SelectorDecl) {
        let mut states: Vec<String> = Vec::with_capacity(decl.states.len());
        for s in &decl.states {
            if states.contains(&s.name) {
                self.error(
                    codes::SELECTOR_MISUSE,
                    s.span,
                    format!("state `{}` is listed twice", s.name),
                );
            } else {
                states.push(s.name.clone());
            }
        }
        let default = match &decl.default {
            Some(d) => match states.iter().position(|s| *s == d.name) {
                Some(k) => k + 1,
                None => {
                    self.push(unknown_state(d, &states, "the DEFAULT"));
                    1
                }
            },
            None => 1,
        };
        for name in &decl.names {
            let full = self.instances[id as usize].child_name(&name.name);
            let var = VarId(self.vars.len() as u32);
            self.vars.push(FlatVar {
                name: full,
                type_name: "SELECTOR".to_string(),
                default: default as f64,
                lower: 1.0,
                upper: states.len() as f64,
                unit: None,
                span: name.span,
                instance: id,
            });
            let shaped = Shaped {
                dims: Vec::new(),
                first: var,
            };
            if self.declare(id, &name.name, Member::Var(shaped), name.span) {
                self.selectors.push(FlatSelector {
                    var,
                    states: states.clone(),
                    span: decl.span,
                });
            }
        }
    }

    /// The selector whose variable is `v`, if `v` is one.
    pub(crate) fn selector_of(&self, v: VarId) -> Option<usize> {
        self.selectors.iter().position(|s| s.var == v)
    }

    /// The selector `path` names, or `E134` (`what`: the construct, for the message).
    fn selector_at(&mut self, ctx: &Ctx<'_>, path: &Path, what: &str) -> Option<usize> {
        let target = self.resolve(ctx, path)?;
        if let Target::Vars { dims, ids } = &target
            && dims.is_empty()
            && let Some(k) = self.selector_of(ids[0])
        {
            return Some(k);
        }
        let kind = match target {
            Target::Vars { .. } => "a variable",
            Target::Params { .. } | Target::Const(_) | Target::Consts { .. } => "a parameter",
            Target::Port => "a port",
            Target::Instance(_) => "a unit",
        };
        self.push(
            Diagnostic::error(
                codes::NOT_A_SELECTOR,
                path.span,
                format!("{what} needs a SELECTOR, `{}` is not one", path.dotted()),
            )
            .with_label(kind)
            .with_hint(
                "declare the discrete state in the model's SELECTOR section \
                 (`Mode AS (On, Off) DEFAULT Off`); to switch on a comparison use IF",
            ),
        );
        None
    }

    /// The value (1-based index) of state `name` of selector `sel`, or `E133`.
    fn state_value(&mut self, sel: usize, name: &Ident, what: &str) -> Option<f64> {
        let states = &self.selectors[sel].states;
        match states.iter().position(|s| *s == name.name) {
            Some(k) => Some((k + 1) as f64),
            None => {
                let d = unknown_state(name, states, what);
                self.push(d);
                None
            }
        }
    }

    /// A state given as a value (`T.Mode := Filling`): a bare name of a state of `sel`.
    pub(crate) fn state_expr_value(&mut self, sel: usize, value: &Expr) -> Option<f64> {
        match &value.kind {
            ExprKind::Path(p) if p.segments.len() == 1 && p.segments[0].indices.is_empty() => {
                let name = p.segments[0].name.clone();
                self.state_value(sel, &name, "the value")
            }
            _ => {
                let states = self.selectors[sel].states.join(", ");
                self.push(
                    Diagnostic::error(
                        codes::UNKNOWN_STATE,
                        value.span,
                        "a selector's value is one of its states",
                    )
                    .with_label("not a state name")
                    .with_hint(format!("write one of: {states}")),
                );
                None
            }
        }
    }

    /// `E135` when `v` is a selector used as `role` (ASSIGN, PRESET, MANIPULATED, …).
    pub(crate) fn refuse_selector(&mut self, v: VarId, span: Span, role: &str) -> bool {
        if self.selector_of(v).is_none() {
            return false;
        }
        let name = self.vars[v.0 as usize].name.clone();
        self.push(
            Diagnostic::error(
                codes::SELECTOR_MISUSE,
                span,
                format!("`{name}` is a SELECTOR and cannot be {role}"),
            )
            .with_hint(
                "give its initial state in INITIALSELECTOR (`T.Mode := Filling ;`); it changes \
                 by SWITCH TO in its CASE, or by a RESET in the SCHEDULE",
            ),
        );
        true
    }

    /// `INITIALSELECTOR path := State ;` (with WITHIN scoping).
    pub(crate) fn initial_selector(&mut self, ctx: &Ctx<'_>, spec: &'a Spec) {
        match &spec.kind {
            SpecKind::Within { scope, body } => {
                self.within_specs(ctx, scope, body, |f, inner, s| f.initial_selector(inner, s));
            }
            SpecKind::Assign { target, value } => {
                let Some(sel) = self.selector_at(ctx, target, "INITIALSELECTOR") else {
                    return;
                };
                let Some(v) = self.state_expr_value(sel, value) else {
                    return;
                };
                let var = self.selectors[sel].var;
                if let Some(&first) = self.initial_selectors.get(&var) {
                    let name = self.vars[var.0 as usize].name.clone();
                    self.push(
                        Diagnostic::error(
                            codes::ASSIGNED_TWICE,
                            spec.span,
                            format!("`{name}` is given an initial state twice"),
                        )
                        .with_secondary(first, "first given here"),
                    );
                    return;
                }
                self.initial_selectors.insert(var, spec.span);
                self.vars[var.0 as usize].default = v;
            }
        }
    }

    /// ASSIGNs every selector its initial state (INITIALSELECTOR, else DEFAULT, else the first).
    pub(crate) fn assign_selectors(&mut self) {
        for k in 0..self.selectors.len() {
            let var = self.selectors[k].var;
            let span = self
                .initial_selectors
                .get(&var)
                .copied()
                .unwrap_or(self.selectors[k].span);
            let value = self.vars[var.0 as usize].default;
            self.assigned.push(FlatSpec { var, value, span });
        }
    }

    /// Lowers `CASE selector OF WHEN … END` (module docs) into `out`.
    pub(crate) fn lower_case(
        &mut self,
        ctx: &Ctx<'_>,
        selector: &Path,
        branches: &'a [WhenBranch],
        span: Span,
        out: &mut Vec<(ExprId, Span)>,
    ) {
        let Some(sel) = self.selector_at(ctx, selector, "CASE") else {
            return;
        };
        let Some(order) = self.branch_order(sel, branches, selector, span) else {
            return;
        };
        let before = self.diags.len();
        let nested = self.switched_depth > 0;
        self.switched_depth += 1;
        let mut lowered: Vec<Vec<(ExprId, Span)>> = Vec::with_capacity(branches.len());
        for &b in &order {
            let mut eqs = Vec::new();
            self.lower_equations(ctx, &branches[b].equations, &mut eqs);
            lowered.push(eqs);
        }
        self.switched_depth -= 1;
        let var = self.selectors[sel].var;
        for &b in &order {
            self.transitions_of(ctx, sel, &branches[b], nested);
        }
        if self.diags[before..].iter().any(Diagnostic::is_error) {
            return;
        }
        let counts: Vec<usize> = lowered.iter().map(Vec::len).collect();
        if counts.iter().any(|&c| c != counts[0]) {
            let states = &self.selectors[sel].states;
            let listed: Vec<String> = states
                .iter()
                .zip(&counts)
                .map(|(s, c)| format!("{s}: {c}"))
                .collect();
            let d = Diagnostic::error(
                codes::CASE_BRANCH_COUNT,
                span,
                format!(
                    "the WHEN branches of CASE {} hold different numbers of scalar equations ({})",
                    selector.dotted(),
                    listed.join(", ")
                ),
            )
            .with_label("every branch must have the same number of equations")
            .with_secondary(selector.span, "this selector switches between them")
            .with_hint(
                "the model must stay square in every state: give each WHEN as many equations \
                 (e.g. `F = 0 ;` where a flow stops), or move an equation all states share out \
                 of the CASE",
            );
            self.push(d);
            return;
        }
        let selector_value = self.arena.var(var);
        let conditions: Vec<_> = (1..order.len())
            .map(|k| {
                let c = self.arena.constant(k as f64);
                self.arena.compare(CmpOp::Eq, selector_value, c)
            })
            .collect();
        let mut columns: Vec<std::vec::IntoIter<(ExprId, Span)>> =
            lowered.into_iter().map(Vec::into_iter).collect();
        for _ in 0..counts[0] {
            let row: Vec<(ExprId, Span)> = columns
                .iter_mut()
                .map(|c| c.next().expect("invariant: equal branch counts"))
                .collect();
            let (mut r, mut r_span) = row[row.len() - 1];
            for k in (0..row.len() - 1).rev() {
                r = self.arena.select(conditions[k], row[k].0, r);
                r_span = row[k].1;
            }
            out.push((r, r_span));
        }
    }

    /// The branches in state order (`order[k]` is the branch of state `k + 1`), or `None`
    /// after `E133`/`E135` (an unknown state, a state twice or missing).
    fn branch_order(
        &mut self,
        sel: usize,
        branches: &[WhenBranch],
        selector: &Path,
        span: Span,
    ) -> Option<Vec<usize>> {
        let n = self.selectors[sel].states.len();
        let mut order: Vec<Option<usize>> = vec![None; n];
        let mut ok = true;
        for (b, branch) in branches.iter().enumerate() {
            let Some(v) = self.state_value(sel, &branch.state, "WHEN") else {
                ok = false;
                continue;
            };
            let k = v as usize - 1;
            if let Some(first) = order[k] {
                self.push(
                    Diagnostic::error(
                        codes::SELECTOR_MISUSE,
                        branch.state.span,
                        format!("state `{}` has two WHEN branches", branch.state.name),
                    )
                    .with_secondary(branches[first].state.span, "first WHEN"),
                );
                ok = false;
            } else {
                order[k] = Some(b);
            }
        }
        let missing: Vec<&str> = order
            .iter()
            .zip(&self.selectors[sel].states)
            .filter(|(o, _)| o.is_none())
            .map(|(_, s)| s.as_str())
            .collect();
        if ok && !missing.is_empty() {
            let d = Diagnostic::error(
                codes::SELECTOR_MISUSE,
                span,
                format!(
                    "CASE {} has no WHEN for {}",
                    selector.dotted(),
                    missing
                        .iter()
                        .map(|s| format!("`{s}`"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            )
            .with_label("every state needs its equations")
            .with_hint("add a WHEN branch for each state of the selector");
            self.push(d);
            ok = false;
        }
        if !ok {
            return None;
        }
        Some(order.into_iter().flatten().collect())
    }

    /// The SWITCH TO transitions of `branch` (of selector `sel`). `nested`: the CASE lies
    /// inside an IF or another CASE, where a transition would fire in an inactive branch too.
    fn transitions_of(&mut self, ctx: &Ctx<'_>, sel: usize, branch: &WhenBranch, nested: bool) {
        let Some(from) = self.state_value(sel, &branch.state, "WHEN") else {
            return;
        };
        for s in &branch.switches {
            if nested {
                self.push(
                    Diagnostic::error(
                        codes::SELECTOR_MISUSE,
                        s.span,
                        "SWITCH TO inside an IF or a nested CASE is not supported",
                    )
                    .with_label("it would be watched in the inactive branch too")
                    .with_hint("put the CASE with its transitions at the top of the EQUATION section (a FOR or WITHIN around it is fine)"),
                );
                continue;
            }
            let Some(to) = self.state_value(sel, &s.to, "SWITCH TO") else {
                continue;
            };
            if to == from {
                self.push(
                    Diagnostic::error(
                        codes::SELECTOR_MISUSE,
                        s.to.span,
                        format!("SWITCH TO `{}` inside its own WHEN", s.to.name),
                    )
                    .with_label("a transition must lead to another state"),
                );
                continue;
            }
            let Some(condition) = self.lower_cond(ctx, &s.condition) else {
                continue;
            };
            self.transitions.push(FlatTransition {
                selector: self.selectors[sel].var,
                from,
                to,
                condition,
                span: s.span,
            });
        }
    }
}

/// `E133`: `name` is not one of `states` (`what`: where it stands).
fn unknown_state(name: &Ident, states: &[String], what: &str) -> Diagnostic {
    let d = Diagnostic::error(
        codes::UNKNOWN_STATE,
        name.span,
        format!("`{}` in {what} is not a state of the selector", name.name),
    )
    .with_label("unknown state");
    let listed = states.join(", ");
    match did_you_mean(&name.name, states.iter().map(String::as_str)) {
        Some(best) => d.with_hint(format!("did you mean `{best}`? (the states are {listed})")),
        None => d.with_hint(format!("the states are {listed}")),
    }
}
