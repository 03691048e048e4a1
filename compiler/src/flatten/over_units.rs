//! Paths through a unit array without an index (`T.q` for `T AS ARRAY(3) OF Tank`) inside a
//! reduction: `SIGMA(T.q)` is `T(1).q + T(2).q + T(3).q`; the same for a port array (`In.F` for
//! `In AS ARRAY(3) OF INLET Stream`: `SIGMA(In.F)` is `In(1).F + In(2).F + In(3).F`).
//!
//! Why here, in path resolution: a path that fans out over the units of an array resolves to the
//! same kind of target as an array member (variables, parameters, structural constants), with the
//! unit dimensions in front of the member's own (`T.x(2)` has shape `[3]`, `T.x` with
//! `x AS ARRAY(2)` has shape `[3, 2]`, `C.T.q` over nested arrays `[2, 3]`), so everything that
//! works on arrays inside SIGMA/PRODUCT — element-wise arithmetic, `$`, parameters, the unit
//! check of the flat sum — works on it unchanged, and SIGMA reduces over every element as it does
//! for a multi-dimensional variable array. Outside a reduction a unit array still needs an index
//! (`E114`, with a hint), so an equation never silently turns into one equation per unit.
//!
//! Not supported (each a diagnostic with a hint): units whose members have different shapes
//! (a member array sized by a per-unit parameter, or nested unit arrays of different lengths),
//! since the element-wise result has to be rectangular; a unit array, port or sub-unit used as
//! the value itself.

use super::Flattener;
use super::codes;
use super::scope::{PortMembers, Target};
use crate::expr::{ParamId, VarId};
use crate::resolve::codes as rcodes;
use gmpc_lang::Diagnostic;
use gmpc_lang::ast::Path;

/// The targets of one path in every unit of an array, stacked unit by unit.
enum Stack {
    Vars(Vec<VarId>),
    Params(Vec<ParamId>, Vec<f64>),
    Consts(Vec<f64>),
}

impl<'a> Flattener<'a> {
    /// Resolves `path.segments[k + 1..]` in every unit of the array named by segment `k` (which
    /// has no index) and stacks the results (`E114` outside a reduction).
    pub(super) fn over_units(
        &mut self,
        ctx: &super::lower::Ctx<'_>,
        path: &Path,
        k: usize,
        dims: &[usize],
        instances: &[u32],
    ) -> Option<Target> {
        let seg = &path.segments[k];
        let name = &seg.name.name;
        if self.refuse_over_units(path, k, dims) {
            return None;
        }
        if instances.len() != dims.iter().product::<usize>() {
            self.error(
                codes::NOT_CONSTANT,
                seg.span,
                format!("unit array `{name}` is not instantiated yet here"),
            );
            return None;
        }
        let mut stack: Option<Stack> = None;
        let mut member_dims: Option<Vec<usize>> = None;
        for (u, &child) in instances.iter().enumerate() {
            let target = self.resolve_from(ctx, path, k + 1, child)?;
            let (these_dims, part) = match target {
                Target::Vars { dims, ids } => (dims, Stack::Vars(ids)),
                Target::Params { dims, ids, values } => (dims, Stack::Params(ids, values)),
                Target::Consts { dims, values } => (dims, Stack::Consts(values)),
                Target::Const(v) => (Vec::new(), Stack::Consts(vec![v])),
                Target::Port | Target::Instance(_) => {
                    self.push(
                        Diagnostic::error(
                            rcodes::WRONG_KIND,
                            path.span,
                            format!("`{}` names a port or unit, not a value", path.dotted()),
                        )
                        .with_label("a port or unit is not a value")
                        .with_hint(
                            "reduce over a variable or parameter member (of a port: `T.Inlet.F`)",
                        ),
                    );
                    return None;
                }
            };
            match &member_dims {
                None => member_dims = Some(these_dims),
                Some(d) if *d != these_dims => {
                    self.ragged(path, k, dims, u, d, &these_dims);
                    return None;
                }
                Some(_) => {}
            }
            stack = Some(match (stack, part) {
                (None, part) => part,
                (Some(Stack::Vars(mut a)), Stack::Vars(b)) => {
                    a.extend(b);
                    Stack::Vars(a)
                }
                (Some(Stack::Params(mut a, mut av)), Stack::Params(b, bv)) => {
                    a.extend(b);
                    av.extend(bv);
                    Stack::Params(a, av)
                }
                (Some(Stack::Consts(mut a)), Stack::Consts(b)) => {
                    a.extend(b);
                    Stack::Consts(a)
                }
                // The units of one array share a model, so a member has one kind in all.
                (Some(_), _) => {
                    self.error(
                        codes::SHAPE_MISMATCH,
                        path.span,
                        format!("`{}` is not of one kind in every unit", path.dotted()),
                    );
                    return None;
                }
            });
        }
        let mut all_dims = dims.to_vec();
        all_dims.extend(member_dims.unwrap_or_default());
        Some(match stack {
            Some(Stack::Vars(ids)) => Target::Vars {
                dims: all_dims,
                ids,
            },
            Some(Stack::Params(ids, values)) => Target::Params {
                dims: all_dims,
                ids,
                values,
            },
            Some(Stack::Consts(values)) => Target::Consts {
                dims: all_dims,
                values,
            },
            // An empty unit array: no elements.
            None => Target::Vars {
                dims: all_dims,
                ids: Vec::new(),
            },
        })
    }

    /// Resolves the member after segment `k` (a port array without an index, `In.F`) in every
    /// port of the array and stacks the results, the port dimensions first (`E114` outside a
    /// reduction, as for unit arrays).
    pub(super) fn over_ports(
        &mut self,
        ctx: &super::lower::Ctx<'_>,
        path: &Path,
        k: usize,
        dims: &[usize],
        elements: &[PortMembers],
    ) -> Option<Target> {
        if self.refuse_outside_reduction(path, k, dims, "port") {
            return None;
        }
        let mut ids = Vec::new();
        let mut member_dims = Vec::new();
        for members in elements {
            // The ports of one array share a PORT_TYPE: every member has one shape in all.
            let Target::Vars { dims, ids: these } = self.port_member(ctx, path, k, members)? else {
                return None;
            };
            member_dims = dims;
            ids.extend(these);
        }
        let mut all_dims = dims.to_vec();
        all_dims.extend(member_dims);
        Some(Target::Vars {
            dims: all_dims,
            ids,
        })
    }

    /// Diagnoses an array of `kind`s ("unit", "port") named without an index outside a
    /// reduction (`E114`, with the indexed spelling as a hint); `true` when refused.
    fn refuse_outside_reduction(
        &mut self,
        path: &Path,
        k: usize,
        dims: &[usize],
        kind: &str,
    ) -> bool {
        if self.reductions > 0 {
            return false;
        }
        let seg = &path.segments[k];
        let name = &seg.name.name;
        self.push(
            Diagnostic::error(
                codes::BAD_INDEX,
                seg.span,
                format!("{kind} array `{name}` needs an index"),
            )
            .with_label(format!("`{name}` is an array of {} {kind}s", units(dims)))
            .with_hint(index_hint(path, k, dims, kind)),
        );
        true
    }

    /// Diagnoses a unit array without an index outside a reduction (`E114`) or as the value
    /// itself (`E105`); `true` when refused.
    fn refuse_over_units(&mut self, path: &Path, k: usize, dims: &[usize]) -> bool {
        if self.refuse_outside_reduction(path, k, dims, "unit") {
            return true;
        }
        let seg = &path.segments[k];
        let name = &seg.name.name;
        if k + 1 == path.segments.len() {
            self.push(
                Diagnostic::error(
                    rcodes::WRONG_KIND,
                    seg.span,
                    format!("unit array `{name}` is used where a value is expected"),
                )
                .with_label("a unit is not a value")
                .with_hint(format!(
                    "reduce over a member of its units, e.g. `SIGMA({name}.x)` for a variable `x` of the unit model"
                )),
            );
            return true;
        }
        false
    }

    /// The units of an array give the rest of the path different shapes.
    fn ragged(
        &mut self,
        path: &Path,
        k: usize,
        dims: &[usize],
        unit: usize,
        first: &[usize],
        other: &[usize],
    ) {
        let name = &path.segments[k].name.name;
        let prefix = match k {
            0 => String::new(),
            _ => {
                let before = Path {
                    segments: path.segments[..k].to_vec(),
                    span: path.span,
                };
                format!("{}.", path_text(&before, usize::MAX, None))
            }
        };
        let which = prefix.clone() + &super::scope::element_name(name, dims, unit);
        let first_unit = prefix + &super::scope::element_name(name, dims, 0);
        let rest = Path {
            segments: path.segments[k + 1..].to_vec(),
            span: path.span,
        };
        let rest = path_text(&rest, usize::MAX, None);
        self.push(
            Diagnostic::error(
                codes::SHAPE_MISMATCH,
                path.span,
                format!(
                    "`{}` has shape {first:?} in `{first_unit}` but {other:?} in `{which}`",
                    path.dotted()
                ),
            )
            .with_label("a reduction over a unit array needs the same shape in every unit")
            .with_hint(format!(
                "unit arrays of different lengths are not reduced together; reduce unit by unit, e.g. `SIGMA({first_unit}.{rest}) + SIGMA({which}.{rest})`"
            )),
        );
    }
}

/// `3` or `2 x 3`.
fn units(dims: &[usize]) -> String {
    let parts: Vec<String> = dims.iter().map(ToString::to_string).collect();
    parts.join(" x ")
}

/// `path` as written (indices printed), segment `k` with `k_indices` instead of its own.
pub(super) fn path_text(path: &Path, k: usize, k_indices: Option<&str>) -> String {
    let parts: Vec<String> = path
        .segments
        .iter()
        .enumerate()
        .map(|(i, s)| match k_indices {
            Some(ix) if i == k => format!("{}({ix})", s.name.name),
            _ if s.indices.is_empty() => s.name.name.clone(),
            _ => {
                let ix: Vec<String> = s.indices.iter().map(gmpc_lang::print::print_expr).collect();
                format!("{}({})", s.name.name, ix.join(", "))
            }
        })
        .collect();
    parts.join(".")
}

/// The hint of `E114` for `T.q` (`what` = "unit") or `In.F` ("port"): index one, or reduce
/// over all of them.
fn index_hint(path: &Path, k: usize, dims: &[usize], what: &str) -> String {
    let ones = vec!["1"; dims.len()].join(", ");
    let indexed = path_text(path, k, Some(&ones));
    if k + 1 == path.segments.len() {
        return format!("index one {what}, e.g. `{indexed}`");
    }
    let whole = path_text(path, k, None);
    format!(
        "index one {what}, e.g. `{indexed}`, or reduce over all {what}s: `SIGMA({whole})` or `PRODUCT({whole})`"
    )
}
