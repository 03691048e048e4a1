//! TOPOLOGY: connections become member-wise equalities, after direction, type and
//! connected-once checks; FOR loops of connections; connections between the ports of whole
//! unit arrays.
//!
//! Why two forms for unit arrays: a train of units (`T AS ARRAY(N) OF Tank`) is wired unit by
//! unit with shifted indices, which is a loop (`FOR i := 1 TO N - 1 DO T(i).Out -> T(i+1).In ;
//! END`), while two parallel arrays are wired element by element, which needs no loop
//! (`A.Out -> B.In` is `A(i).Out -> B(i).In` for every `i`). A path through a unit array
//! without an index names the port of every unit (row-major, nested arrays fan out in turn, as
//! in `SIGMA(T.q)`); both sides must name the same number of ports in the same shape (`E108`,
//! since one OUTLET connects to one INLET), and every element connection is checked like a
//! single one. An index out of range is `E114` where it is written, with the loop value in the
//! message.

use super::Flattener;
use super::codes;
use super::lower::{Ctx, Mode};
use super::scope::{Member, PortMembers, element_name};
use crate::expr::VarId;
use crate::flat::{EqOrigin, FlatEq};
use crate::resolve::codes as rcodes;
use gmpc_lang::ast::{Connection, ConnectionLoop, Path, PortDirection, TopologyItem};
use gmpc_lang::{Diagnostic, Span};

/// One port a connection path names.
struct PortEnd {
    /// Unique full name (`P.T(2).Out`): the key of "connected twice".
    key: String,
    direction: PortDirection,
    port_type: String,
    /// The port's member variables, in declaration order.
    vars: Vec<VarId>,
    /// The port's declaration.
    declared: Span,
}

/// The ports a connection path names: one (`dims` empty) or an array of them.
struct PortEnds {
    dims: Vec<usize>,
    ends: Vec<PortEnd>,
}

/// A declared array of INLET ports, checked for unconnected elements at the end.
#[derive(Debug)]
pub(crate) struct InletArray {
    /// Full name of the array (`F.M.In`).
    pub name: String,
    /// Its name in the owning instance (`In`).
    pub member: String,
    pub dims: Vec<usize>,
    /// The instance that owns it.
    pub instance: u32,
    /// The port's name in its declaration.
    pub span: Span,
}

impl<'a> Flattener<'a> {
    /// The TOPOLOGY statements of instance `id`.
    pub(crate) fn topology(&mut self, id: u32, items: &'a [TopologyItem]) {
        let ctx = Ctx {
            scope: id,
            loops: &[],
            mode: Mode::Equation,
        };
        self.topology_items(&ctx, items);
    }

    fn topology_items(&mut self, ctx: &Ctx<'_>, items: &'a [TopologyItem]) {
        for item in items {
            match item {
                TopologyItem::Connection(c) => self.connect(ctx, c),
                TopologyItem::For(l) => self.connection_loop(ctx, l),
            }
        }
    }

    fn connection_loop(&mut self, ctx: &Ctx<'_>, l: &'a ConnectionLoop) {
        let Some(range) = self.for_range(ctx, &l.index, &l.from, &l.to, l.step.as_ref()) else {
            return;
        };
        let mut loops: Vec<(&str, f64)> = ctx.loops.to_vec();
        loops.push((l.index.name.as_str(), 0.0));
        let diagnostics_before = self.diags.len();
        for i in range {
            let last = loops.len() - 1;
            loops[last].1 = i as f64;
            let inner = Ctx {
                loops: &loops,
                ..*ctx
            };
            self.topology_items(&inner, &l.body);
            // One mistake in the body would repeat for every value of the index.
            if self.diags.len() > diagnostics_before {
                return;
            }
        }
    }

    /// One connection `from -> to` (each side one port or an array of ports) in `ctx`.
    fn connect(&mut self, ctx: &Ctx<'_>, c: &'a Connection) {
        let from = self.port_ends(ctx, &c.from);
        let to = self.port_ends(ctx, &c.to);
        let (Some(from), Some(to)) = (from, to) else {
            return;
        };
        if from.dims != to.dims {
            self.shape_mismatch(c, &from.dims, &to.dims);
            return;
        }
        let arrays = !from.dims.is_empty();
        for (a, b) in from.ends.iter().zip(&to.ends) {
            if !self.connect_ports(ctx.scope, c, a, b, arrays) {
                return;
            }
        }
    }

    /// Connects port `a` to port `b` (of connection `c`, in instance `id`); false after a
    /// diagnostic. `arrays`: the connection is over unit arrays (messages name the elements).
    fn connect_ports(
        &mut self,
        id: u32,
        c: &Connection,
        a: &PortEnd,
        b: &PortEnd,
        arrays: bool,
    ) -> bool {
        let shown = |end: &PortEnd, path: &Path| {
            if arrays {
                end.key.clone()
            } else {
                written(path)
            }
        };
        if a.direction != PortDirection::Outlet || b.direction != PortDirection::Inlet {
            let (bad, path) = if a.direction != PortDirection::Outlet {
                (a, &c.from)
            } else {
                (b, &c.to)
            };
            let (from, to) = (shown(a, &c.from), shown(b, &c.to));
            let hint =
                if a.direction == PortDirection::Inlet && b.direction == PortDirection::Outlet {
                    format!("write it the other way round: `{to} -> {from}`")
                } else {
                    let kind = if a.direction == PortDirection::Inlet {
                        "INLET"
                    } else {
                        "OUTLET"
                    };
                    format!(
                        "`{from}` and `{to}` are both {kind}s: connect an OUTLET (left of `->`) to \
                     an INLET (right)"
                    )
                };
            self.push(
                Diagnostic::error(
                    codes::CONNECTION_DIRECTION,
                    path.span,
                    format!("`{}` is connected against its direction", shown(bad, path)),
                )
                .with_label("a connection goes from an OUTLET to an INLET")
                .with_secondary(bad.declared, "port declared here")
                .with_hint(hint),
            );
            return false;
        }
        if a.port_type != b.port_type {
            self.push(
                Diagnostic::error(
                    codes::PORT_TYPE_MISMATCH,
                    c.span,
                    format!(
                        "port type mismatch: `{}` is {} but `{}` is {}",
                        shown(a, &c.from),
                        a.port_type,
                        shown(b, &c.to),
                        b.port_type
                    ),
                )
                .with_secondary(a.declared, format!("{} port", a.port_type))
                .with_secondary(b.declared, format!("{} port", b.port_type)),
            );
            return false;
        }
        for (end, path) in [(a, &c.from), (b, &c.to)] {
            if let Some(&first) = self.connected.get(&end.key) {
                self.push(
                    Diagnostic::error(
                        codes::PORT_CONNECTED_TWICE,
                        path.span,
                        format!("port `{}` is connected twice", shown(end, path)),
                    )
                    .with_label("one OUTLET connects to one INLET")
                    .with_secondary(first, "first connection")
                    .with_hint("use a Mixer or Splitter model to branch streams"),
                );
                return false;
            }
        }
        self.connected.insert(a.key.clone(), c.span);
        self.connected.insert(b.key.clone(), c.span);
        for (&x, &y) in a.vars.iter().zip(&b.vars) {
            let (to, from) = (self.arena.var(y), self.arena.var(x));
            let residual = self.arena.sub(to, from);
            self.eqs.push(FlatEq {
                residual,
                span: c.span,
                origin: EqOrigin::Connection,
                instance: id,
            });
        }
        true
    }

    /// `E108`: the two sides of a connection name different numbers (or shapes) of ports.
    fn shape_mismatch(&mut self, c: &Connection, from: &[usize], to: &[usize]) {
        let hint = if from.is_empty() || to.is_empty() {
            "a connection joins one OUTLET to one INLET: index one unit or port (e.g. `T(1).Out`, \
             `M.In(1)`), or use a Mixer or Splitter model to join or split streams"
                .to_owned()
        } else {
            "connect the matching parts in a FOR loop, e.g. `FOR i := 1 TO 3 DO A(i).Out -> \
             B(i + 1).In ; END`"
                .to_owned()
        };
        self.push(
            Diagnostic::error(
                codes::SHAPE_MISMATCH,
                c.span,
                format!(
                    "`{}` names {} but `{}` names {}",
                    written(&c.from),
                    ports(from),
                    written(&c.to),
                    ports(to)
                ),
            )
            .with_label("a connection over unit or port arrays joins the ports element by element")
            .with_secondary(c.from.span, ports(from))
            .with_secondary(c.to.span, ports(to))
            .with_hint(hint),
        );
    }

    /// The ports `path` names in `ctx`: a unit array without an index stands for all of its
    /// units, a port array without an index for all of its ports; the last segment must be a
    /// port.
    fn port_ends(&mut self, ctx: &Ctx<'_>, path: &Path) -> Option<PortEnds> {
        let n = path.segments.len();
        let mut frontier = vec![ctx.scope];
        let mut dims = Vec::new();
        for k in 0..n - 1 {
            let (next, fanned) = self.units_at(ctx, path, k, &frontier)?;
            dims.extend(fanned);
            frontier = next;
        }
        let mut ends = Vec::with_capacity(frontier.len());
        let mut port_dims: Option<Vec<usize>> = None;
        for instance in frontier {
            let (these_dims, these) = self.ports_at(ctx, path, instance)?;
            if let Some(first) = port_dims.as_ref().filter(|d| **d != these_dims) {
                let first = first.clone();
                self.ragged_ports(path, n - 1, &first, &these_dims);
                return None;
            }
            port_dims = Some(these_dims);
            ends.extend(these);
        }
        dims.extend(port_dims.unwrap_or_default());
        Some(PortEnds { dims, ends })
    }

    /// The port(s) the last segment of `path` names in `instance`: one port (no dimensions),
    /// an element of a port array, or all elements of one without an index.
    fn ports_at(
        &mut self,
        ctx: &Ctx<'_>,
        path: &Path,
        instance: u32,
    ) -> Option<(Vec<usize>, Vec<PortEnd>)> {
        let k = path.segments.len() - 1;
        let seg = &path.segments[k];
        let data = &self.instances[instance as usize];
        let member = data.members.get(&seg.name.name).map(|(m, _)| m.clone());
        let local_index = k == 0 && ctx.loops.iter().any(|(n, _)| *n == seg.name.name);
        let Some(Member::Port {
            direction,
            port_type,
            dims,
            elements,
            span,
        }) = member.filter(|_| !local_index)
        else {
            // Not a port: the path resolution names the problem (undefined, a loop index, a
            // variable, a unit, …).
            let target = if k == 0 {
                self.resolve(ctx, path)
            } else {
                self.resolve_from(ctx, path, k, instance)
            };
            if target.is_some() {
                self.not_a_port(path);
            }
            return None;
        };
        let base = self.instances[instance as usize].child_name(&seg.name.name);
        let end = |offset: usize| PortEnd {
            key: element_name(&base, &dims, offset),
            direction,
            port_type: port_type.clone(),
            vars: port_vars(&elements[offset]),
            declared: span,
        };
        Some(match self.port_element(ctx, seg, &dims, span, direction)? {
            Some(offset) => (Vec::new(), vec![end(offset)]),
            None => (dims.clone(), (0..elements.len()).map(end).collect()),
        })
    }

    /// The units that segment `k` of `path` names in each instance of `frontier` (all of an
    /// array's units when the segment has no index), and the array shape that fanned out.
    fn units_at(
        &mut self,
        ctx: &Ctx<'_>,
        path: &Path,
        k: usize,
        frontier: &[u32],
    ) -> Option<(Vec<u32>, Vec<usize>)> {
        let seg = &path.segments[k];
        let mut next = Vec::with_capacity(frontier.len());
        let mut fanned: Option<Vec<usize>> = None;
        for &instance in frontier {
            let member = self.instances[instance as usize]
                .members
                .get(&seg.name.name)
                .map(|(m, _)| m.clone());
            let Some(Member::Unit { dims, instances }) = member else {
                // Not a unit: the path resolution names the problem (undefined, a variable
                // with members, …); a port member is a value, not a port.
                if self.resolve_from(ctx, path, k, instance).is_some() {
                    self.not_a_port(path);
                }
                return None;
            };
            let chosen = match self.select(ctx, seg, &dims)? {
                Some(offset) => instances.get(offset).map(std::slice::from_ref),
                None if dims.is_empty() => instances.first().map(std::slice::from_ref),
                None => {
                    if fanned.as_ref().is_some_and(|f| *f != dims) {
                        self.ragged_ports(path, k, fanned.as_deref().unwrap_or(&[]), &dims);
                        return None;
                    }
                    fanned = Some(dims.clone());
                    (instances.len() == dims.iter().product::<usize>()).then_some(&instances[..])
                }
            };
            let Some(chosen) = chosen else {
                self.error(
                    codes::NOT_CONSTANT,
                    seg.span,
                    format!("unit `{}` is not instantiated yet here", seg.name.name),
                );
                return None;
            };
            next.extend_from_slice(chosen);
        }
        Some((next, fanned.unwrap_or_default()))
    }

    /// `E108`: a nested unit array (or the port array of segment `k`, the last) has different
    /// lengths in different units.
    fn ragged_ports(&mut self, path: &Path, k: usize, first: &[usize], other: &[usize]) {
        let name = &path.segments[k].name.name;
        let what = if k + 1 == path.segments.len() {
            "port"
        } else {
            "unit"
        };
        self.push(
            Diagnostic::error(
                codes::SHAPE_MISMATCH,
                path.segments[k].span,
                format!(
                    "{what} array `{name}` has shape {first:?} in one unit and {other:?} in another"
                ),
            )
            .with_label(format!(
                "a connection over nested arrays needs the same {what} array shape in every unit"
            ))
            .with_hint("connect unit by unit with an index, e.g. in a FOR loop"),
        );
    }

    /// `E105`: a connection end that names something other than a port.
    fn not_a_port(&mut self, path: &Path) {
        self.error(
            rcodes::WRONG_KIND,
            path.span,
            format!("`{}` is not a port", written(path)),
        );
    }

    /// `E127` for every element of an INLET port array that is neither connected nor has any
    /// member ASSIGNed (one diagnostic per array, naming the elements): an element left out of
    /// the wiring, typically by a FOR loop one short. An element with an ASSIGNed member is a
    /// feed (its other members may be set by the model's own equations, e.g. a pressure shared
    /// with another inlet), so it is left to the degree-of-freedom analysis. Run after the
    /// PROCESS sections, and only on a model without errors (a failed connection would leave
    /// its ports unconnected).
    pub(crate) fn check_inlet_arrays(&mut self) {
        if self.diags.iter().any(gmpc_lang::Diagnostic::is_error) {
            return;
        }
        let arrays = std::mem::take(&mut self.inlet_arrays);
        let assigned: std::collections::HashSet<VarId> =
            self.assigned.iter().map(|s| s.var).collect();
        for array in &arrays {
            let Some((Member::Port { elements, .. }, _)) = self.instances[array.instance as usize]
                .members
                .get(&array.member)
            else {
                continue;
            };
            let open: Vec<String> = elements
                .iter()
                .enumerate()
                .filter_map(|(k, members)| {
                    let key = element_name(&array.name, &array.dims, k);
                    let specified = port_vars(members).iter().any(|v| assigned.contains(v));
                    (!self.connected.contains_key(&key) && !specified).then_some(key)
                })
                .collect();
            if let Some(first) = open.first() {
                // As the TOPOLOGY of the enclosing model writes it (`M.In(3)`, not `F.M.In(3)`).
                let parent = self.flat_instances[array.instance as usize].parent;
                let prefix = parent.map_or(String::new(), |p| {
                    format!("{}.", self.instances[p as usize].name)
                });
                let local = first.strip_prefix(&prefix).unwrap_or(first).to_owned();
                let d = self.open_inlets(array, &open, &local);
                self.push(d);
            }
        }
        self.inlet_arrays = arrays;
    }

    fn open_inlets(&self, array: &InletArray, open: &[String], first: &str) -> Diagnostic {
        let listed = if open.len() > 4 {
            format!("{}, … ({} in all)", open[..3].join(", "), open.len())
        } else {
            open.join(", ")
        };
        let total: usize = array.dims.iter().product();
        Diagnostic::error(
            codes::OPEN_INLET_ELEMENT,
            array.span,
            format!(
                "{} of {total} {} of `{}` not connected: {listed}",
                open.len(),
                if total == 1 { "inlet" } else { "inlets" },
                array.name
            ),
        )
        .with_label("an inlet of this port array is neither connected nor ASSIGNed")
        .with_secondary(
            self.flat_instances[array.instance as usize].span,
            "in this unit",
        )
        .with_hint(format!(
            "connect it in the TOPOLOGY that uses the unit (e.g. `… .Out -> {first} ;`), ASSIGN \
             its members in the PROCESS (a feed), or give the array fewer elements"
        ))
    }
}

/// The member variables of one port, in declaration order (array members element by element).
fn port_vars(members: &PortMembers) -> Vec<VarId> {
    members
        .values()
        .flat_map(|s| {
            let n: usize = s.dims.iter().product();
            (0..n as u32).map(move |k| VarId(s.first.0 + k))
        })
        .collect()
}

/// `path` as written, indices included (`T(i + 1).In`).
fn written(path: &Path) -> String {
    super::over_units::path_text(path, usize::MAX, None)
}

/// `one port`, `3 ports`, `2 x 3 ports`.
fn ports(dims: &[usize]) -> String {
    if dims.is_empty() {
        return "one port".to_owned();
    }
    let parts: Vec<String> = dims.iter().map(ToString::to_string).collect();
    format!("{} ports", parts.join(" x "))
}
