//! The PROCESS: its units (the root scope), SET, ASSIGN, PRESET, INITIAL, SOLUTIONPARAMETERS,
//! CONTROLLERs and the SCHEDULE, all resolved to flat ids so later stages never see names.

use super::Flattener;
use super::codes;
use super::lower::{Ctx, Mode};
use super::scope::Target;
use crate::expr::VarId;
use crate::flat::{
    ControlTarget, ControlVariable, EqOrigin, FlatController, FlatEq, FlatLinearise, FlatSpec,
    FlatTask, Initial, ResetSpec, ResetTarget, SolutionParameter, SolutionValue,
};
use crate::resolve::did_you_mean;
use gmpc_lang::ast::{
    ControlAttrKind, Controller, ControllerItemKind, ControllerRole, ExprKind, InitialKind,
    LinItemKind, Path, Process, ProcessSection, Spec, SpecKind, Task, TaskKind,
};
use gmpc_lang::{Diagnostic, Span};

/// The known `SOLUTIONPARAMETERS` keys (language reference, item 11).
pub const SOLUTION_PARAMETER_KEYS: &[&str] = &[
    "ReportingInterval",
    "RelTol",
    "AbsTol",
    "Solver",
    "MaxStep",
    "OutputFile",
    "UnitCheck",
    "EndTime",
    "HoistParameterEquations",
];

const ROOT: Ctx<'static> = Ctx {
    scope: 0,
    loops: &[],
    mode: Mode::Equation,
};

impl<'a> Flattener<'a> {
    /// Flattens a PROCESS into the flattener's state.
    pub(crate) fn process(&mut self, p: &'a Process) {
        self.new_instance(String::new(), &p.name.name, None, p.name.span);
        for section in &p.sections {
            if let ProcessSection::Set(s) = section {
                for spec in &s.items {
                    self.record_set(0, 0, "", spec);
                }
            }
        }
        let mut ancestors = Vec::new();
        for section in &p.sections {
            if let ProcessSection::Unit(s) = section {
                for decl in &s.items {
                    self.declare_units(0, decl, &mut ancestors);
                }
            }
        }
        for section in &p.sections {
            match section {
                ProcessSection::Assign(s) => {
                    for spec in &s.items {
                        self.value_spec(&ROOT, spec, true);
                    }
                }
                ProcessSection::Preset(s) => {
                    for spec in &s.items {
                        self.value_spec(&ROOT, spec, false);
                    }
                }
                ProcessSection::InitialSelector(s) => {
                    for spec in &s.items {
                        self.initial_selector(&ROOT, spec);
                    }
                }
                _ => {}
            }
        }
        self.assign_selectors();
        for section in &p.sections {
            match section {
                ProcessSection::Initial(init) => self.initial_section(init),
                ProcessSection::SolutionParameters(s) => {
                    for spec in &s.items {
                        self.solution_parameter(spec);
                    }
                }
                ProcessSection::Controller(c) => self.controller(c),
                _ => {}
            }
        }
        for section in &p.sections {
            if let ProcessSection::Schedule(s) = section {
                self.procedure.schedule = self.task(&s.task);
            }
        }
    }

    fn initial_section(&mut self, init: &'a gmpc_lang::ast::Initial) {
        self.initial = match &init.kind {
            InitialKind::SteadyState => Initial::SteadyState {
                span: init.keyword_span,
            },
            InitialKind::Equations(eqs) => {
                let mut out = Vec::new();
                self.lower_equations(&ROOT, eqs, &mut out);
                Initial::Equations(
                    out.into_iter()
                        .map(|(residual, span)| FlatEq {
                            residual,
                            span,
                            origin: EqOrigin::Equation,
                            instance: 0,
                        })
                        .collect(),
                )
            }
        };
    }

    /// The variables a path names (all elements of an array), or a diagnostic.
    fn vars_of(&mut self, ctx: &Ctx<'_>, path: &Path, what: &str) -> Option<Vec<VarId>> {
        let (label, hint) = match self.resolve(ctx, path)? {
            Target::Vars { ids, .. } => return Some(ids),
            Target::Params { .. } | Target::Const(_) | Target::Consts { .. } => (
                "a PARAMETER",
                format!(
                    "give `{}` its value in a SET section; ASSIGN fixes a variable (an input), \
                     PRESET guesses one",
                    path.dotted()
                ),
            ),
            Target::Port => ("a port", "name one of its members".to_string()),
            Target::Instance(_) => ("a unit", "name one of its variables".to_string()),
        };
        let d = gmpc_lang::Diagnostic::error(
            crate::resolve::codes::WRONG_KIND,
            path.span,
            format!("{what} needs a variable, `{}` is not one", path.dotted()),
        )
        .with_label(label)
        .with_hint(hint);
        self.push(d);
        None
    }

    /// `WITHIN scope DO body END` of a PROCESS section: each spec of `body` given to `each` in the
    /// scope of the unit instance `scope` names; a `scope` that is not one is an error.
    pub(super) fn within_specs(
        &mut self,
        ctx: &Ctx<'_>,
        scope: &Path,
        body: &'a [Spec],
        mut each: impl FnMut(&mut Self, &Ctx<'_>, &'a Spec),
    ) {
        match self.resolve(ctx, scope) {
            Some(Target::Instance(inner)) => {
                let inner_ctx = Ctx {
                    scope: inner,
                    ..*ctx
                };
                for s in body {
                    each(self, &inner_ctx, s);
                }
            }
            Some(_) => self.error(
                crate::resolve::codes::WRONG_KIND,
                scope.span,
                "WITHIN needs a unit instance",
            ),
            None => {}
        }
    }

    /// ASSIGN (`assign = true`) or PRESET spec, with WITHIN scoping.
    fn value_spec(&mut self, ctx: &Ctx<'_>, spec: &'a Spec, assign: bool) {
        match &spec.kind {
            SpecKind::Within { scope, body } => {
                self.within_specs(ctx, scope, body, |f, inner, s| {
                    f.value_spec(inner, s, assign)
                });
            }
            SpecKind::Assign { target, value } => {
                let what = if assign { "ASSIGN" } else { "PRESET" };
                let ids = self.vars_of(ctx, target, what);
                if let Some(ids) = &ids
                    && ids
                        .iter()
                        .any(|&v| self.refuse_selector(v, spec.span, &format!("{what}ed")))
                {
                    return;
                }
                let v = self.eval_const(ctx, value, "an ASSIGN or PRESET value");
                let (Some(ids), Some(v)) = (ids, v) else {
                    return;
                };
                for &var in &ids {
                    let target = crate::flat::ValueTarget::Var(var);
                    self.record_value_check(target, ctx.scope, value, spec.span);
                }
                if assign {
                    self.check_assign_bounds(&ids, v, spec.span);
                }
                for var in ids {
                    let entry = FlatSpec {
                        var,
                        value: v,
                        span: spec.span,
                    };
                    if assign {
                        if let Some(first) = self.assigned.iter().find(|s| s.var == var) {
                            let d = Diagnostic::error(
                                codes::ASSIGNED_TWICE,
                                spec.span,
                                format!("`{}` is ASSIGNed twice", self.vars[var.0 as usize].name),
                            )
                            .with_secondary(first.span, "first ASSIGN");
                            self.push(d);
                            continue;
                        }
                        self.assigned.push(entry);
                    } else {
                        self.vars[var.0 as usize].default = v;
                        self.presets.push(entry);
                    }
                }
            }
        }
    }

    /// `E126` when the ASSIGNed value `v` lies outside the bounds of one of `ids` (one
    /// diagnostic per statement, naming the first such variable). NaN is never within bounds.
    fn check_assign_bounds(&mut self, ids: &[VarId], v: f64, span: Span) {
        let outside: Vec<VarId> = ids
            .iter()
            .copied()
            .filter(|id| {
                let var = &self.vars[id.0 as usize];
                !(var.lower <= v && v <= var.upper)
            })
            .collect();
        let Some(&first) = outside.first() else {
            return;
        };
        let var = &self.vars[first.0 as usize];
        let more = match outside.len() {
            1 => String::new(),
            n => format!(" (and {} more elements)", n - 1),
        };
        let d = Diagnostic::error(
            codes::ASSIGN_OUT_OF_BOUNDS,
            span,
            format!(
                "ASSIGNed value {v} of `{}` is outside its bounds [{}, {}]{more}",
                var.name, var.lower, var.upper
            ),
        )
        .with_label("value outside the bounds")
        .with_secondary(var.span, format!("declared here AS {}", var.type_name))
        .with_hint(format!(
            "ASSIGN a value in [{}, {}], or widen the LOWER/UPPER bounds (of TYPE {} or the \
             declaration) if the value is physical",
            var.lower, var.upper, var.type_name
        ));
        self.push(d);
    }

    fn spec_value(&mut self, value: &'a gmpc_lang::ast::Expr) -> Option<SolutionValue> {
        match &value.kind {
            ExprKind::String(s) => Some(SolutionValue::Text(s.clone())),
            ExprKind::Bool(b) => Some(SolutionValue::Number(f64::from(u8::from(*b)))),
            _ => self
                .eval_const(&ROOT, value, "a setting")
                .map(SolutionValue::Number),
        }
    }

    fn solution_parameter(&mut self, spec: &'a Spec) {
        let SpecKind::Assign { target, value } = &spec.kind else {
            self.error(
                codes::BAD_VALUE,
                spec.span,
                "WITHIN is not allowed in SOLUTIONPARAMETERS",
            );
            return;
        };
        let name = target.dotted();
        let Some(key) = SOLUTION_PARAMETER_KEYS.iter().find(|k| **k == name) else {
            let mut d = Diagnostic::error(
                codes::UNKNOWN_SOLUTION_PARAMETER,
                target.span,
                format!("unknown solution parameter `{name}`"),
            );
            d = match did_you_mean(&name, SOLUTION_PARAMETER_KEYS.iter().copied()) {
                Some(best) => d.with_hint(format!("did you mean `{best}`?")),
                None => d.with_hint(format!("known: {}", SOLUTION_PARAMETER_KEYS.join(", "))),
            };
            self.push(d);
            return;
        };
        if let Some(value) = self.spec_value(value) {
            self.procedure.solution_parameters.push(SolutionParameter {
                key,
                value,
                span: spec.span,
            });
        }
    }

    fn is_assigned(&self, v: VarId) -> bool {
        self.assigned.iter().any(|s| s.var == v)
    }

    fn require_assigned(&mut self, v: VarId, span: Span, role: &str) {
        if !self.is_assigned(v) {
            let name = self.vars[v.0 as usize].name.clone();
            let state = self.eqs.iter().any(|e| {
                self.arena
                    .leaves(&[e.residual])
                    .contains(&crate::expr::Leaf::Der(v))
            });
            let (label, hint) = if state {
                (
                    "a differential state, not an input",
                    format!(
                        "only ASSIGNed variables (inputs) may be moved; re-initialising a state \
                         (REINITIAL) is not in v1: move an input that drives `{name}` instead"
                    ),
                )
            } else {
                (
                    "not an input",
                    "only ASSIGNed variables may be moved; ASSIGN it in the PROCESS".to_string(),
                )
            };
            self.push(
                Diagnostic::error(
                    codes::NOT_ASSIGNED,
                    span,
                    format!("{role} `{name}` is not ASSIGNed"),
                )
                .with_label(label)
                .with_hint(hint),
            );
        }
    }

    fn controller(&mut self, c: &'a Controller) {
        let mut flat = FlatController {
            name: c.name.name.clone(),
            sample: None,
            prediction: None,
            control: None,
            variables: Vec::new(),
            options: Vec::new(),
            span: c.span,
        };
        for item in &c.items {
            match &item.kind {
                ControllerItemKind::Sample(e) => {
                    flat.sample = self.eval_const(&ROOT, e, "SAMPLE");
                }
                ControllerItemKind::Prediction(e) => {
                    flat.prediction = self.horizon(e, "PREDICTION");
                }
                ControllerItemKind::Control(e) => {
                    flat.control = self.horizon(e, "CONTROL");
                }
                ControllerItemKind::Options(specs) => {
                    for spec in specs {
                        if let SpecKind::Assign { target, value } = &spec.kind
                            && let Some(v) = self.spec_value(value)
                        {
                            flat.options.push((target.dotted(), v, spec.span));
                        }
                    }
                }
                ControllerItemKind::Variable {
                    role,
                    variable,
                    attrs,
                } => {
                    if let Some(cv) = self.control_variable(*role, variable, attrs, item.span) {
                        flat.variables.push(cv);
                    }
                }
            }
        }
        self.procedure.controllers.push(flat);
    }

    fn horizon(&mut self, e: &'a gmpc_lang::ast::Expr, what: &str) -> Option<u32> {
        let n = self.eval_int(&ROOT, e, what)?;
        if n < 1 || n > i64::from(u32::MAX) {
            self.error(
                codes::BAD_VALUE,
                e.span,
                format!("{what} must be a positive integer"),
            );
            return None;
        }
        Some(n as u32)
    }

    fn control_variable(
        &mut self,
        role: ControllerRole,
        path: &'a Path,
        attrs: &'a [gmpc_lang::ast::ControlAttr],
        span: Span,
    ) -> Option<ControlVariable> {
        let ids = self.vars_of(&ROOT, path, role.keyword())?;
        if ids.len() != 1 {
            self.error(
                codes::SHAPE_MISMATCH,
                path.span,
                "a controller variable must be a scalar",
            );
            return None;
        }
        let var = ids[0];
        if role != ControllerRole::Controlled
            && !self.refuse_selector(
                var,
                path.span,
                &format!("{} in a CONTROLLER", role.keyword()),
            )
        {
            self.require_assigned(var, path.span, role.keyword());
        }
        let mut cv = ControlVariable {
            role,
            var,
            lower: None,
            upper: None,
            rate: None,
            move_weight: None,
            weight: None,
            soft: None,
            target: None,
            span,
        };
        for a in attrs {
            let what = "a controller attribute";
            match &a.kind {
                ControlAttrKind::Lower(e) => cv.lower = self.eval_const(&ROOT, e, what),
                ControlAttrKind::Upper(e) => cv.upper = self.eval_const(&ROOT, e, what),
                ControlAttrKind::Rate(e) => cv.rate = self.eval_const(&ROOT, e, what),
                ControlAttrKind::MoveWeight(e) => cv.move_weight = self.eval_const(&ROOT, e, what),
                ControlAttrKind::Weight(e) => cv.weight = self.eval_const(&ROOT, e, what),
                ControlAttrKind::Soft(e) => cv.soft = self.eval_const(&ROOT, e, what),
                ControlAttrKind::Target { name, value } => {
                    cv.target = self.eval_const(&ROOT, value, what).map(|v| ControlTarget {
                        name: name.name.clone(),
                        value: v,
                        span: a.span,
                    });
                }
            }
        }
        Some(cv)
    }

    fn controller_index(&mut self, name: &gmpc_lang::ast::Ident) -> Option<u32> {
        let found = self
            .procedure
            .controllers
            .iter()
            .position(|c| c.name == name.name);
        if found.is_none() {
            let names: Vec<String> = self
                .procedure
                .controllers
                .iter()
                .map(|c| c.name.clone())
                .collect();
            let mut d = crate::resolve::undefined(
                "controller",
                &name.name,
                name.span,
                names.iter().map(String::as_str),
            );
            d.code = codes::UNKNOWN_CONTROLLER;
            self.push(d);
        }
        found.map(|i| i as u32)
    }

    fn task(&mut self, t: &'a Task) -> Option<FlatTask> {
        Some(match &t.kind {
            TaskKind::Sequence(tasks) => {
                FlatTask::Sequence(tasks.iter().filter_map(|t| self.task(t)).collect())
            }
            TaskKind::ContinueFor(e) => FlatTask::ContinueFor(
                self.eval_const(&ROOT, e, "a CONTINUE FOR duration")?,
                t.span,
            ),
            TaskKind::ContinueUntil(e) => {
                FlatTask::ContinueUntil(self.lower_cond(&ROOT, e)?, t.span)
            }
            TaskKind::Reset(specs) => {
                let mut out = Vec::new();
                for s in specs {
                    self.reset_spec(&ROOT, s, &mut out);
                }
                FlatTask::Reset(out, t.span)
            }
            TaskKind::Linearise(l) => FlatTask::Linearise(self.linearise(l), t.span),
            TaskKind::Activate(n) => FlatTask::Activate(self.controller_index(n)?, t.span),
            TaskKind::Deactivate(n) => FlatTask::Deactivate(self.controller_index(n)?, t.span),
            TaskKind::Message(s) => FlatTask::Message(s.value.clone(), t.span),
            TaskKind::Stop => FlatTask::Stop(t.span),
        })
    }

    fn linearise(&mut self, l: &'a gmpc_lang::ast::Linearise) -> FlatLinearise {
        let mut flat = FlatLinearise {
            name: l.name.name.clone(),
            inputs: Vec::new(),
            outputs: Vec::new(),
            file: None,
        };
        for item in &l.items {
            match &item.kind {
                LinItemKind::Inputs(paths) => {
                    for p in paths {
                        for v in self
                            .vars_of(&ROOT, p, "LINEARISE INPUTS")
                            .unwrap_or_default()
                        {
                            if !self.refuse_selector(v, p.span, "a LINEARISE input") {
                                self.require_assigned(v, p.span, "LINEARISE input");
                            }
                            flat.inputs.push(v);
                        }
                    }
                }
                LinItemKind::Outputs(paths) => {
                    for p in paths {
                        let vs = self
                            .vars_of(&ROOT, p, "LINEARISE OUTPUTS")
                            .unwrap_or_default();
                        flat.outputs.extend(vs);
                    }
                }
                LinItemKind::File(s) => flat.file = Some(s.value.clone()),
            }
        }
        flat
    }

    fn reset_spec(&mut self, ctx: &Ctx<'_>, spec: &'a Spec, out: &mut Vec<ResetSpec>) {
        match &spec.kind {
            SpecKind::Within { scope, body } => {
                self.within_specs(ctx, scope, body, |f, inner, s| f.reset_spec(inner, s, out));
            }
            SpecKind::Assign { target, value } => {
                let Some(targets) = self.reset_targets(ctx, target) else {
                    return;
                };
                let selector = match targets.as_slice() {
                    [ResetTarget::Var(v)] => self.selector_of(*v),
                    _ => None,
                };
                if let Some(sel) = selector {
                    // `RESET T.Mode := Draining ; END`: the value is a state.
                    let Some(v) = self.state_expr_value(sel, value) else {
                        return;
                    };
                    let v = self.arena.constant(v);
                    out.extend(targets.into_iter().map(|target| ResetSpec {
                        target,
                        value: v,
                        span: spec.span,
                    }));
                    return;
                }
                let Some(v) = self.lower_scalar(&ctx.with_mode(Mode::Reset), value) else {
                    return;
                };
                out.extend(targets.into_iter().map(|target| ResetSpec {
                    target,
                    value: v,
                    span: spec.span,
                }));
            }
        }
    }

    /// A RESET target: ASSIGNed variable(s), or `controller.target` at the process level.
    fn reset_targets(&mut self, ctx: &Ctx<'_>, target: &Path) -> Option<Vec<ResetTarget>> {
        if ctx.scope == 0 && target.segments.len() == 2 {
            let (c, t) = (&target.segments[0].name.name, &target.segments[1].name.name);
            if let Some(ci) = self.procedure.controllers.iter().position(|k| &k.name == c) {
                let found = self.procedure.controllers[ci]
                    .variables
                    .iter()
                    .position(|v| v.target.as_ref().is_some_and(|tg| &tg.name == t));
                return match found {
                    Some(vi) => Some(vec![ResetTarget::ControllerTarget {
                        controller: ci as u32,
                        variable: vi as u32,
                    }]),
                    None => {
                        let names: Vec<String> = self.procedure.controllers[ci]
                            .variables
                            .iter()
                            .filter_map(|v| v.target.as_ref().map(|t| t.name.clone()))
                            .collect();
                        self.push(crate::resolve::undefined(
                            "controller target",
                            t,
                            target.segments[1].name.span,
                            names.iter().map(String::as_str),
                        ));
                        None
                    }
                };
            }
        }
        let ids = self.vars_of(ctx, target, "RESET")?;
        for &v in &ids {
            self.require_assigned(v, target.span, "RESET target");
        }
        Some(ids.into_iter().map(ResetTarget::Var).collect())
    }
}
