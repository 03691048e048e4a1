//! Which algebraic unknowns an input change moves, and the chord matrix of just those.
//!
//! Why: after an MPC move only the unknowns downstream of the changed inputs in the algebraic
//! system's dependency order move (on the flash flowsheet the valve flows and the derivatives,
//! a few dozen of 283 unknowns; the drum's flash depends on the held states only). Re-solving
//! the others costs full residual evaluations and changes nothing but rounding.
//!
//! How: the block lower triangular (BLT) order of `∂g/∂z` (the compiler's structural analysis,
//! once per simulator) is a topological order of the blocks. A block is affected when one of its
//! equations reads a changed input ([`SemiExplicitDae::input_pattern`]) or an unknown of an
//! affected block; the affected blocks form a square subsystem whose other unknowns are known.
//! Its rows are evaluated on their own ([`SemiExplicitDae::prepare_rows`]) and its chord matrix
//! is the matching sub-block of the carried Jacobian. Plans are cached per set of changed
//! inputs (an MPC moves the same inputs every sample).

use gmpc_compiler::structure::{self, Incidence, VarIdx};

use crate::dae::{SemiExplicitDae, Structure};
use crate::linsolve::BlockMatrix;

/// A plan re-solves at most this fraction of the algebraic unknowns; above it the full chord
/// iteration is as cheap.
const MAX_AFFECTED_FRACTION: f64 = 0.5;

/// The dependency order of the algebraic system, computed once per simulator.
pub(super) struct Downstream {
    /// BLT blocks of `∂g/∂z` in solve order: `(rows, unknowns)`, global indices (≥ nx).
    blocks: Vec<(Vec<usize>, Vec<usize>)>,
    /// Global rows reading each input.
    input_rows: Vec<Vec<usize>>,
    /// Algebraic unknowns (global indices) of each algebraic row (by `row − nx`).
    row_unknowns: Vec<Vec<usize>>,
    nx: usize,
    nz: usize,
}

impl Downstream {
    /// `None` when the DAE does not say which rows read which inputs, or `∂g/∂z` is
    /// structurally singular.
    pub fn new(dae: &dyn SemiExplicitDae, structure: &Structure) -> Option<Self> {
        let (nx, n, nu) = (structure.nx, structure.n, structure.nu);
        let nz = n - nx;
        let mut input_rows = vec![Vec::new(); nu];
        for (row, input) in dae.input_pattern()? {
            if row >= n || input >= nu {
                return None;
            }
            if row >= nx {
                input_rows[input].push(row);
            }
        }
        let mut row_unknowns = vec![Vec::new(); nz];
        for &(i, j) in &structure.pattern {
            if i >= nx && j >= nx {
                row_unknowns[i - nx].push(j);
            }
        }
        let incidence = Incidence::from_equations(
            nz,
            row_unknowns
                .iter()
                .map(|cols| cols.iter().map(|&j| VarIdx::from_usize(j - nx)).collect())
                .collect::<Vec<Vec<VarIdx>>>(),
        )
        .ok()?;
        let report = structure::analyze(&incidence);
        if !report.is_nonsingular() || report.structural_rank != nz {
            return None;
        }
        let blocks = report
            .blocks
            .iter()
            .map(|b| {
                (
                    b.equations.iter().map(|e| nx + e.index()).collect(),
                    b.variables.iter().map(|v| nx + v.index()).collect(),
                )
            })
            .collect();
        Some(Self {
            blocks,
            input_rows,
            row_unknowns,
            nx,
            nz,
        })
    }

    /// The rows and unknowns (ascending, global) that a change of the inputs `changed` moves.
    pub fn affected(&self, changed: &[usize]) -> (Vec<usize>, Vec<usize>) {
        let mut row_touched = vec![false; self.nz];
        for &k in changed {
            for &r in &self.input_rows[k] {
                row_touched[r - self.nx] = true;
            }
        }
        let mut moved = vec![false; self.nz];
        let (mut rows, mut unknowns) = (Vec::new(), Vec::new());
        for (block_rows, block_unknowns) in &self.blocks {
            let affected = block_rows.iter().any(|&r| {
                row_touched[r - self.nx]
                    || self.row_unknowns[r - self.nx]
                        .iter()
                        .any(|&j| moved[j - self.nx])
            });
            if affected {
                rows.extend_from_slice(block_rows);
                unknowns.extend_from_slice(block_unknowns);
                for &j in block_unknowns {
                    moved[j - self.nx] = true;
                }
            }
        }
        rows.sort_unstable();
        unknowns.sort_unstable();
        (rows, unknowns)
    }

    /// Whether re-solving `count` unknowns on their own pays.
    pub fn worth_it(&self, count: usize) -> bool {
        (count as f64) <= MAX_AFFECTED_FRACTION * self.nz as f64
    }
}

/// The chord matrix and scratch of one affected subsystem.
pub(super) struct SubBlock {
    /// The id of its rows at the DAE ([`SemiExplicitDae::prepare_rows`]).
    pub rows_id: usize,
    /// Its unknowns (global, ascending); chord steps are in this order.
    pub unknowns: Vec<usize>,
    /// Pattern positions of the sub-block's entries, in `matrix`'s entry order.
    entries: Vec<usize>,
    matrix: BlockMatrix,
    /// Jacobian evaluation count the factorisation belongs to.
    factored_for: Option<usize>,
    /// The rows' residuals, then the chord step (one entry per row / unknown).
    pub residual: Vec<f64>,
    /// `(pattern position, local row, column)` of every entry of the sub-block's rows (all
    /// columns): the rows' sizes for the rounding-floor test ([`super::reinit`]).
    pub row_entries: Vec<(usize, usize, usize)>,
    /// Scratch: one entry per row.
    pub row_size: Vec<f64>,
}

impl SubBlock {
    /// `None` when the DAE cannot evaluate the rows on their own.
    pub fn new(
        dae: &dyn SemiExplicitDae,
        structure: &Structure,
        rows: &[usize],
        unknowns: Vec<usize>,
    ) -> Option<Self> {
        let rows_id = dae.prepare_rows(rows)?;
        let n = structure.n;
        let mut local_row = vec![usize::MAX; n];
        let mut local_col = vec![usize::MAX; n];
        for (p, &r) in rows.iter().enumerate() {
            local_row[r] = p;
        }
        for (p, &j) in unknowns.iter().enumerate() {
            local_col[j] = p;
        }
        let mut entries = Vec::new();
        let mut local = Vec::new();
        let mut row_entries = Vec::new();
        for (k, &(i, j)) in structure.pattern.iter().enumerate() {
            if local_row[i] == usize::MAX {
                continue;
            }
            row_entries.push((k, local_row[i], j));
            if local_col[j] != usize::MAX {
                entries.push(k);
                local.push((local_row[i], local_col[j]));
            }
        }
        Some(Self {
            rows_id,
            matrix: BlockMatrix::new(unknowns.len(), &local),
            residual: vec![0.0; unknowns.len()],
            row_entries,
            row_size: vec![0.0; rows.len()],
            unknowns,
            entries,
            factored_for: None,
        })
    }

    /// Factor the sub-block of the Jacobian `jacobian` (evaluation `count`) unless done.
    pub fn refactor(&mut self, jacobian: &[f64], count: usize) -> bool {
        if self.factored_for == Some(count) {
            return true;
        }
        let entries = &self.entries;
        self.matrix.fill(|k| jacobian[entries[k]]);
        let ok = self.matrix.factor();
        self.factored_for = ok.then_some(count);
        ok
    }

    /// The chord step for the residuals in `self.residual`, in place.
    pub fn solve(&mut self) -> bool {
        self.matrix.solve_factored(&mut self.residual)
    }
}
