//! Instance scopes and path resolution: what `P.R101.T`, `Drum.x(3)`, `Inlet.F` or a FOR index
//! names inside one instance.
//!
//! Each instance has a member table (parameters, variables, ports, units) in declaration order.
//! A path is resolved segment by segment: a unit (array element) opens its own member table, a
//! port gives access to its members, and a variable or parameter must be the last segment.
//! Indices are evaluated as structural integers in the context where the path is written.
//! Large member data (unit arrays, parameter values, port members) is shared (`Rc`), so looking
//! a member up costs O(1) whatever the array size.

use super::Flattener;
use super::codes;
use super::lower::Ctx;
use crate::expr::{ParamId, VarId};
use crate::resolve::{codes as rcodes, undefined};
use gmpc_lang::ast::{Expr, Path, PathSegment, PortDirection};
use gmpc_lang::{Diagnostic, Span};
use indexmap::IndexMap;
use std::rc::Rc;

/// The member variables of one port, by member name in declaration order.
pub(crate) type PortMembers = IndexMap<String, Shaped<VarId>>;

/// A block of consecutive ids with an array shape (empty `dims`: a scalar).
#[derive(Clone, Debug)]
pub(crate) struct Shaped<T> {
    pub dims: Vec<usize>,
    pub first: T,
}

/// One member of an instance scope.
#[derive(Clone, Debug)]
pub(crate) enum Member {
    /// A parameter: REAL ones have symbolic ids, all have values.
    Param {
        dims: Vec<usize>,
        values: Rc<[f64]>,
        first: Option<ParamId>,
    },
    /// A variable (array elements have consecutive ids).
    Var(Shaped<VarId>),
    /// A port, or an array of ports (`dims` not empty): the members of each port are variables
    /// of the owning instance.
    Port {
        direction: PortDirection,
        port_type: String,
        dims: Vec<usize>,
        /// The members of each port, row-major (one entry for a single port).
        elements: Rc<[PortMembers]>,
        span: Span,
    },
    /// A unit: the child instances, row-major.
    Unit {
        dims: Vec<usize>,
        instances: Rc<[u32]>,
    },
}

impl Member {
    pub(crate) fn kind_name(&self) -> &'static str {
        match self {
            Member::Param { .. } => "parameter",
            Member::Var(_) => "variable",
            Member::Port { .. } => "port",
            Member::Unit { .. } => "unit",
        }
    }
}

/// The scope of one instance.
#[derive(Debug, Default)]
pub(crate) struct InstanceData {
    /// Full dotted name (`""` for the process root).
    pub name: String,
    /// Members by name, in declaration order.
    pub members: IndexMap<String, (Member, Span)>,
}

impl InstanceData {
    /// `prefix.name`, or `name` at the root.
    pub fn child_name(&self, name: &str) -> String {
        if self.name.is_empty() {
            name.to_string()
        } else {
            format!("{}.{name}", self.name)
        }
    }
}

/// A SET recorded for a parameter by full name; its value is evaluated where it was written.
#[derive(Debug)]
pub(crate) struct Override<'a> {
    pub value: &'a Expr,
    pub scope: u32,
    pub span: Span,
    pub target_span: Span,
    pub used: bool,
}

/// What a path names.
#[derive(Clone, Debug)]
pub(crate) enum Target {
    /// A FOR index or a structural (INTEGER/LOGICAL) parameter value.
    Const(f64),
    /// REAL parameter element(s).
    Params {
        dims: Vec<usize>,
        ids: Vec<ParamId>,
        values: Vec<f64>,
    },
    /// Variable element(s).
    Vars { dims: Vec<usize>, ids: Vec<VarId> },
    /// Structural parameter array (INTEGER/LOGICAL).
    Consts { dims: Vec<usize>, values: Vec<f64> },
    /// A port of an instance (or all ports of a port array without an index): not a value.
    Port,
    /// A unit instance.
    Instance(u32),
}

/// `E114` for index value `i` (of expression `e`) outside `1..=d` of `seg`: inside FOR loops
/// the label gives the loop indices' values and the hint points at the loop bounds.
fn out_of_range(ctx: &Ctx<'_>, seg: &PathSegment, e: &Expr, i: i64, d: usize) -> Diagnostic {
    let d_err = Diagnostic::error(
        codes::BAD_INDEX,
        e.span,
        format!("index {i} is out of range 1..{d} of `{}`", seg.name.name),
    );
    let text = gmpc_lang::print::print_expr(e);
    let used: Vec<String> = ctx
        .loops
        .iter()
        .filter(|(n, _)| mentions(&text, n))
        .map(|(n, v)| format!("{n} = {v}"))
        .collect();
    if used.is_empty() {
        let elements = crate::dae::count(d, "element", "elements");
        return d_err.with_label(format!("`{}` has {elements} here", seg.name.name));
    }
    let example = if i < 1 {
        "`FOR i := 2 TO N` for an index `i - 1`"
    } else {
        "`TO N - 1` for an index `i + 1`"
    };
    d_err
        .with_label(format!("`{text}` is {i} when {}", used.join(", ")))
        .with_hint(format!(
            "the FOR loop runs past the array: valid indices are 1..{d}; \
             adjust its bounds (e.g. {example}) or the index"
        ))
}

/// Whether the printed expression `text` uses the name `name` (as a whole identifier).
fn mentions(text: &str, name: &str) -> bool {
    text.match_indices(name).any(|(at, _)| {
        let before = text[..at].chars().next_back();
        let after = text[at + name.len()..].chars().next();
        let ident =
            |c: Option<char>| c.is_some_and(|c| c.is_ascii_alphanumeric() || c == '_' || c == '.');
        !ident(before) && !ident(after)
    })
}

/// `name(i, j)` for element `offset` of an array of shape `dims` (row-major, 1-based).
pub(crate) fn element_name(name: &str, dims: &[usize], offset: usize) -> String {
    if dims.is_empty() {
        return name.to_string();
    }
    let mut idx = vec![0usize; dims.len()];
    let mut rest = offset;
    for k in (0..dims.len()).rev() {
        idx[k] = rest % dims[k] + 1;
        rest /= dims[k];
    }
    let parts: Vec<String> = idx.iter().map(ToString::to_string).collect();
    format!("{name}({})", parts.join(","))
}

impl<'a> Flattener<'a> {
    /// Resolves `path` in `ctx`, diagnosing unknown names (with did-you-mean) and bad indices.
    pub(crate) fn resolve(&mut self, ctx: &Ctx<'_>, path: &Path) -> Option<Target> {
        let first = &path.segments[0];
        if path.segments.len() == 1
            && first.indices.is_empty()
            && let Some(&(_, value)) = ctx.loops.iter().rev().find(|(n, _)| *n == first.name.name)
        {
            return Some(Target::Const(value));
        }
        self.resolve_from(ctx, path, 0, ctx.scope)
    }

    /// Resolves `path.segments[k..]` in `instance`.
    pub(super) fn resolve_from(
        &mut self,
        ctx: &Ctx<'_>,
        path: &Path,
        mut k: usize,
        mut instance: u32,
    ) -> Option<Target> {
        while k < path.segments.len() {
            let seg = &path.segments[k];
            let last = k + 1 == path.segments.len();
            let Some((member, _)) = self.instances[instance as usize]
                .members
                .get(&seg.name.name)
                .cloned()
            else {
                self.undefined_member(ctx, instance, path, k);
                return None;
            };
            match member {
                Member::Unit { dims, instances } => {
                    let offset = self.select(ctx, seg, &dims)?;
                    let chosen = match offset {
                        Some(o) => instances.get(o).copied(),
                        None if dims.is_empty() => instances.first().copied(),
                        None => return self.over_units(ctx, path, k, &dims, &instances),
                    };
                    // A unit is empty while it is being instantiated (e.g. a SET of one of its
                    // parameters that refers to the unit itself).
                    let Some(chosen) = chosen else {
                        self.error(
                            codes::NOT_CONSTANT,
                            seg.span,
                            format!("unit `{}` is not instantiated yet here", seg.name.name),
                        );
                        return None;
                    };
                    if last {
                        return Some(Target::Instance(chosen));
                    }
                    instance = chosen;
                    k += 1;
                }
                Member::Port {
                    dims,
                    elements,
                    span,
                    direction,
                    ..
                } => {
                    let offset = self.port_element(ctx, seg, &dims, span, direction)?;
                    if last {
                        return Some(Target::Port);
                    }
                    return match offset {
                        Some(o) => self.port_member(ctx, path, k, &elements[o]),
                        None => self.over_ports(ctx, path, k, &dims, &elements),
                    };
                }
                Member::Var(shaped) => {
                    self.no_more_segments(path, k, "variable")?;
                    let (dims, ids) = self.elements(ctx, seg, &shaped.dims, shaped.first.0)?;
                    return Some(Target::Vars {
                        dims,
                        ids: ids.into_iter().map(VarId).collect(),
                    });
                }
                Member::Param {
                    dims,
                    values,
                    first,
                } => {
                    self.no_more_segments(path, k, "parameter")?;
                    return self.param_target(ctx, seg, &dims, &values, first);
                }
            }
        }
        None
    }

    /// The element of a port (array) that segment `seg` selects: `Some(offset)` (0 for a
    /// single port), or `None` for a port array without an index. `E114` for an index on a
    /// single port, a wrong number of indices or one out of range.
    pub(super) fn port_element(
        &mut self,
        ctx: &Ctx<'_>,
        seg: &PathSegment,
        dims: &[usize],
        declared: Span,
        direction: PortDirection,
    ) -> Option<Option<usize>> {
        if dims.is_empty() && !seg.indices.is_empty() {
            let direction = match direction {
                PortDirection::Inlet => "INLET",
                PortDirection::Outlet => "OUTLET",
            };
            let name = &seg.name.name;
            self.push(
                gmpc_lang::Diagnostic::error(
                    codes::BAD_INDEX,
                    seg.span,
                    format!("port `{name}` is not an array and takes no index"),
                )
                .with_label("an index on a single port")
                .with_secondary(declared, "declared as one port")
                .with_hint(format!(
                    "write `{name}.<member>`, or declare an array of ports: `{name} AS ARRAY(N) OF {direction} <PortType>`"
                )),
            );
            return None;
        }
        match self.select(ctx, seg, dims)? {
            None if dims.is_empty() => Some(Some(0)),
            chosen => Some(chosen),
        }
    }

    /// The member after segment `k` (a port) of `path`, in the port's `members`.
    pub(super) fn port_member(
        &mut self,
        ctx: &Ctx<'_>,
        path: &Path,
        k: usize,
        members: &PortMembers,
    ) -> Option<Target> {
        let mseg = &path.segments[k + 1];
        let Some(shaped) = members.get(&mseg.name.name) else {
            self.push(undefined(
                "port member",
                &mseg.name.name,
                mseg.name.span,
                members.keys().map(String::as_str),
            ));
            return None;
        };
        self.no_more_segments(path, k + 1, "port member")?;
        let (dims, ids) = self.elements(ctx, mseg, &shaped.dims, shaped.first.0)?;
        Some(Target::Vars {
            dims,
            ids: ids.into_iter().map(VarId).collect(),
        })
    }

    fn param_target(
        &mut self,
        ctx: &Ctx<'_>,
        seg: &PathSegment,
        dims: &[usize],
        values: &[f64],
        first: Option<ParamId>,
    ) -> Option<Target> {
        let (sub_dims, offsets) = self.elements(ctx, seg, dims, 0)?;
        let vals: Vec<f64> = offsets.iter().map(|&o| values[o as usize]).collect();
        Some(match first {
            Some(p) => Target::Params {
                dims: sub_dims,
                ids: offsets.iter().map(|&o| ParamId(p.0 + o)).collect(),
                values: vals,
            },
            None if sub_dims.is_empty() => Target::Const(vals[0]),
            None => Target::Consts {
                dims: sub_dims,
                values: vals,
            },
        })
    }

    fn no_more_segments(&mut self, path: &Path, k: usize, what: &str) -> Option<()> {
        if let Some(next) = path.segments.get(k + 1) {
            self.error(
                rcodes::UNDEFINED_NAME,
                next.name.span,
                format!(
                    "`{}` is a {what} and has no member `{}`",
                    path.segments[k].name.name, next.name.name
                ),
            );
            return None;
        }
        Some(())
    }

    /// `E101` for `path.segments[k]`, not a member of `instance` (at `k = 0`: nor a loop index).
    fn undefined_member(&mut self, ctx: &Ctx<'_>, instance: u32, path: &Path, k: usize) {
        let seg = &path.segments[k];
        let data = &self.instances[instance as usize];
        if self.broken.contains(&data.child_name(&seg.name.name)) {
            return;
        }
        let mut candidates: Vec<&str> = data.members.keys().map(String::as_str).collect();
        if k == 0 {
            candidates.extend(ctx.loops.iter().map(|(n, _)| *n));
        }
        let d = if k == 0 {
            undefined("name", &seg.name.name, seg.name.span, candidates)
        } else {
            let owner = Path {
                segments: path.segments[..k].to_vec(),
                span: path.span,
            };
            crate::resolve::undefined_member(
                &super::over_units::path_text(&owner, usize::MAX, None),
                &seg.name.name,
                seg.name.span,
                candidates,
            )
        };
        self.push(d);
    }

    /// Selects one element of an array member when indices are given. `Ok(None)`: no indices.
    pub(super) fn select(
        &mut self,
        ctx: &Ctx<'_>,
        seg: &PathSegment,
        dims: &[usize],
    ) -> Option<Option<usize>> {
        if seg.indices.is_empty() {
            return Some(None);
        }
        if seg.indices.len() != dims.len() {
            self.error(
                codes::BAD_INDEX,
                seg.span,
                format!(
                    "`{}` has {} but {} given",
                    seg.name.name,
                    crate::dae::count(dims.len(), "dimension", "dimensions"),
                    match seg.indices.len() {
                        1 => "1 index is".to_owned(),
                        n => format!("{n} indices are"),
                    }
                ),
            );
            return None;
        }
        let mut offset = 0usize;
        for (e, &d) in seg.indices.iter().zip(dims) {
            let i = self.eval_int(ctx, e, "an array index")?;
            if i < 1 || i as usize > d {
                self.push(out_of_range(ctx, seg, e, i, d));
                return None;
            }
            offset = offset * d + (i as usize - 1);
        }
        Some(Some(offset))
    }

    /// The ids (`first + offset`) selected by a segment's indices: one element, or all.
    fn elements(
        &mut self,
        ctx: &Ctx<'_>,
        seg: &PathSegment,
        dims: &[usize],
        first: u32,
    ) -> Option<(Vec<usize>, Vec<u32>)> {
        match self.select(ctx, seg, dims)? {
            Some(o) => Some((Vec::new(), vec![first + o as u32])),
            None => {
                let n: usize = dims.iter().product();
                Some((dims.to_vec(), (0..n as u32).map(|o| first + o).collect()))
            }
        }
    }

    /// Adds a member to an instance scope; a clash is `E102`.
    pub(crate) fn declare(
        &mut self,
        instance: u32,
        name: &str,
        member: Member,
        span: Span,
    ) -> bool {
        let members = &mut self.instances[instance as usize].members;
        if let Some((existing, first)) = members.get(name) {
            let d = gmpc_lang::Diagnostic::error(
                rcodes::DUPLICATE,
                span,
                format!("`{name}` is declared twice"),
            )
            .with_label("second declaration")
            .with_secondary(
                *first,
                format!("first declared here as a {}", existing.kind_name()),
            );
            self.push(d);
            return false;
        }
        members.insert(name.to_string(), (member, span));
        true
    }
}
