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
use super::scope::{Member, Target};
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
            self.push(
                Diagnostic::error(
                    codes::CONNECTION_DIRECTION,
                    path.span,
                    format!("`{}` is connected against its direction", shown(bad, path)),
                )
                .with_label("a connection goes from an OUTLET to an INLET")
                .with_secondary(bad.declared, "port declared here"),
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
            "a connection joins one OUTLET to one INLET: index one unit (e.g. `T(1).Out`), or use \
             a Mixer or Splitter model to join or split streams"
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
            .with_label("a connection over unit arrays joins the ports element by element")
            .with_secondary(c.from.span, ports(from))
            .with_secondary(c.to.span, ports(to))
            .with_hint(hint),
        );
    }

    /// The ports `path` names in `ctx`: a unit array without an index stands for all of its
    /// units; the last segment must be a port.
    fn port_ends(&mut self, ctx: &Ctx<'_>, path: &Path) -> Option<PortEnds> {
        let n = path.segments.len();
        if n == 1 {
            // A loop index or a member of this instance, as in any other path.
            let target = self.resolve(ctx, path)?;
            let end = self.port_end(path, target)?;
            return Some(PortEnds {
                dims: Vec::new(),
                ends: vec![end],
            });
        }
        let mut frontier = vec![ctx.scope];
        let mut dims = Vec::new();
        for k in 0..n - 1 {
            let (next, fanned) = self.units_at(ctx, path, k, &frontier)?;
            dims.extend(fanned);
            frontier = next;
        }
        let mut ends = Vec::with_capacity(frontier.len());
        for instance in frontier {
            let target = self.resolve_from(ctx, path, n - 1, instance)?;
            ends.push(self.port_end(path, target)?);
        }
        Some(PortEnds { dims, ends })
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
                if let Some(target) = self.resolve_from(ctx, path, k, instance) {
                    self.port_end(path, target);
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

    /// `E108`: a nested unit array has different lengths in different units.
    fn ragged_ports(&mut self, path: &Path, k: usize, first: &[usize], other: &[usize]) {
        let name = &path.segments[k].name.name;
        self.push(
            Diagnostic::error(
                codes::SHAPE_MISMATCH,
                path.segments[k].span,
                format!(
                    "unit array `{name}` has shape {first:?} in one unit and {other:?} in another"
                ),
            )
            .with_label("a connection over nested unit arrays needs the same shape in every unit")
            .with_hint("connect unit by unit with an index, e.g. in a FOR loop"),
        );
    }

    /// The port a resolved path names, or `E105` when it names something else.
    fn port_end(&mut self, path: &Path, target: Target) -> Option<PortEnd> {
        if let Target::Port { instance, name } = target {
            let data = &self.instances[instance as usize];
            if let Some((
                Member::Port {
                    direction,
                    port_type,
                    members,
                    span,
                },
                _,
            )) = data.members.get(&name)
            {
                let vars = members
                    .values()
                    .flat_map(|s| {
                        let n: usize = s.dims.iter().product();
                        (0..n as u32).map(move |k| VarId(s.first.0 + k))
                    })
                    .collect();
                return Some(PortEnd {
                    key: data.child_name(&name),
                    direction: *direction,
                    port_type: port_type.clone(),
                    vars,
                    declared: *span,
                });
            }
        }
        self.error(
            rcodes::WRONG_KIND,
            path.span,
            format!("`{}` is not a port", written(path)),
        );
        None
    }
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
