//! Instantiation of one model instance: SET overrides, PARAMETERs, VARIABLEs, PORTs, UNITs (which
//! recurse), then EQUATIONs and TOPOLOGY of the whole EXTENDS chain.

use super::Flattener;
use super::codes;
use super::lower::{Ctx, Mode};
use super::scope::{InstanceData, Member, Override, Shaped, element_name};
use super::topology::InletArray;
use crate::expr::{ParamId, VarId};
use crate::flat::{FlatInstance, FlatParam, FlatVar, ValueTarget};
use crate::resolve::{codes as rcodes, undefined};
use gmpc_lang::Span;
use gmpc_lang::ast::{
    Attr, AttrKind, Expr, Model, ModelSection, ParamDecl, ParamKind, PortDecl, PortDirection, Spec,
    SpecKind, UnitDecl, VarDecl,
};
use indexmap::IndexMap;

/// Largest number of scalar elements of one declaration (a guard against runaway sizes).
const MAX_ELEMENTS: usize = 10_000_000;

/// Deepest nesting of UNITs (an instance inside an instance …) that is instantiated: real
/// hierarchies are a few levels deep, and instantiation recurses per level (a generated chain
/// of 10 000 models overflowed the stack).
pub const MAX_UNIT_DEPTH: usize = 64;

impl<'a> Flattener<'a> {
    /// Creates instance `name` of `model` under `parent` and instantiates it completely.
    pub(crate) fn instantiate(
        &mut self,
        name: String,
        model: &'a Model,
        parent: u32,
        span: Span,
        ancestors: &mut Vec<&'a Model>,
    ) -> u32 {
        let chain = self.chain(model);
        let id = self.new_instance(name, &model.name.name, Some(parent), span);
        if ancestors.iter().any(|m| std::ptr::eq(*m, model)) {
            self.error(
                codes::RECURSIVE_INSTANCE,
                span,
                format!("model `{}` instantiates itself", model.name.name),
            );
            return id;
        }
        if ancestors.len() >= MAX_UNIT_DEPTH {
            let d = gmpc_lang::Diagnostic::error(
                codes::RECURSIVE_INSTANCE,
                span,
                format!("UNITs nested deeper than {MAX_UNIT_DEPTH} levels"),
            )
            .with_label(format!("`{}` is instantiated here, {MAX_UNIT_DEPTH} UNITs down", model.name.name))
            .with_hint("model hierarchies are a few levels deep: check for a chain of models each holding the next");
            self.push(d);
            return id;
        }
        ancestors.push(model);
        self.record_model_sets(id, &chain);
        for m in &chain {
            for section in &m.sections {
                if let ModelSection::Parameter(s) = section {
                    for decl in &s.items {
                        self.declare_params(id, decl);
                    }
                }
            }
        }
        for m in &chain {
            for section in &m.sections {
                match section {
                    ModelSection::Variable(s) => {
                        for decl in &s.items {
                            self.declare_vars(id, decl);
                        }
                    }
                    ModelSection::Port(s) => {
                        for decl in &s.items {
                            for port_name in &decl.names {
                                self.declare_port(id, port_name, decl);
                            }
                        }
                    }
                    ModelSection::Selector(s) => {
                        for decl in &s.items {
                            self.declare_selectors(id, decl);
                        }
                    }
                    _ => {}
                }
            }
        }
        for m in &chain {
            for section in &m.sections {
                if let ModelSection::Unit(s) = section {
                    for decl in &s.items {
                        self.declare_units(id, decl, ancestors);
                    }
                }
            }
        }
        ancestors.pop();
        let ctx = Ctx {
            scope: id,
            loops: &[],
            mode: Mode::Equation,
        };
        for m in &chain {
            for section in &m.sections {
                match section {
                    ModelSection::Equation(s) => self.model_equations(&ctx, &s.items),
                    ModelSection::Topology(s) => self.topology(id, &s.items),
                    _ => {}
                }
            }
        }
        id
    }

    pub(crate) fn new_instance(
        &mut self,
        name: String,
        model: &str,
        parent: Option<u32>,
        span: Span,
    ) -> u32 {
        let id = self.instances.len() as u32;
        self.flat_instances.push(FlatInstance {
            name: name.clone(),
            model: model.to_string(),
            parent,
            span,
            inlet_members: 0,
        });
        self.instances.push(InstanceData {
            name,
            members: IndexMap::new(),
        });
        id
    }

    /// Records the SETs of the instance's models as overrides (outer SETs, recorded earlier, win).
    fn record_model_sets(&mut self, id: u32, chain: &[&'a Model]) {
        // Later models of the chain (children) override their bases: walk children first.
        for m in chain.iter().rev() {
            for section in &m.sections {
                if let ModelSection::Set(s) = section {
                    for spec in &s.items {
                        self.record_set(id, id, "", spec);
                    }
                }
            }
        }
    }

    /// Records one SET spec written in scope `scope`, with target paths relative to instance
    /// `base` plus `prefix` (from WITHIN).
    pub(crate) fn record_set(&mut self, scope: u32, base: u32, prefix: &str, spec: &'a Spec) {
        match &spec.kind {
            SpecKind::Assign { target, value } => {
                let Some(relative) = self.path_key(scope, target) else {
                    return;
                };
                let relative = join(prefix, &relative);
                let key = self.instances[base as usize].child_name(&relative);
                self.overrides.entry(key).or_insert(Override {
                    value,
                    scope,
                    span: spec.span,
                    target_span: target.span,
                    used: false,
                });
            }
            SpecKind::Within {
                scope: within,
                body,
            } => {
                let Some(relative) = self.path_key(scope, within) else {
                    return;
                };
                let prefix = join(prefix, &relative);
                for s in body {
                    self.record_set(scope, base, &prefix, s);
                }
            }
        }
    }

    /// The textual key of a path (`R101.x(2)`), indices evaluated as constants in `scope`.
    fn path_key(&mut self, scope: u32, path: &gmpc_lang::ast::Path) -> Option<String> {
        let ctx = Ctx {
            scope,
            loops: &[],
            mode: Mode::Constant,
        };
        let mut parts = Vec::with_capacity(path.segments.len());
        for seg in &path.segments {
            if seg.indices.is_empty() {
                parts.push(seg.name.name.clone());
            } else {
                let mut idx = Vec::new();
                for e in &seg.indices {
                    idx.push(self.eval_int(&ctx, e, "an index")?.to_string());
                }
                parts.push(format!("{}({})", seg.name.name, idx.join(",")));
            }
        }
        Some(parts.join("."))
    }

    /// Evaluates array dimensions (non-negative integers).
    fn dims(&mut self, scope: u32, dims: Option<&Vec<Expr>>) -> Option<Vec<usize>> {
        let ctx = Ctx {
            scope,
            loops: &[],
            mode: Mode::Constant,
        };
        let mut out = Vec::new();
        for e in dims.map(Vec::as_slice).unwrap_or(&[]) {
            let n = self.eval_int(&ctx, e, "an array size")?;
            if n < 0 {
                self.error(
                    codes::NON_INTEGER_RANGE,
                    e.span,
                    format!("array size {n} is negative"),
                );
                return None;
            }
            out.push(n as usize);
        }
        if out.iter().product::<usize>() > MAX_ELEMENTS {
            let span = dims.and_then(|d| d.first()).map(|e| e.span)?;
            self.error(codes::NON_INTEGER_RANGE, span, "array too large");
            return None;
        }
        Some(out)
    }

    fn declare_params(&mut self, id: u32, decl: &'a ParamDecl) {
        let Some(dims) = self.dims(id, decl.dims.as_ref()) else {
            return;
        };
        let n: usize = dims.iter().product();
        let unit = unit_attr(&decl.attrs);
        let default = decl.attrs.iter().find_map(|a| match &a.kind {
            AttrKind::Default(e) => Some(e),
            _ => None,
        });
        for name in &decl.names {
            let full = self.instances[id as usize].child_name(&name.name);
            let first = (decl.kind == ParamKind::Real).then_some(ParamId(self.params.len() as u32));
            let mut values = Vec::with_capacity(n);
            for k in 0..n {
                let elem = element_name(&full, &dims, k);
                let found = self.param_value(id, &elem, &full, decl.kind, default, name.span);
                let (value, value_span) = found.map_or((0.0, name.span), |f| (f.0, f.1));
                values.push(value);
                if decl.kind == ParamKind::Real {
                    if let Some((_, span, expr, scope)) = found {
                        let target = ValueTarget::Param(ParamId(self.params.len() as u32));
                        self.record_value_check(target, scope, expr, span);
                    }
                    self.params.push(FlatParam {
                        name: elem,
                        value,
                        unit: unit.clone(),
                        span: name.span,
                        value_span,
                    });
                }
            }
            let member = Member::Param {
                dims: dims.clone(),
                values: values.into(),
                first,
            };
            self.declare(id, &name.name, member, name.span);
        }
    }

    /// The value of parameter element `elem` (of parameter `whole`): a SET of the element, a SET
    /// of the whole parameter, or the DEFAULT evaluated in the instance.
    fn param_value(
        &mut self,
        id: u32,
        elem: &str,
        whole: &str,
        kind: ParamKind,
        default: Option<&'a Expr>,
        span: Span,
    ) -> Option<(f64, Span, &'a Expr, u32)> {
        let found = [elem, whole].into_iter().find_map(|key| {
            self.overrides.get_mut(key).map(|o| {
                o.used = true;
                (o.value, o.scope, o.span)
            })
        });
        let (expr, scope, value_span) = match (found, default) {
            (Some(f), _) => f,
            (None, Some(d)) => (d, id, d.span),
            (None, None) => {
                let d = gmpc_lang::Diagnostic::error(
                    codes::PARAMETER_WITHOUT_VALUE,
                    span,
                    format!("parameter `{whole}` has no value"),
                )
                .with_label("no DEFAULT and no SET")
                .with_hint("give it a DEFAULT, or SET it in the enclosing model or the PROCESS");
                self.push(d);
                return None;
            }
        };
        let ctx = Ctx {
            scope,
            loops: &[],
            mode: Mode::Constant,
        };
        let value = if kind == ParamKind::Logical {
            let c = self.lower_cond(&ctx, expr)?;
            match self.arena.as_bool(c) {
                Some(b) => f64::from(u8::from(b)),
                None => {
                    self.error(
                        codes::NOT_CONSTANT,
                        expr.span,
                        "a LOGICAL value must be constant",
                    );
                    return None;
                }
            }
        } else {
            let v = self.eval_const(&ctx, expr, "a parameter value")?;
            if kind == ParamKind::Integer && v.fract() != 0.0 {
                self.error(
                    codes::NON_INTEGER_RANGE,
                    expr.span,
                    format!("INTEGER parameter `{whole}` is given the value {v}"),
                );
                return None;
            }
            v
        };
        Some((value, value_span, expr, scope))
    }

    fn declare_vars(&mut self, id: u32, decl: &'a VarDecl) {
        for name in &decl.names {
            let full = self.instances[id as usize].child_name(&name.name);
            if let Some(shaped) = self.new_vars(id, &full, decl, name.span) {
                self.declare(id, &name.name, Member::Var(shaped), name.span);
            }
        }
    }

    /// Creates the scalar variables of one declared name (all array elements).
    fn new_vars(
        &mut self,
        id: u32,
        full: &str,
        decl: &'a VarDecl,
        span: Span,
    ) -> Option<Shaped<VarId>> {
        let dims = self.dims(id, decl.dims.as_ref())?;
        let Some(ty) = self.decls.types.get(decl.type_name.name.as_str()).copied() else {
            let d = if self.decls.models.contains_key(decl.type_name.name.as_str())
                || self
                    .decls
                    .port_types
                    .contains_key(decl.type_name.name.as_str())
            {
                gmpc_lang::Diagnostic::error(
                    rcodes::WRONG_KIND,
                    decl.type_name.span,
                    format!("`{}` is not a variable TYPE", decl.type_name.name),
                )
                .with_hint("sub-models are declared in a UNIT section, ports in PORT")
            } else {
                undefined(
                    "type",
                    &decl.type_name.name,
                    decl.type_name.span,
                    self.decls.types.keys().copied(),
                )
            };
            self.push(d);
            self.broken.insert(full.to_string());
            return None;
        };
        let ctx = Ctx {
            scope: id,
            loops: &[],
            mode: Mode::Constant,
        };
        let attr_value = |f: &mut Self, pick: fn(&AttrKind) -> Option<&Expr>, base: &Expr| {
            let e = decl
                .attrs
                .iter()
                .find_map(|a| pick(&a.kind))
                .unwrap_or(base);
            f.eval_const(&ctx, e, "a bound or default").unwrap_or(0.0)
        };
        let default = attr_value(
            self,
            |a| match a {
                AttrKind::Default(e) => Some(e),
                _ => None,
            },
            &ty.default,
        );
        let lower = attr_value(
            self,
            |a| match a {
                AttrKind::Lower(e) => Some(e),
                _ => None,
            },
            &ty.lower,
        );
        let upper = attr_value(
            self,
            |a| match a {
                AttrKind::Upper(e) => Some(e),
                _ => None,
            },
            &ty.upper,
        );
        let unit = unit_attr(&decl.attrs).or_else(|| ty.unit.as_ref().map(|u| u.value.clone()));
        let first = VarId(self.vars.len() as u32);
        let n: usize = dims.iter().product();
        for k in 0..n {
            self.vars.push(FlatVar {
                name: element_name(full, &dims, k),
                type_name: ty.name.name.clone(),
                default,
                lower,
                upper,
                unit: unit.clone(),
                span,
                instance: id,
            });
        }
        Some(Shaped { dims, first })
    }

    /// Declares port `name` of `decl` (one port, or an array of them) in instance `id`: the
    /// members of every port become variables of the instance (`M.In(2).F`).
    fn declare_port(&mut self, id: u32, name: &'a gmpc_lang::ast::Ident, decl: &'a PortDecl) {
        let port_type = &decl.port_type;
        let Some(pt) = self.decls.port_types.get(port_type.name.as_str()).copied() else {
            let d = undefined(
                "port type",
                &port_type.name,
                port_type.span,
                self.decls.port_types.keys().copied(),
            );
            self.push(d);
            let full = self.instances[id as usize].child_name(&name.name);
            self.broken.insert(full);
            return;
        };
        let Some(dims) = self.dims(id, decl.dims.as_ref()) else {
            return;
        };
        let full = self.instances[id as usize].child_name(&name.name);
        let n: usize = dims.iter().product();
        let mut elements = Vec::with_capacity(n);
        let mut count = 0u32;
        for k in 0..n {
            let port = element_name(&full, &dims, k);
            let mut members = IndexMap::new();
            for member in &pt.members {
                for m in &member.names {
                    let member_full = format!("{port}.{}", m.name);
                    if let Some(shaped) = self.new_vars(id, &member_full, member, m.span) {
                        count += shaped.dims.iter().product::<usize>() as u32;
                        members.insert(m.name.clone(), shaped);
                    }
                }
            }
            elements.push(members);
        }
        if decl.direction == PortDirection::Inlet {
            self.flat_instances[id as usize].inlet_members += count;
            if !dims.is_empty() {
                self.inlet_arrays.push(InletArray {
                    name: full,
                    member: name.name.clone(),
                    dims: dims.clone(),
                    instance: id,
                    span: name.span,
                });
            }
        }
        let member = Member::Port {
            direction: decl.direction,
            port_type: pt.name.name.clone(),
            dims,
            elements: elements.into(),
            span: name.span,
        };
        self.declare(id, &name.name, member, name.span);
    }

    /// Instantiates the units of one UNIT declaration under instance `id`.
    pub(crate) fn declare_units(
        &mut self,
        id: u32,
        decl: &'a UnitDecl,
        ancestors: &mut Vec<&'a Model>,
    ) {
        let Some(model) = self.decls.models.get(decl.model.name.as_str()).copied() else {
            let d = undefined(
                "model",
                &decl.model.name,
                decl.model.span,
                self.decls.models.keys().copied(),
            );
            self.push(d);
            for name in &decl.names {
                let full = self.instances[id as usize].child_name(&name.name);
                self.broken.insert(full);
            }
            return;
        };
        let Some(dims) = self.dims(id, decl.dims.as_ref()) else {
            return;
        };
        for name in &decl.names {
            let full = self.instances[id as usize].child_name(&name.name);
            let n: usize = dims.iter().product();
            // Declare first (with no instances yet) so that a clash is reported before the work.
            if !self.declare(
                id,
                &name.name,
                Member::Unit {
                    dims: dims.clone(),
                    instances: std::rc::Rc::from(Vec::new()),
                },
                name.span,
            ) {
                continue;
            }
            let mut children = Vec::with_capacity(n);
            for k in 0..n {
                let child_name = element_name(&full, &dims, k);
                children.push(self.instantiate(child_name, model, id, name.span, ancestors));
            }
            if let Some((Member::Unit { instances, .. }, _)) =
                self.instances[id as usize].members.get_mut(&name.name)
            {
                *instances = children.into();
            }
        }
    }
}

fn unit_attr(attrs: &[Attr]) -> Option<String> {
    attrs.iter().find_map(|a| match &a.kind {
        AttrKind::Unit(s) => Some(s.value.clone()),
        _ => None,
    })
}

fn join(prefix: &str, rest: &str) -> String {
    if prefix.is_empty() {
        rest.to_string()
    } else {
        format!("{prefix}.{rest}")
    }
}
