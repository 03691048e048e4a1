//! Structural analysis of a [`DaeSystem`]: incidence over the unknowns `(x', z)`, maximum
//! matching, Dulmage–Mendelsohn parts, BLT order and the index check — with diagnostics that name
//! the exact equations and variables at their source spans.
//!
//! Why the two graphs: the index-1 test is on the unknowns `(x', z)` alone (x is known from
//! integration), while deciding between "structurally singular" and "high index" needs each state
//! merged with its derivative; [`crate::structure::DaeStructure`] carries both (columns `x'`, `z`,
//! then `x`, with the pairs `x → x'`).

use super::{DaeSystem, VarKind, codes, count};
use crate::expr::{Leaf, VarId};
use crate::structure::index::reduce_index;
use crate::structure::{
    DaeStructure, EqIdx, Incidence, IncidenceBuilder, IndexError, Matching, StructuralReport,
    VarIdx, analyze as structural_analyze, check_index_one,
};
use gmpc_lang::{Code, Diagnostic, Span};

/// Most secondary labels one structural diagnostic carries (the message counts the rest).
const MAX_LABELS: usize = 12;

/// An unknown of the residual: a state derivative or an algebraic variable.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Unknown {
    /// `x'` of state `x`.
    Derivative(VarId),
    /// Algebraic `z`.
    Algebraic(VarId),
}

impl Unknown {
    /// The variable.
    pub fn var(self) -> VarId {
        match self {
            Unknown::Derivative(v) | Unknown::Algebraic(v) => v,
        }
    }
}

/// The structure of an index-1 DAE (kept apart from the lean [`DaeSystem`]).
#[derive(Clone, Debug)]
pub struct Analysis {
    /// Columns of `incidence`: `x'` of each state (ascending), then each `z` (ascending).
    pub unknowns: Vec<Unknown>,
    /// Equations × unknowns.
    pub incidence: Incidence,
    /// Matching, Dulmage–Mendelsohn parts and the BLT order.
    pub report: StructuralReport,
}

impl Analysis {
    /// The unknown of a column.
    pub fn unknown(&self, column: VarIdx) -> Unknown {
        self.unknowns[column.index()]
    }
}

/// The column numbering, the structure (unknowns, then states, with `x → x'`) and the
/// incidence restricted to the unknowns.
fn build(dae: &DaeSystem) -> (Columns<'_>, DaeStructure, Incidence) {
    let columns = Columns::new(dae);
    let n_unknowns = columns.unknowns.len();
    let n_eqs = dae.equations.len();
    let mut full = IncidenceBuilder::with_capacity(n_unknowns + dae.states.len(), n_eqs, 4 * n_eqs);
    let mut restricted = IncidenceBuilder::with_capacity(n_unknowns, n_eqs, 4 * n_eqs);
    let mut row: Vec<VarIdx> = Vec::new();
    for eq in &dae.equations {
        row.clear();
        for leaf in dae.arena.leaves(&[eq.residual]) {
            if let Some(c) = columns.column(leaf) {
                row.push(c);
            }
        }
        full.add_equation(row.iter().copied());
        restricted.add_equation(row.iter().copied().filter(|c| c.index() < n_unknowns));
    }
    let full = full.build().expect("invariant: columns are in range");
    let restricted = restricted.build().expect("invariant: columns are in range");
    let pairs: Vec<(VarIdx, VarIdx)> = (0..dae.states.len())
        .map(|s| (VarIdx::from_usize(n_unknowns + s), VarIdx::from_usize(s)))
        .collect();
    let structure =
        DaeStructure::new(full, &pairs).expect("invariant: each state has one derivative column");
    (columns, structure, restricted)
}

/// Like [`analyze`], but a high-index system is reduced to index 1 (Pantelides' differentiations
/// and dummy derivatives applied to the expressions, see [`super::reduce`]). Returns the
/// (possibly reduced) DAE, its analysis, and an `E207` warning describing a reduction.
///
/// # Errors
/// As [`analyze`]; `E204` stays when the reduction is impossible (e.g. it would need the
/// derivative of an input).
pub fn analyze_or_reduce(
    dae: DaeSystem,
) -> Result<(DaeSystem, Analysis, Vec<Diagnostic>), Vec<Diagnostic>> {
    let errors = match analyze(&dae) {
        Ok(a) => {
            let notes = super::no_initial(&dae).into_iter().collect();
            return Ok((dae, a, notes));
        }
        Err(errors) => errors,
    };
    if errors.len() != 1 || errors[0].code != codes::HIGH_INDEX {
        return Err(errors);
    }
    let (columns, structure, _) = build(&dae);
    let Ok(plan) = reduce_index(&structure) else {
        return Err(errors);
    };
    let reduced = match super::reduce::apply(&dae, &columns, &plan) {
        Ok(r) => r,
        Err(super::reduce::ReduceError::InputDerivative(u)) => {
            let mut errors = errors;
            errors[0].hint = Some(format!(
                "it cannot be reduced automatically: the differentiated constraints need the \
                 derivative of the input `{}`",
                dae.var(u).name
            ));
            return Err(errors);
        }
        Err(super::reduce::ReduceError::MissingDerivative) => return Err(errors),
    };
    let Ok(analysis) = analyze(&reduced.dae) else {
        return Err(errors);
    };
    let index = plan.max_differentiations() + 1;
    let note = Diagnostic::warning(
        codes::INDEX_REDUCED,
        errors[0].primary.span,
        format!(
            "index-{index} DAE reduced to index 1: {} differentiated; dummy derivatives {}; \
             states {}",
            count(plan.new_equations.len(), "equation", "equations"),
            reduced.dummies.join(", "),
            reduced.states.join(", ")
        ),
    )
    .with_label("constraint differentiated");
    let mut notes: Vec<Diagnostic> = super::no_initial(&reduced.dae).into_iter().collect();
    notes.push(note);
    Ok((reduced.dae, analysis, notes))
}

/// Builds the incidence graphs and checks that `dae` is square, structurally nonsingular and of
/// index at most 1.
///
/// # Errors
/// `E201`/`E202` (over-/under-determined subsets), `E203` (structurally singular), `E204`
/// (high index, with the constraint equations and how often each must be differentiated).
pub fn analyze(dae: &DaeSystem) -> Result<Analysis, Vec<Diagnostic>> {
    let (columns, structure, restricted) = build(dae);
    match check_index_one(&structure) {
        Ok(()) => {
            let report = structural_analyze(&restricted);
            Ok(Analysis {
                unknowns: columns.unknowns,
                incidence: restricted,
                report,
            })
        }
        Err(IndexError::StructurallySingular {
            overdetermined,
            underdetermined,
        }) => Err(columns.singular(
            &overdetermined.equations,
            &overdetermined.variables,
            &underdetermined.equations,
            &underdetermined.variables,
        )),
        Err(IndexError::HighIndex {
            constraint_equations,
            variables,
        }) => Err(vec![columns.high_index(
            &structure,
            &constraint_equations,
            &variables,
        )]),
        Err(other) => Err(vec![Diagnostic::error(
            codes::HIGH_INDEX,
            dae.span,
            format!("index reduction failed: {other}"),
        )]),
    }
}

/// Column numbering: unknowns (`x'` then `z`), then states `x`.
pub(crate) struct Columns<'d> {
    dae: &'d DaeSystem,
    unknowns: Vec<Unknown>,
    der_col: Vec<u32>,
    var_col: Vec<u32>,
}

const NO_COLUMN: u32 = u32::MAX;

impl<'d> Columns<'d> {
    fn new(dae: &'d DaeSystem) -> Columns<'d> {
        let n = dae.vars.len();
        let mut der_col = vec![NO_COLUMN; n];
        let mut var_col = vec![NO_COLUMN; n];
        let mut unknowns = Vec::with_capacity(dae.n_unknowns());
        for &x in &dae.states {
            der_col[x.0 as usize] = unknowns.len() as u32;
            unknowns.push(Unknown::Derivative(x));
        }
        for &z in &dae.algebraics {
            var_col[z.0 as usize] = unknowns.len() as u32;
            unknowns.push(Unknown::Algebraic(z));
        }
        for (s, &x) in dae.states.iter().enumerate() {
            var_col[x.0 as usize] = (unknowns.len() + s) as u32;
        }
        Columns {
            dae,
            unknowns,
            der_col,
            var_col,
        }
    }

    /// Number of columns (unknowns and states).
    pub(crate) fn n_columns(&self) -> usize {
        self.unknowns.len() + self.dae.states.len()
    }

    fn column(&self, leaf: Leaf) -> Option<VarIdx> {
        let c = match leaf {
            Leaf::Var(v) => self.var_col[v.0 as usize],
            Leaf::Der(v) => self.der_col[v.0 as usize],
            Leaf::Param(_) | Leaf::Time => NO_COLUMN,
        };
        (c != NO_COLUMN).then(|| VarIdx::new(c))
    }

    /// The variable and whether the column is a derivative.
    pub(crate) fn var_of(&self, column: VarIdx) -> (VarId, bool) {
        match self.unknowns.get(column.index()) {
            Some(Unknown::Derivative(v)) => (*v, true),
            Some(Unknown::Algebraic(v)) => (*v, false),
            None => (self.dae.states[column.index() - self.unknowns.len()], false),
        }
    }

    fn column_name(&self, column: VarIdx) -> String {
        let (v, der) = self.var_of(column);
        let name = &self.dae.var(v).name;
        if der {
            format!("${name}")
        } else {
            name.clone()
        }
    }

    fn names(&self, columns: &[VarIdx]) -> String {
        let mut names: Vec<String> = columns.iter().map(|&c| self.column_name(c)).collect();
        if names.len() > MAX_LABELS {
            let rest = names.len() - MAX_LABELS;
            names.truncate(MAX_LABELS);
            names.push(format!("… ({rest} more)"));
        }
        names.join(", ")
    }

    fn eq_span(&self, e: EqIdx) -> Span {
        self.dae.equations[e.index()].span
    }

    fn with_equations(&self, mut d: Diagnostic, eqs: &[EqIdx], label: &str) -> Diagnostic {
        let mut seen: Vec<Span> = vec![d.primary.span];
        for &e in eqs {
            let span = self.eq_span(e);
            if seen.len() > MAX_LABELS {
                break;
            }
            if !seen.contains(&span) {
                seen.push(span);
                d = d.with_secondary(span, label);
            }
        }
        d
    }

    fn counts(&self) -> String {
        format!(
            "the PROCESS has {} for {} ({}, {} ASSIGNed)",
            equations(self.dae.equations.len()),
            unknowns(self.unknowns.len()),
            count(self.dae.vars.len(), "variable", "variables"),
            self.dae.inputs.len()
        )
    }

    fn singular(
        &self,
        over_eqs: &[EqIdx],
        over_vars: &[VarIdx],
        under_eqs: &[EqIdx],
        under_vars: &[VarIdx],
    ) -> Vec<Diagnostic> {
        let square = self.dae.equations.len() == self.unknowns.len();
        let mut out = Vec::new();
        if square {
            let primary = over_eqs.first().map_or(self.dae.span, |&e| self.eq_span(e));
            let d = Diagnostic::error(
                codes::STRUCTURALLY_SINGULAR,
                primary,
                format!(
                    "structurally singular: {} determine only {} ({}), while {} ({}) {} left free",
                    equations(over_eqs.len()),
                    unknowns(over_vars.len()),
                    self.names(over_vars),
                    unknowns(under_vars.len()),
                    self.names(under_vars),
                    if under_vars.len() == 1 { "is" } else { "are" }
                ),
            )
            .with_label("over-determined equations")
            .with_hint(self.counts());
            out.push(self.with_equations(d, over_eqs, "over-determined"));
            return out;
        }
        if !over_eqs.is_empty() {
            out.push(self.overdetermined(over_eqs, over_vars));
        }
        if !under_vars.is_empty() {
            out.push(self.underdetermined(under_eqs, under_vars));
        }
        out
    }

    fn overdetermined(&self, eqs: &[EqIdx], vars: &[VarIdx]) -> Diagnostic {
        let what = format!(
            "{} for {} ({})",
            equations(eqs.len()),
            unknowns(vars.len()),
            self.names(vars)
        );
        let culprits = self.over_assigning(eqs, vars);
        let Some(&first) = culprits.first() else {
            let d = Diagnostic::error(
                codes::OVERDETERMINED,
                self.eq_span(eqs[0]),
                format!("over-determined: {what}"),
            )
            .with_label("one of these equations is redundant or conflicting")
            .with_hint(format!(
                "{}; remove an equation or stop ASSIGNing one of these variables",
                self.counts()
            ));
            return self.with_equations(d, eqs, "over-determined");
        };
        let names: Vec<String> = culprits
            .iter()
            .map(|&k| format!("`{}`", self.dae.var(self.dae.inputs[k]).name))
            .collect();
        let (message, fix) = match names.as_slice() {
            [one] => (
                format!("over-determined: the ASSIGN of {one} leaves {what}"),
                format!("stop ASSIGNing {one} (these equations determine it)"),
            ),
            _ => (
                format!(
                    "over-determined: the ASSIGNs of {} leave {what}",
                    names.join(", ")
                ),
                format!(
                    "stop ASSIGNing {} of {} (these equations determine them)",
                    eqs.len() - vars.len(),
                    names.join(", ")
                ),
            ),
        };
        let mut d = Diagnostic::error(codes::OVERDETERMINED, self.dae.input_spans[first], message)
            .with_label("this ASSIGN fixes a variable the equations determine")
            .with_hint(format!("{}; {fix}, or remove an equation", self.counts()));
        for &k in &culprits[1..] {
            d = d.with_secondary(self.dae.input_spans[k], "or this ASSIGN");
        }
        self.with_equations(d, eqs, "over-determined")
    }

    /// The inputs (indices into `inputs`) whose ASSIGN over-determines the equations `eqs` of
    /// the unknowns `vars` (the over-determined part: every unknown matched, some equations
    /// not): those that, made an unknown again, would let one more of `eqs` be matched — the
    /// inputs of an equation reached from an unmatched one by an alternating path. An input the
    /// equations use but cannot determine (it appears only beside unknowns they already take)
    /// is not one.
    fn over_assigning(&self, eqs: &[EqIdx], vars: &[VarIdx]) -> Vec<usize> {
        let mut local = vec![NO_COLUMN; self.n_columns()];
        for (i, v) in vars.iter().enumerate() {
            local[v.index()] = i as u32;
        }
        let mut input_of = vec![NO_COLUMN; self.dae.vars.len()];
        for (k, u) in self.dae.inputs.iter().enumerate() {
            input_of[u.0 as usize] = k as u32;
        }
        let mut graph = IncidenceBuilder::new(vars.len());
        let mut used: Vec<Vec<usize>> = Vec::with_capacity(eqs.len());
        for &e in eqs {
            let leaves = self
                .dae
                .arena
                .leaves(&[self.dae.equations[e.index()].residual]);
            let cols = leaves
                .iter()
                .filter_map(|&l| self.column(l))
                .map(|c| local[c.index()]);
            graph.add_equation(cols.filter(|&c| c != NO_COLUMN).map(VarIdx::new));
            used.push(
                leaves
                    .iter()
                    .filter_map(|&l| match l {
                        Leaf::Var(v) if input_of[v.0 as usize] != NO_COLUMN => {
                            Some(input_of[v.0 as usize] as usize)
                        }
                        _ => None,
                    })
                    .collect(),
            );
        }
        let graph = graph.build().expect("invariant: columns are in range");
        let matching = Matching::maximum(&graph);
        let mut reached = vec![false; eqs.len()];
        let mut queue = matching.unmatched_equations();
        for e in &queue {
            reached[e.index()] = true;
        }
        while let Some(e) = queue.pop() {
            for &c in graph.vars_of(e) {
                if let Some(next) = matching.eq_of(c)
                    && !std::mem::replace(&mut reached[next.index()], true)
                {
                    queue.push(next);
                }
            }
        }
        let mut culprits: Vec<usize> = (0..eqs.len())
            .filter(|&e| reached[e])
            .flat_map(|e| used[e].iter().copied())
            .collect();
        culprits.sort_unstable();
        culprits.dedup();
        culprits
    }

    fn underdetermined(&self, eqs: &[EqIdx], vars: &[VarIdx]) -> Diagnostic {
        let (first, _) = self.var_of(vars[0]);
        let d = Diagnostic::error(
            codes::UNDERDETERMINED,
            self.dae.var(first).span,
            format!(
                "under-determined: {} ({}) but only {} for {}",
                unknowns(vars.len()),
                self.names(vars),
                equations(eqs.len()),
                if vars.len() == 1 { "it" } else { "them" }
            ),
        )
        .with_label("no equation is left to determine this variable")
        .with_hint(format!(
            "{}; ASSIGN {} of these variables or add equations",
            self.counts(),
            vars.len() - eqs.len()
        ));
        self.with_equations(d, eqs, "involved equation")
    }

    fn high_index(
        &self,
        structure: &DaeStructure,
        constraints: &[EqIdx],
        variables: &[VarIdx],
    ) -> Diagnostic {
        let code: Code = codes::HIGH_INDEX;
        match reduce_index(structure) {
            Ok(plan) => {
                let index = plan.max_differentiations() + 1;
                let mut eqs = plan.constraint_equations();
                eqs.sort_by_key(|e| std::cmp::Reverse(plan.differentiations[e.index()]));
                let Some(&worst) = eqs.first() else {
                    return Diagnostic::error(code, self.dae.span, "index above 1");
                };
                let constrained = structure.incidence().vars_of(worst).to_vec();
                let mut d = Diagnostic::error(
                    code,
                    self.eq_span(worst),
                    format!(
                        "the DAE has index {index}: this constraint on {} must be differentiated \
                         {}{}",
                        self.names(&constrained),
                        times(plan.differentiations[worst.index()]),
                        if variables.is_empty() {
                            String::new()
                        } else {
                            format!(" to determine {}", self.names(variables))
                        }
                    ),
                )
                .with_label("constraint raising the index")
                .with_hint(
                    "write the constraint at the differentiated level (e.g. velocities), or make \
                     one of its variables a state",
                );
                for &e in &eqs[1..] {
                    if d.secondary.len() >= MAX_LABELS {
                        break;
                    }
                    d = d.with_secondary(
                        self.eq_span(e),
                        format!("differentiated {}", times(plan.differentiations[e.index()])),
                    );
                }
                d
            }
            Err(e) => {
                let primary = constraints
                    .first()
                    .map_or(self.dae.span, |&c| self.eq_span(c));
                let d = Diagnostic::error(
                    code,
                    primary,
                    format!(
                        "index above 1 ({e}): these equations over-determine {}",
                        self.names(variables)
                    ),
                );
                self.with_equations(d, constraints, "constraint")
            }
        }
    }
}

/// `1 equation`, `2 equations`.
fn equations(n: usize) -> String {
    count(n, "equation", "equations")
}

/// `1 unknown`, `2 unknowns`.
fn unknowns(n: usize) -> String {
    count(n, "unknown", "unknowns")
}

/// `once`, `twice`, `3 times`.
fn times(n: impl Into<u64>) -> String {
    match n.into() {
        1 => "once".into(),
        2 => "twice".into(),
        n => format!("{n} times"),
    }
}

impl DaeSystem {
    /// The kind of variable `v`.
    pub fn kind(&self, v: VarId) -> VarKind {
        self.kinds[v.0 as usize]
    }
}
