//! Differentiation index: the index-1 check, Pantelides' algorithm and dummy derivatives.
//!
//! Why structural: the expression side differentiates equations symbolically; this module only decides
//! *which* equations to differentiate *how often* and *which* derivatives become algebraic "dummy"
//! variables, on the integer graph. Variables and their derivatives are separate columns, linked by
//! the derivative relation (`x → x'`, ModelingToolkit's `var_to_diff`). A variable that has a
//! derivative in the system is a state (known when solving for the derivatives); a variable
//! without one is an unknown: a highest derivative or an algebraic variable.
//!
//! - **Index-1 check**: the system must be structurally nonsingular in the unknowns
//!   ([`check_index_one`]). The over-determined Dulmage–Mendelsohn part of the failure names the
//!   constraint equations that raise the index.
//! - **Pantelides (1988)**: for each equation, search an augmenting path over the unknowns; when none
//!   exists, the visited equations and variables form a structurally singular subset, so all of
//!   them are differentiated (new equation and variable columns) and the search resumes from the
//!   derivative of the equation. It terminates exactly when the system with every variable merged
//!   with its derivatives is structurally nonsingular; that is checked first.
//! - **Dummy derivatives (Mattsson & Söderlind 1993)**: level by level from the most differentiated
//!   equations down, choose as many derivative columns as there are differentiated equations such
//!   that the submatrix is structurally nonsingular (a maximum matching), and make them algebraic.
//!   The result is verified: all equations (original and differentiated) must be structurally
//!   nonsingular in the new unknowns.
//!
//! All searches are iterative and visit candidates in ascending index order (deterministic).

use super::dm::{DmDecomposition, DmPart, Part};
use super::idx::{EqIdx, NONE, VarIdx};
use super::incidence::Incidence;
use super::matching::Matching;

/// Why a derivative relation is not acceptable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DaeStructureError {
    /// A variable in the derivative relation is not a column of the incidence graph.
    #[error("variable {var} in the derivative relation is out of range")]
    VariableOutOfRange {
        /// The variable.
        var: VarIdx,
    },
    /// A variable was given two derivative variables, or a derivative two antiderivatives.
    #[error("variable {var} appears twice on the same side of the derivative relation")]
    Duplicate {
        /// The variable.
        var: VarIdx,
    },
    /// Following derivatives returns to the start (e.g. `x' = x`).
    #[error("the derivative relation has a cycle through variable {var}")]
    Cycle {
        /// A variable on the cycle.
        var: VarIdx,
    },
}

/// Incidence graph plus the derivative relation between its variable columns.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DaeStructure {
    incidence: Incidence,
    var_to_diff: Vec<u32>,
    diff_to_var: Vec<u32>,
}

impl DaeStructure {
    /// Combines `incidence` with `derivatives`, pairs `(x, x')` meaning column `x'` is `dx/dt`.
    ///
    /// # Errors
    /// Out-of-range variables, duplicates, or cycles in the derivative relation.
    pub fn new(
        incidence: Incidence,
        derivatives: &[(VarIdx, VarIdx)],
    ) -> Result<Self, DaeStructureError> {
        let n = incidence.n_variables();
        let mut var_to_diff = vec![NONE; n];
        let mut diff_to_var = vec![NONE; n];
        for &(var, der) in derivatives {
            for v in [var, der] {
                if v.index() >= n {
                    return Err(DaeStructureError::VariableOutOfRange { var: v });
                }
            }
            if var_to_diff[var.index()] != NONE {
                return Err(DaeStructureError::Duplicate { var });
            }
            if diff_to_var[der.index()] != NONE {
                return Err(DaeStructureError::Duplicate { var: der });
            }
            var_to_diff[var.index()] = der.raw();
            diff_to_var[der.index()] = var.raw();
        }
        // Every chain walked from its root must end; vertices never reached from a root are on cycles.
        let mut reached = vec![false; n];
        for root in (0..n).filter(|&v| diff_to_var[v] == NONE) {
            let mut v = root as u32;
            while v != NONE {
                reached[v as usize] = true;
                v = var_to_diff[v as usize];
            }
        }
        if let Some(v) = (0..n).find(|&v| !reached[v]) {
            return Err(DaeStructureError::Cycle {
                var: VarIdx::from_usize(v),
            });
        }
        Ok(Self {
            incidence,
            var_to_diff,
            diff_to_var,
        })
    }

    /// The incidence graph.
    #[must_use]
    pub fn incidence(&self) -> &Incidence {
        &self.incidence
    }

    /// The column holding `dx/dt`, if the system has one.
    #[must_use]
    pub fn derivative(&self, var: VarIdx) -> Option<VarIdx> {
        some(self.var_to_diff[var.index()]).map(VarIdx::new)
    }

    /// The variable whose derivative `var` is, if any.
    #[must_use]
    pub fn antiderivative(&self, var: VarIdx) -> Option<VarIdx> {
        some(self.diff_to_var[var.index()]).map(VarIdx::new)
    }

    /// Whether `var` is an unknown of the index-1 system: it has no derivative column.
    #[must_use]
    pub fn is_unknown(&self, var: VarIdx) -> bool {
        self.var_to_diff[var.index()] == NONE
    }

    /// The unknowns (highest derivatives and algebraic variables), ascending.
    #[must_use]
    pub fn unknowns(&self) -> Vec<VarIdx> {
        self.incidence
            .variables()
            .filter(|&v| self.is_unknown(v))
            .collect()
    }

    /// The system in its unknowns: all equations over [`DaeStructure::unknowns`] only (column `k`
    /// is `unknowns()[k]`). Run [`super::analyze`] on it for the matching, DM parts and BLT order
    /// of the `(x', z)` system; map its variables back through the returned list.
    #[must_use]
    pub fn unknown_incidence(&self) -> (Incidence, Vec<VarIdx>) {
        restrict_columns(&self.incidence, &self.unknowns(), |_| true)
    }

    fn family_root(&self, var: VarIdx) -> usize {
        let mut v = var.raw();
        while self.diff_to_var[v as usize] != NONE {
            v = self.diff_to_var[v as usize];
        }
        v as usize
    }

    fn highest_derivative(&self, var: usize) -> VarIdx {
        let mut v = var as u32;
        while self.var_to_diff[v as usize] != NONE {
            v = self.var_to_diff[v as usize];
        }
        VarIdx::new(v)
    }
}

fn some(raw: u32) -> Option<u32> {
    (raw != NONE).then_some(raw)
}

/// Why a system could not be brought to index 1 (all indices refer to the input system unless said).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum IndexError {
    /// Even with every variable merged with its derivatives the system is singular, so no
    /// differentiation can help: the DM parts name the equations and unknowns responsible.
    #[error(
        "structurally singular: {} over-determined and {} under-determined equations",
        overdetermined.equations.len(),
        underdetermined.equations.len()
    )]
    StructurallySingular {
        /// Over-determined equations and unknowns.
        overdetermined: Part,
        /// Under-determined equations and unknowns.
        underdetermined: Part,
    },
    /// The index is above 1: these constraint equations (the over-determined part in the unknowns)
    /// must be differentiated. Returned by [`check_index_one`].
    #[error("index above 1: constraint equations {constraint_equations:?} must be differentiated")]
    HighIndex {
        /// Equations over-determined in the unknowns.
        constraint_equations: Vec<EqIdx>,
        /// Unknowns of the over-determined part.
        variables: Vec<VarIdx>,
    },
    /// At a level of the dummy-derivative selection the differentiated equations (indices of the
    /// augmented system) have no structurally nonsingular choice of derivative columns.
    #[error(
        "no valid dummy derivatives at level {level} for the derivatives of equations {equations:?}"
    )]
    DummySelection {
        /// Level, 1 being the most differentiated; 0 when the final check of the reduced system
        /// failed.
        level: u32,
        /// The input equations whose derivatives are left without a valid dummy derivative,
        /// ascending and without repetition.
        equations: Vec<EqIdx>,
    },
    /// Safety net: an equation was differentiated more often than there are unknowns.
    #[error("equation {equation} needs more than {limit} differentiations")]
    DifferentiationLimit {
        /// The original equation.
        equation: EqIdx,
        /// The limit.
        limit: u32,
    },
}

/// Checks that `dae` is structurally nonsingular in its unknowns (index at most 1).
///
/// # Errors
/// [`IndexError::HighIndex`] with the constraint equations when differentiation would help,
/// [`IndexError::StructurallySingular`] when it cannot.
pub fn check_index_one(dae: &DaeStructure) -> Result<(), IndexError> {
    let (graph, columns) = dae.unknown_incidence();
    let matching = Matching::maximum(&graph);
    if matching.is_perfect() {
        return Ok(());
    }
    check_family_nonsingular(dae)?;
    let over = DmDecomposition::new(&graph, &matching).part(DmPart::Over);
    Err(IndexError::HighIndex {
        constraint_equations: over.equations,
        variables: over.variables.iter().map(|c| columns[c.index()]).collect(),
    })
}

/// Sub-graph of the equations selected by `rows` over `columns` (renumbered 0..k); returns the
/// graph and the original variable of each new column.
fn restrict_columns(
    graph: &Incidence,
    columns: &[VarIdx],
    rows: impl Fn(EqIdx) -> bool,
) -> (Incidence, Vec<VarIdx>) {
    let sub = graph
        .subgraph(rows, columns)
        .expect("invariant: selected columns are distinct and in range");
    (sub, columns.to_vec())
}

/// Pantelides terminates iff the graph equations × variable families is perfectly matchable.
fn check_family_nonsingular(dae: &DaeStructure) -> Result<(), IndexError> {
    let n_vars = dae.incidence().n_variables();
    let roots: Vec<usize> = (0..n_vars)
        .filter(|&v| dae.diff_to_var[v] == NONE)
        .collect();
    let mut family = vec![NONE; n_vars];
    for (k, &r) in roots.iter().enumerate() {
        family[r] = k as u32;
    }
    let families = Incidence::from_equations(
        roots.len(),
        dae.incidence().equations().map(|eq| {
            dae.incidence()
                .vars_of(eq)
                .iter()
                .map(|&v| VarIdx::new(family[dae.family_root(v)]))
                .collect::<Vec<_>>()
        }),
    )
    .expect("invariant: family indices are in range");
    let matching = Matching::maximum(&families);
    if matching.is_perfect() {
        return Ok(());
    }
    let dm = DmDecomposition::new(&families, &matching);
    let to_unknowns = |part: Part| Part {
        equations: part.equations,
        variables: part
            .variables
            .iter()
            .map(|f| dae.highest_derivative(roots[f.index()]))
            .collect(),
    };
    Err(IndexError::StructurallySingular {
        overdetermined: to_unknowns(dm.part(DmPart::Over)),
        underdetermined: to_unknowns(dm.part(DmPart::Under)),
    })
}

/// The structural index-reduction plan: what to differentiate and which derivatives are dummies.
///
/// The augmented system keeps the input's equations and variables at their indices and appends the
/// new ones: equation `n_equations + k` is `d/dt` of `new_equations[k]`, variable `n_variables + k`
/// is `d/dt` of `new_variables[k]` (both may refer to earlier new entries, never to later ones, so
/// applying the plan in order always differentiates an equation that already exists).
///
/// To apply it, the expression side differentiates each listed equation symbolically, naming
/// `d/dt` of a variable by its derivative column (new columns for `new_variables`); the dummy
/// derivatives become algebraic unknowns, and the variables whose derivative is a dummy stop being
/// states. Variables that are not columns (parameters, inputs) need their own time derivatives if
/// they occur in a differentiated equation.
#[derive(Debug, Clone)]
pub struct IndexReduction {
    /// How often each input equation is differentiated (indexed by input `EqIdx`).
    pub differentiations: Vec<u32>,
    /// For each appended equation, the equation it is the derivative of.
    pub new_equations: Vec<EqIdx>,
    /// For each appended variable, the variable it is the derivative of.
    pub new_variables: Vec<VarIdx>,
    /// Dummy derivatives per level, level 1 (most differentiated) first; each level ascending.
    pub dummy_levels: Vec<Vec<VarIdx>>,
    /// The differentiated equations of each level (augmented indices, ascending), parallel to
    /// `dummy_levels`: level `i` chose one dummy per equation here. A runtime that re-selects
    /// dummies numerically (pivoting) picks among the derivative columns of these equations.
    pub dummy_level_equations: Vec<Vec<EqIdx>>,
    /// The augmented structure (all equations and variables, with the extended derivative relation).
    pub augmented: DaeStructure,
    /// Unknowns of the reduced index-1 system (augmented indices), ascending: variables without a
    /// derivative, and variables whose derivative is a dummy.
    pub unknowns: Vec<VarIdx>,
    /// A perfect matching of all augmented equations to `unknowns`, in equation order.
    pub assignment: Vec<(EqIdx, VarIdx)>,
}

impl IndexReduction {
    /// The largest number of differentiations of any equation; the structural index is this plus
    /// one when positive, and at most one when zero.
    #[must_use]
    pub fn max_differentiations(&self) -> u32 {
        self.differentiations.iter().copied().max().unwrap_or(0)
    }

    /// Input equations that are differentiated at least once (the constraints raising the index).
    #[must_use]
    pub fn constraint_equations(&self) -> Vec<EqIdx> {
        (0..self.differentiations.len())
            .filter(|&e| self.differentiations[e] > 0)
            .map(EqIdx::from_usize)
            .collect()
    }

    /// All dummy derivatives, ascending.
    #[must_use]
    pub fn dummy_derivatives(&self) -> Vec<VarIdx> {
        let mut all: Vec<VarIdx> = self.dummy_levels.iter().flatten().copied().collect();
        all.sort_unstable();
        all
    }

    /// States of the reduced system: variables with a derivative that is not a dummy, ascending.
    #[must_use]
    pub fn states(&self) -> Vec<VarIdx> {
        let dummies = self.dummy_derivatives();
        self.augmented
            .incidence()
            .variables()
            .filter(|&v| {
                self.augmented
                    .derivative(v)
                    .is_some_and(|d| dummies.binary_search(&d).is_err())
            })
            .collect()
    }
}

/// Reduces `dae` to a structurally index-1 system by Pantelides' algorithm and dummy derivatives.
/// An index-1 input comes back unchanged (no differentiations, no dummies).
///
/// # Errors
/// [`IndexError::StructurallySingular`] when differentiation cannot help,
/// [`IndexError::DummySelection`] when no valid dummy set exists at some level.
pub fn reduce_index(dae: &DaeStructure) -> Result<IndexReduction, IndexError> {
    check_family_nonsingular(dae)?;
    let mut state = Pantelides::new(dae);
    state.run()?;
    let augmented = state.augmented_structure();
    let (dummy_levels, dummy_level_equations) =
        select_dummy_derivatives(&augmented, &state.eq_to_diff, &state.diff_to_eq)?;
    let mut is_dummy = vec![false; augmented.incidence().n_variables()];
    for v in dummy_levels.iter().flatten() {
        is_dummy[v.index()] = true;
    }
    let unknowns: Vec<VarIdx> = augmented
        .incidence()
        .variables()
        .filter(|&v| augmented.derivative(v).is_none_or(|d| is_dummy[d.index()]))
        .collect();
    let (graph, columns) = restrict_columns(augmented.incidence(), &unknowns, |_| true);
    let matching = Matching::maximum(&graph);
    if !matching.is_perfect() {
        let over = DmDecomposition::new(&graph, &matching).part(DmPart::Over);
        return Err(IndexError::DummySelection {
            level: 0,
            equations: input_ancestors(&state.diff_to_eq, over.equations.iter().map(|e| e.raw())),
        });
    }
    let assignment = matching
        .pairs()
        .map(|(e, c)| (e, columns[c.index()]))
        .collect();
    let n_eqs = dae.incidence().n_equations();
    let differentiations: Vec<u32> = (0..n_eqs)
        .map(|e| {
            let mut count = 0;
            let mut d = state.eq_to_diff[e];
            while d != NONE {
                count += 1;
                d = state.eq_to_diff[d as usize];
            }
            count
        })
        .collect();
    Ok(IndexReduction {
        differentiations,
        new_equations: state.diff_to_eq[n_eqs..]
            .iter()
            .map(|&e| EqIdx::new(e))
            .collect(),
        new_variables: state.diff_to_var[dae.incidence().n_variables()..]
            .iter()
            .map(|&v| VarIdx::new(v))
            .collect(),
        dummy_levels,
        dummy_level_equations,
        augmented,
        unknowns,
        assignment,
    })
}

/// Mutable graph state of Pantelides' algorithm; equations and variables only ever get appended.
struct Pantelides {
    n_input_eqs: usize,
    limit: u32,
    adjacency: Vec<Vec<VarIdx>>,
    eq_to_diff: Vec<u32>,
    diff_to_eq: Vec<u32>,
    var_to_diff: Vec<u32>,
    diff_to_var: Vec<u32>,
    /// Matched equation of each unknown (variables with a derivative are never matched).
    var_to_eq: Vec<u32>,
    var_coloured: Vec<bool>,
    eq_coloured: Vec<bool>,
    coloured_vars: Vec<u32>,
    coloured_eqs: Vec<u32>,
    stack: Vec<(u32, u32)>,
    via: Vec<u32>,
}

impl Pantelides {
    fn new(dae: &DaeStructure) -> Self {
        let g = dae.incidence();
        let n_vars = g.n_variables();
        let n_eqs = g.n_equations();
        Self {
            n_input_eqs: n_eqs,
            limit: u32::try_from(n_vars).unwrap_or(u32::MAX).saturating_add(1),
            adjacency: g.equations().map(|e| g.vars_of(e).to_vec()).collect(),
            eq_to_diff: vec![NONE; n_eqs],
            diff_to_eq: vec![NONE; n_eqs],
            var_to_diff: dae.var_to_diff.clone(),
            diff_to_var: dae.diff_to_var.clone(),
            var_to_eq: vec![NONE; n_vars],
            var_coloured: vec![false; n_vars],
            eq_coloured: vec![false; n_eqs],
            coloured_vars: Vec::new(),
            coloured_eqs: Vec::new(),
            stack: Vec::new(),
            via: Vec::new(),
        }
    }

    fn run(&mut self) -> Result<(), IndexError> {
        let matched = self.start_from_maximum_matching();
        for k in (0..self.n_input_eqs).filter(|&k| !matched[k]) {
            let mut eq = k as u32;
            let mut depth = 0u32;
            while !self.augmenting_path(eq) {
                depth += 1;
                if depth > self.limit {
                    return Err(IndexError::DifferentiationLimit {
                        equation: EqIdx::from_usize(k),
                        limit: self.limit,
                    });
                }
                self.differentiate_coloured();
                eq = self.eq_to_diff[eq as usize];
            }
            self.clear_colours();
        }
        Ok(())
    }

    /// Seeds the matching with a Hopcroft–Karp maximum matching of the input in its unknowns, so
    /// only equations left unmatched need the (one-path-at-a-time) Pantelides search. Returns which
    /// input equations are matched.
    fn start_from_maximum_matching(&mut self) -> Vec<bool> {
        let n_vars = self.var_to_diff.len();
        let unknowns: Vec<VarIdx> = (0..n_vars)
            .map(VarIdx::from_usize)
            .filter(|&v| self.is_unknown(v))
            .collect();
        let input =
            Incidence::from_equations(n_vars, self.adjacency.iter().map(|row| row.iter().copied()))
                .expect("invariant: input columns are in range");
        let (graph, columns) = restrict_columns(&input, &unknowns, |_| true);
        let matching = Matching::maximum(&graph);
        let mut matched = vec![false; self.n_input_eqs];
        for (eq, column) in matching.pairs() {
            self.var_to_eq[columns[column.index()].index()] = eq.raw();
            matched[eq.index()] = true;
        }
        matched
    }

    fn is_unknown(&self, var: VarIdx) -> bool {
        self.var_to_diff[var.index()] == NONE
    }

    fn clear_colours(&mut self) {
        for &v in &self.coloured_vars {
            self.var_coloured[v as usize] = false;
        }
        for &e in &self.coloured_eqs {
            self.eq_coloured[e as usize] = false;
        }
        self.coloured_vars.clear();
        self.coloured_eqs.clear();
    }

    fn colour_eq(&mut self, eq: u32) {
        self.eq_coloured[eq as usize] = true;
        self.coloured_eqs.push(eq);
        self.stack.push((eq, 0));
    }

    /// Iterative augmenting-path search from `root` over unknown columns, colouring what it visits.
    fn augmenting_path(&mut self, root: u32) -> bool {
        self.clear_colours();
        self.stack.clear();
        self.via.clear();
        self.colour_eq(root);
        let mut fresh = true;
        while let Some(&(eq, pos)) = self.stack.last() {
            let row = &self.adjacency[eq as usize];
            if fresh {
                // A free unknown in this equation ends the path.
                if let Some(&free) = row
                    .iter()
                    .find(|&&v| self.is_unknown(v) && self.var_to_eq[v.index()] == NONE)
                {
                    self.via.push(free.raw());
                    for (&(e, _), &v) in self.stack.iter().zip(&self.via) {
                        self.var_to_eq[v as usize] = e;
                    }
                    return true;
                }
            }
            let Some(&var) = row.get(pos as usize) else {
                self.stack.pop();
                self.via.pop();
                fresh = false;
                continue;
            };
            if let Some(top) = self.stack.last_mut() {
                top.1 += 1;
            }
            fresh = false;
            if self.is_unknown(var) && !self.var_coloured[var.index()] {
                self.var_coloured[var.index()] = true;
                self.coloured_vars.push(var.raw());
                let next = self.var_to_eq[var.index()];
                debug_assert_ne!(next, NONE, "free unknowns are found before descending");
                self.via.push(var.raw());
                self.colour_eq(next);
                fresh = true;
            }
        }
        false
    }

    /// Differentiates every coloured variable and equation and moves the matching up one level.
    fn differentiate_coloured(&mut self) {
        for k in 0..self.coloured_vars.len() {
            let v = self.coloured_vars[k] as usize;
            let new = self.var_to_diff.len() as u32;
            self.var_to_diff[v] = new;
            self.var_to_diff.push(NONE);
            self.diff_to_var.push(v as u32);
            self.var_to_eq.push(NONE);
            self.var_coloured.push(false);
        }
        for k in 0..self.coloured_eqs.len() {
            let e = self.coloured_eqs[k] as usize;
            debug_assert_eq!(
                self.eq_to_diff[e], NONE,
                "only highest equations are coloured"
            );
            let mut row = self.adjacency[e].clone();
            for v in &self.adjacency[e] {
                let d = self.var_to_diff[v.index()];
                debug_assert_ne!(
                    d, NONE,
                    "every variable of a coloured equation has a derivative"
                );
                if d != NONE {
                    row.push(VarIdx::new(d));
                }
            }
            row.sort_unstable();
            row.dedup();
            let new = self.adjacency.len() as u32;
            self.adjacency.push(row);
            self.eq_to_diff[e] = new;
            self.eq_to_diff.push(NONE);
            self.diff_to_eq.push(e as u32);
            self.eq_coloured.push(false);
        }
        for k in 0..self.coloured_vars.len() {
            let v = self.coloured_vars[k] as usize;
            let matched = self.var_to_eq[v];
            self.var_to_eq[v] = NONE;
            self.var_to_eq[self.var_to_diff[v] as usize] = self.eq_to_diff[matched as usize];
        }
    }

    fn augmented_structure(&self) -> DaeStructure {
        let n_vars = self.var_to_diff.len();
        let incidence =
            Incidence::from_equations(n_vars, self.adjacency.iter().map(|r| r.iter().copied()))
                .expect("invariant: augmented columns are in range");
        DaeStructure {
            incidence,
            var_to_diff: self.var_to_diff.clone(),
            diff_to_var: self.diff_to_var.clone(),
        }
    }
}

/// The input equations that the given augmented equations are derivatives of (deduplicated).
fn input_ancestors(diff_to_eq: &[u32], equations: impl Iterator<Item = u32>) -> Vec<EqIdx> {
    let mut roots: Vec<EqIdx> = equations
        .map(|mut e| {
            while diff_to_eq[e as usize] != NONE {
                e = diff_to_eq[e as usize];
            }
            EqIdx::new(e)
        })
        .collect();
    roots.sort_unstable();
    roots.dedup();
    roots
}

/// Chosen dummy derivatives per level, and the differentiated equations of each level.
type DummyLevels = (Vec<Vec<VarIdx>>, Vec<Vec<EqIdx>>);

/// Mattsson–Söderlind selection on the augmented structure, with its equation derivative chains.
fn select_dummy_derivatives(
    augmented: &DaeStructure,
    eq_to_diff: &[u32],
    diff_to_eq: &[u32],
) -> Result<DummyLevels, IndexError> {
    let g = augmented.incidence();
    let is_derivative_eq = |e: u32| diff_to_eq[e as usize] != NONE;
    let mut equations: Vec<u32> = (0..g.n_equations() as u32)
        .filter(|&e| eq_to_diff[e as usize] == NONE && is_derivative_eq(e))
        .collect();
    let mut candidates: Vec<VarIdx> = g
        .variables()
        .filter(|&v| augmented.is_unknown(v) && augmented.antiderivative(v).is_some())
        .collect();
    let mut levels = Vec::new();
    let mut level_equations = Vec::new();
    let mut level = 1u32;
    while !equations.is_empty() {
        let rows: Vec<bool> = {
            let mut r = vec![false; g.n_equations()];
            for &e in &equations {
                r[e as usize] = true;
            }
            r
        };
        let (sub, columns) = restrict_columns(g, &candidates, |e| rows[e.index()]);
        let matching = Matching::maximum(&sub);
        if matching.size() < equations.len() {
            let over = DmDecomposition::new(&sub, &matching).part(DmPart::Over);
            return Err(IndexError::DummySelection {
                level,
                equations: input_ancestors(
                    diff_to_eq,
                    over.equations.iter().map(|r| equations[r.index()]),
                ),
            });
        }
        let mut chosen: Vec<VarIdx> = matching.pairs().map(|(_, c)| columns[c.index()]).collect();
        chosen.sort_unstable();
        let rows_of_level: Vec<EqIdx> = equations.iter().map(|&e| EqIdx::new(e)).collect();
        equations = equations
            .iter()
            .map(|&e| diff_to_eq[e as usize])
            .filter(|&pre| is_derivative_eq(pre))
            .collect();
        equations.sort_unstable();
        candidates = chosen
            .iter()
            .filter_map(|&v| augmented.antiderivative(v))
            .filter(|&pre| augmented.antiderivative(pre).is_some())
            .collect();
        candidates.sort_unstable();
        levels.push(chosen);
        level_equations.push(rows_of_level);
        level += 1;
    }
    Ok((levels, level_equations))
}
