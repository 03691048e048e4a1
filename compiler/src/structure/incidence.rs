//! Compact bipartite incidence graph equations × variables in CSR form, with its transpose.
//!
//! Why CSR: the structural algorithms only iterate "variables of an equation" and "equations of a
//! variable"; two flat arrays per direction keep 10⁵-equation graphs cache-friendly and allocation-free
//! to traverse. Rows are sorted and deduplicated, so iteration order (and hence every tie-break
//! downstream) is deterministic.

use super::idx::{EqIdx, VarIdx};

/// Why an incidence graph could not be built.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum IncidenceError {
    /// An equation names a variable outside `0..n_vars`.
    #[error("equation {equation} refers to variable {variable}, but only {n_vars} variables exist")]
    VariableOutOfRange {
        /// The offending equation.
        equation: EqIdx,
        /// The out-of-range variable.
        variable: VarIdx,
        /// The number of variables declared.
        n_vars: usize,
    },
    /// A column selection names a variable twice or out of range.
    #[error("column selection names variable {variable} twice or out of range")]
    BadColumn {
        /// The offending variable.
        variable: VarIdx,
    },
    /// More equations, variables or incidences than fit in `u32`.
    #[error("incidence graph too large for 32-bit indices")]
    TooLarge,
}

/// Bipartite graph equations × variables, stored row-wise (CSR) and column-wise (CSC).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Incidence {
    n_vars: usize,
    eq_start: Vec<u32>,
    eq_vars: Vec<VarIdx>,
    var_start: Vec<u32>,
    var_eqs: Vec<EqIdx>,
}

/// Incremental builder: add equations one at a time, then [`IncidenceBuilder::build`].
#[derive(Debug, Clone)]
pub struct IncidenceBuilder {
    n_vars: usize,
    eq_start: Vec<u32>,
    eq_vars: Vec<VarIdx>,
    error: Option<IncidenceError>,
}

impl IncidenceBuilder {
    /// A builder for a graph over `n_vars` variables.
    #[must_use]
    pub fn new(n_vars: usize) -> Self {
        Self {
            n_vars,
            eq_start: vec![0],
            eq_vars: Vec::new(),
            error: None,
        }
    }

    /// Pre-allocates room for `n_eqs` equations with `n_edges` incidences in total.
    #[must_use]
    pub fn with_capacity(n_vars: usize, n_eqs: usize, n_edges: usize) -> Self {
        let mut builder = Self::new(n_vars);
        builder.eq_start.reserve(n_eqs);
        builder.eq_vars.reserve(n_edges);
        builder
    }

    /// Appends one equation with the variables it contains (duplicates allowed) and returns its index.
    pub fn add_equation(&mut self, vars: impl IntoIterator<Item = VarIdx>) -> EqIdx {
        let equation = EqIdx::from_usize(self.eq_start.len() - 1);
        let row_begin = self.eq_vars.len();
        for var in vars {
            if var.index() >= self.n_vars && self.error.is_none() {
                self.error = Some(IncidenceError::VariableOutOfRange {
                    equation,
                    variable: var,
                    n_vars: self.n_vars,
                });
            }
            self.eq_vars.push(var);
        }
        let row = &mut self.eq_vars[row_begin..];
        row.sort_unstable();
        let mut kept = 0;
        for i in 0..row.len() {
            if i == 0 || row[i] != row[kept - 1] {
                row[kept] = row[i];
                kept += 1;
            }
        }
        self.eq_vars.truncate(row_begin + kept);
        match u32::try_from(self.eq_vars.len()) {
            Ok(end) => self.eq_start.push(end),
            Err(_) => {
                self.error.get_or_insert(IncidenceError::TooLarge);
                self.eq_start.push(u32::MAX);
            }
        }
        equation
    }

    /// Finishes the graph, computing the transposed (variable → equations) view.
    ///
    /// # Errors
    /// A variable out of range, or a graph beyond 32-bit indices.
    pub fn build(self) -> Result<Incidence, IncidenceError> {
        if let Some(error) = self.error {
            return Err(error);
        }
        let n_eqs = self.eq_start.len() - 1;
        if u32::try_from(n_eqs).is_err() || u32::try_from(self.n_vars).is_err() {
            return Err(IncidenceError::TooLarge);
        }
        let mut var_start = vec![0u32; self.n_vars + 1];
        for var in &self.eq_vars {
            var_start[var.index() + 1] += 1;
        }
        for v in 0..self.n_vars {
            var_start[v + 1] += var_start[v];
        }
        let mut fill: Vec<u32> = var_start[..self.n_vars].to_vec();
        let mut var_eqs = vec![EqIdx::new(0); self.eq_vars.len()];
        for e in 0..n_eqs {
            let (begin, end) = (self.eq_start[e] as usize, self.eq_start[e + 1] as usize);
            for var in &self.eq_vars[begin..end] {
                let slot = &mut fill[var.index()];
                var_eqs[*slot as usize] = EqIdx::from_usize(e);
                *slot += 1;
            }
        }
        Ok(Incidence {
            n_vars: self.n_vars,
            eq_start: self.eq_start,
            eq_vars: self.eq_vars,
            var_start,
            var_eqs,
        })
    }
}

impl Incidence {
    /// Builds a graph over `n_vars` variables from one variable list per equation.
    ///
    /// # Errors
    /// A variable out of range, or a graph beyond 32-bit indices.
    pub fn from_equations<I, R>(n_vars: usize, equations: I) -> Result<Self, IncidenceError>
    where
        I: IntoIterator<Item = R>,
        R: IntoIterator<Item = VarIdx>,
    {
        let mut builder = IncidenceBuilder::new(n_vars);
        for row in equations {
            builder.add_equation(row);
        }
        builder.build()
    }

    /// Convenience for tests and generated graphs: rows given as raw `u32` variable numbers.
    ///
    /// # Errors
    /// As [`Incidence::from_equations`].
    pub fn from_raw_rows(n_vars: usize, rows: &[&[u32]]) -> Result<Self, IncidenceError> {
        Self::from_equations(
            n_vars,
            rows.iter().map(|row| row.iter().map(|&v| VarIdx::new(v))),
        )
    }

    /// Number of equations (rows).
    #[must_use]
    pub fn n_equations(&self) -> usize {
        self.eq_start.len() - 1
    }

    /// Number of variables (columns).
    #[must_use]
    pub fn n_variables(&self) -> usize {
        self.n_vars
    }

    /// Number of incidences (non-zeros).
    #[must_use]
    pub fn n_edges(&self) -> usize {
        self.eq_vars.len()
    }

    /// The variables of `eq`, sorted ascending.
    #[must_use]
    pub fn vars_of(&self, eq: EqIdx) -> &[VarIdx] {
        let e = eq.index();
        &self.eq_vars[self.eq_start[e] as usize..self.eq_start[e + 1] as usize]
    }

    /// The equations containing `var`, sorted ascending.
    #[must_use]
    pub fn eqs_of(&self, var: VarIdx) -> &[EqIdx] {
        let v = var.index();
        &self.var_eqs[self.var_start[v] as usize..self.var_start[v + 1] as usize]
    }

    /// Whether `var` occurs in `eq`.
    #[must_use]
    pub fn contains(&self, eq: EqIdx, var: VarIdx) -> bool {
        self.vars_of(eq).binary_search(&var).is_ok()
    }

    /// All equation indices in order.
    pub fn equations(&self) -> impl ExactSizeIterator<Item = EqIdx> + use<> {
        (0..self.n_equations()).map(EqIdx::from_usize)
    }

    /// All variable indices in order.
    pub fn variables(&self) -> impl ExactSizeIterator<Item = VarIdx> + use<> {
        (0..self.n_vars).map(VarIdx::from_usize)
    }

    /// The subgraph of the equations selected by `rows` (renumbered in ascending order) over
    /// `columns` (column `k` of the result is `columns[k]`); other variables are dropped. Used e.g.
    /// to restrict a DAE to its unknowns.
    ///
    /// # Errors
    /// A column out of range or listed twice.
    pub fn subgraph(
        &self,
        rows: impl Fn(EqIdx) -> bool,
        columns: &[VarIdx],
    ) -> Result<Self, IncidenceError> {
        const ABSENT: u32 = u32::MAX;
        let mut position = vec![ABSENT; self.n_vars];
        for (k, &v) in columns.iter().enumerate() {
            match position.get_mut(v.index()) {
                Some(slot) if *slot == ABSENT => {
                    *slot = u32::try_from(k).map_err(|_| IncidenceError::TooLarge)?;
                }
                _ => return Err(IncidenceError::BadColumn { variable: v }),
            }
        }
        let mut builder = IncidenceBuilder::new(columns.len());
        for eq in self.equations().filter(|&e| rows(e)) {
            builder.add_equation(
                self.vars_of(eq)
                    .iter()
                    .filter(|v| position[v.index()] != ABSENT)
                    .map(|v| VarIdx::new(position[v.index()])),
            );
        }
        builder.build()
    }

    /// The transposed graph (variables become rows), e.g. to match variables to equations.
    #[must_use]
    pub fn transposed(&self) -> TransposedView<'_> {
        TransposedView { graph: self }
    }
}

/// Read-only column view of an [`Incidence`]: the equations of each variable.
#[derive(Debug, Clone, Copy)]
pub struct TransposedView<'a> {
    graph: &'a Incidence,
}

impl TransposedView<'_> {
    /// Number of rows of the transpose (variables).
    #[must_use]
    pub fn n_rows(&self) -> usize {
        self.graph.n_vars
    }

    /// The equations of `var`, sorted ascending.
    #[must_use]
    pub fn row(&self, var: VarIdx) -> &[EqIdx] {
        self.graph.eqs_of(var)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_sorted_deduplicated_and_transposed() {
        let g = Incidence::from_raw_rows(3, &[&[2, 0, 2], &[1], &[]]).unwrap();
        assert_eq!(g.n_equations(), 3);
        assert_eq!(g.n_edges(), 3);
        assert_eq!(g.vars_of(EqIdx::new(0)), &[VarIdx::new(0), VarIdx::new(2)]);
        assert!(g.vars_of(EqIdx::new(2)).is_empty());
        assert_eq!(g.eqs_of(VarIdx::new(2)), &[EqIdx::new(0)]);
        assert_eq!(g.transposed().row(VarIdx::new(1)), &[EqIdx::new(1)]);
        assert!(g.contains(EqIdx::new(0), VarIdx::new(2)));
        assert!(!g.contains(EqIdx::new(1), VarIdx::new(2)));
    }

    #[test]
    fn subgraph_renumbers_rows_and_columns() {
        let g = Incidence::from_raw_rows(4, &[&[0, 1, 3], &[2], &[3, 2]]).unwrap();
        let sub = g
            .subgraph(|e| e.raw() != 1, &[VarIdx::new(3), VarIdx::new(1)])
            .unwrap();
        assert_eq!(sub.n_equations(), 2);
        assert_eq!(
            sub.vars_of(EqIdx::new(0)),
            &[VarIdx::new(0), VarIdx::new(1)]
        );
        assert_eq!(sub.vars_of(EqIdx::new(1)), &[VarIdx::new(0)]);
        assert!(matches!(
            g.subgraph(|_| true, &[VarIdx::new(1), VarIdx::new(1)]),
            Err(IncidenceError::BadColumn { .. })
        ));
        assert!(g.subgraph(|_| true, &[VarIdx::new(9)]).is_err());
    }

    #[test]
    fn out_of_range_variable_is_an_error() {
        let err = Incidence::from_raw_rows(2, &[&[0], &[5]]).unwrap_err();
        assert_eq!(
            err,
            IncidenceError::VariableOutOfRange {
                equation: EqIdx::new(1),
                variable: VarIdx::new(5),
                n_vars: 2
            }
        );
    }
}
