//! Applying an index-reduction plan to the expressions: Pantelides' differentiated equations and
//! Mattsson–Söderlind dummy derivatives turn a high-index DAE into an index-1 [`DaeSystem`].
//!
//! Why here: [`crate::structure::index::reduce_index`] decides on the integer graph *which*
//! equations to differentiate and *which* derivative columns become algebraic ("dummy"); this
//! module rebuilds the residuals accordingly. Every column of the augmented graph gets one
//! representation in the arena:
//! - a column with a non-dummy derivative is a **state**: its own variable (new ones are named
//!   `der(v)`), its derivative column is `$state`;
//! - a non-dummy derivative that is itself a state (a second-order state) gets its own variable
//!   and a linking equation `$parent − var = 0`;
//! - every other column is **algebraic**: the flat variable, or a new `der(…)` variable for a
//!   dummy derivative.
//!
//! The original residuals are rewritten in these representations, each differentiated equation is
//! the time derivative (chain rule in the arena) of the equation it comes from, and the result is
//! re-analysed: it must pass the index-1 check. A constraint that needs the derivative of an
//! input (an ASSIGNed variable) cannot be reduced and stays an `E204` error.

use super::analysis::Columns;
use super::{DaeSystem, VarKind};
use crate::expr::{ExprArena, ExprId, Leaf, Node, VarId};
use crate::flat::{EqOrigin, FlatEq, FlatVar};
use crate::structure::VarIdx;
use crate::structure::index::IndexReduction;
use std::collections::HashMap;

/// Why a plan could not be applied.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum ReduceError {
    /// A differentiated equation contains an input, whose derivative is not available.
    InputDerivative(VarId),
    /// A derivative column the plan did not provide (a structure-module invariant).
    MissingDerivative,
}

/// The reduced system and what was done.
pub(crate) struct Reduced {
    pub dae: DaeSystem,
    pub dummies: Vec<String>,
    pub states: Vec<String>,
}

/// The dummy-derivative choice on the augmented columns.
struct Choice<'p> {
    aug: &'p crate::structure::DaeStructure,
    is_dummy: Vec<bool>,
}

impl Choice<'_> {
    /// A column with a non-dummy derivative: a state of the reduced system.
    fn is_state(&self, c: usize) -> bool {
        self.aug
            .derivative(VarIdx::from_usize(c))
            .is_some_and(|d| !self.is_dummy[d.index()])
    }

    /// The parent of a non-dummy derivative column.
    fn kept_parent(&self, c: usize) -> Option<usize> {
        self.aug
            .antiderivative(VarIdx::from_usize(c))
            .filter(|_| !self.is_dummy[c])
            .map(VarIdx::index)
    }

    fn parent(&self, c: usize) -> usize {
        self.aug
            .antiderivative(VarIdx::from_usize(c))
            .expect("invariant: a column without a flat variable is a derivative")
            .index()
    }
}

/// Names and flat variables of the augmented columns.
struct Namer {
    names: Vec<Option<String>>,
    base: Vec<Option<VarId>>,
}

impl Namer {
    fn new(dae: &DaeSystem, columns: &Columns<'_>, n_cols: usize) -> Namer {
        let mut names = vec![None; n_cols];
        let mut base = vec![None; n_cols];
        for c in 0..columns.n_columns() {
            let (v, is_der) = columns.var_of(VarIdx::from_usize(c));
            if !is_der {
                base[c] = Some(v);
                names[c] = Some(dae.var(v).name.clone());
            }
        }
        Namer { names, base }
    }

    /// `der(…)` around the name of the column's root variable, once per level.
    fn name(&mut self, choice: &Choice<'_>, c: usize) -> String {
        if let Some(n) = &self.names[c] {
            return n.clone();
        }
        let name = format!("der({})", self.name(choice, choice.parent(c)));
        self.names[c] = Some(name.clone());
        name
    }

    /// The flat variable a derivative column descends from.
    fn root(&self, choice: &Choice<'_>, c: usize) -> VarId {
        let mut k = c;
        while self.base[k].is_none() {
            k = choice.parent(k);
        }
        self.base[k].expect("checked above")
    }
}

/// A new variable for a derivative column, with the unit of its root per second.
fn new_var(vars: &mut Vec<FlatVar>, name: String, root: VarId) -> VarId {
    let r = &vars[root.0 as usize];
    let unit = Some(match &r.unit {
        Some(u) => format!("({u})/s"),
        None => "1/s".to_string(),
    });
    let var = FlatVar {
        name,
        type_name: "derivative".to_string(),
        default: 0.0,
        lower: f64::NEG_INFINITY,
        upper: f64::INFINITY,
        unit,
        span: r.span,
        instance: r.instance,
    };
    vars.push(var);
    VarId((vars.len() - 1) as u32)
}

/// The arena expression of each column, the linking residuals of second-order states, and the
/// names of the dummy derivatives.
struct Representation {
    rep: Vec<ExprId>,
    links: Vec<(usize, ExprId)>,
    dummies: Vec<String>,
}

fn represent(
    choice: &Choice<'_>,
    namer: &mut Namer,
    vars: &mut Vec<FlatVar>,
    arena: &mut ExprArena,
) -> Representation {
    let n_cols = choice.is_dummy.len();
    let mut state_var: Vec<Option<VarId>> = vec![None; n_cols];
    for (c, slot) in state_var.iter_mut().enumerate() {
        if choice.is_state(c) {
            *slot = Some(match namer.base[c] {
                Some(v) => v,
                None => {
                    let name = namer.name(choice, c);
                    new_var(vars, name, namer.root(choice, c))
                }
            });
        }
    }
    let mut out = Representation {
        rep: Vec::with_capacity(n_cols),
        links: Vec::new(),
        dummies: Vec::new(),
    };
    for c in 0..n_cols {
        let parent_state = |a: usize| state_var[a].expect("invariant: a kept parent is a state");
        let r = match (choice.kept_parent(c), state_var[c]) {
            (Some(a), None) => arena.der(parent_state(a)),
            (Some(a), Some(own)) => {
                let d = arena.der(parent_state(a));
                let v = arena.var(own);
                out.links.push((c, arena.sub(d, v)));
                v
            }
            (None, Some(own)) => arena.var(own),
            (None, None) => match namer.base[c] {
                Some(v) => arena.var(v),
                None => {
                    let name = namer.name(choice, c);
                    if choice.is_dummy[c] {
                        out.dummies.push(name.clone());
                    }
                    let v = new_var(vars, name, namer.root(choice, c));
                    arena.var(v)
                }
            },
        };
        out.rep.push(r);
    }
    out
}

/// Applies `plan` (computed on the graph of `columns`) to `dae`.
pub(crate) fn apply(
    dae: &DaeSystem,
    columns: &Columns<'_>,
    plan: &IndexReduction,
) -> Result<Reduced, ReduceError> {
    let aug = &plan.augmented;
    let n_cols = aug.incidence().n_variables();
    let mut is_dummy = vec![false; n_cols];
    for v in plan.dummy_levels.iter().flatten() {
        is_dummy[v.index()] = true;
    }
    let choice = Choice { aug, is_dummy };
    let mut namer = Namer::new(dae, columns, n_cols);
    let mut vars = dae.vars.clone();
    let mut arena = dae.arena.clone();
    let reps = represent(&choice, &mut namer, &mut vars, &mut arena);
    let leaf_col: HashMap<Leaf, usize> = (0..columns.n_columns())
        .map(|c| {
            let (v, is_der) = columns.var_of(VarIdx::from_usize(c));
            (if is_der { Leaf::Der(v) } else { Leaf::Var(v) }, c)
        })
        .collect();
    let mut equations = dae.equations.clone();
    for eq in &mut equations {
        eq.residual = substitute(&mut arena, eq.residual, &|leaf| {
            leaf_col.get(&leaf).map(|&c| reps.rep[c])
        });
    }
    differentiate_equations(&mut arena, &choice, &reps, plan, &mut equations)?;
    for &(c, residual) in &reps.links {
        let root = namer.root(&choice, choice.kept_parent(c).expect("a link has a parent"));
        let var = &vars[root.0 as usize];
        equations.push(FlatEq {
            residual,
            span: var.span,
            origin: EqOrigin::Equation,
            instance: var.instance,
        });
    }
    let reduced = rebuild(dae, arena, vars, equations);
    let states = reduced
        .states
        .iter()
        .map(|&v| reduced.var(v).name.clone())
        .collect();
    Ok(Reduced {
        dae: reduced,
        dummies: reps.dummies,
        states,
    })
}

/// Appends the time derivative of each equation the plan differentiates (in plan order, so an
/// equation's source is always present), spans those of the source equation.
fn differentiate_equations(
    arena: &mut ExprArena,
    choice: &Choice<'_>,
    reps: &Representation,
    plan: &IndexReduction,
    equations: &mut Vec<FlatEq>,
) -> Result<(), ReduceError> {
    let rep_col: HashMap<ExprId, usize> =
        reps.rep.iter().enumerate().map(|(c, &e)| (e, c)).collect();
    for &source in &plan.new_equations {
        let from = equations[source.index()].clone();
        let d = arena.differentiate(
            from.residual,
            &mut |arena: &mut ExprArena, leaf| match leaf {
                Leaf::Param(_) => Ok(None),
                Leaf::Time => Ok(Some(arena.constant(1.0))),
                other => {
                    let node = arena.leaf(other);
                    let Some(&c) = rep_col.get(&node) else {
                        return Err(match other {
                            Leaf::Var(v) => ReduceError::InputDerivative(v),
                            _ => ReduceError::MissingDerivative,
                        });
                    };
                    let dc = choice
                        .aug
                        .derivative(VarIdx::from_usize(c))
                        .ok_or(ReduceError::MissingDerivative)?;
                    Ok(Some(reps.rep[dc.index()]))
                }
            },
        )?;
        equations.push(FlatEq {
            residual: d,
            ..from
        });
    }
    Ok(())
}

/// Reclassifies after the rewrite: a variable under `$` is a state, inputs stay inputs.
fn rebuild(dae: &DaeSystem, arena: ExprArena, vars: Vec<FlatVar>, eqs: Vec<FlatEq>) -> DaeSystem {
    let n = vars.len();
    let mut kinds = vec![VarKind::Algebraic; n];
    for &u in &dae.inputs {
        kinds[u.0 as usize] = VarKind::Input;
    }
    let roots: Vec<ExprId> = eqs.iter().map(|e| e.residual).collect();
    for leaf in arena.leaves(&roots) {
        if let Leaf::Der(v) = leaf {
            kinds[v.0 as usize] = VarKind::State;
        }
    }
    let ids = |k: VarKind| -> Vec<VarId> {
        (0..n)
            .filter(|&v| kinds[v] == k)
            .map(|v| VarId(v as u32))
            .collect()
    };
    DaeSystem {
        name: dae.name.clone(),
        span: dae.span,
        arena,
        states: ids(VarKind::State),
        algebraics: ids(VarKind::Algebraic),
        inputs: dae.inputs.clone(),
        input_values: dae.input_values.clone(),
        input_spans: dae.input_spans.clone(),
        vars,
        kinds,
        params: dae.params.clone(),
        equations: eqs,
        initial: dae.initial.clone(),
        instances: dae.instances.clone(),
        selectors: dae.selectors.clone(),
        transitions: dae.transitions.clone(),
    }
}

/// Rebuilds `e` with leaves replaced by `map` (unmapped leaves are kept), folding constants.
pub(super) fn substitute(
    arena: &mut ExprArena,
    e: ExprId,
    map: &dyn Fn(Leaf) -> Option<ExprId>,
) -> ExprId {
    let mut order = Vec::new();
    arena.for_each_reachable([e.0], |id, node| order.push((id, node)));
    let mut new: HashMap<u32, u32> = HashMap::with_capacity(order.len());
    for (id, node) in order {
        let m = |x: u32| new[&x];
        let r: u32 = match node {
            Node::Const(_) => id,
            Node::Leaf(l) => map(l).map_or(id, |x| x.0),
            Node::Unary(op, a) => arena.unary(op, ExprId(m(a.0))).0,
            Node::Binary(op, a, b) => arena.binary(op, ExprId(m(a.0)), ExprId(m(b.0))).0,
            Node::PowI(a, n) => arena.powi(ExprId(m(a.0)), n).0,
            Node::Select(c, a, b) => {
                let c = crate::expr::CondId(m(c.0));
                arena.select(c, ExprId(m(a.0)), ExprId(m(b.0))).0
            }
            Node::Bool(_) => id,
            Node::Compare(op, a, b) => arena.compare(op, ExprId(m(a.0)), ExprId(m(b.0))).0,
            Node::And(c, d) => {
                let (c, d) = (crate::expr::CondId(m(c.0)), crate::expr::CondId(m(d.0)));
                arena.and(c, d).0
            }
            Node::Or(c, d) => {
                let (c, d) = (crate::expr::CondId(m(c.0)), crate::expr::CondId(m(d.0)));
                arena.or(c, d).0
            }
            Node::Not(c) => arena.not(crate::expr::CondId(m(c.0))).0,
        };
        new.insert(id, r);
    }
    ExprId(new[&e.0])
}
