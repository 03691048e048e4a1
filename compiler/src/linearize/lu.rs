//! The prepared sparse LU of the Newton matrix `J = [F_x'  F_z]`, refactorised without allocation.
//!
//! Why not faer's high-level `Lu`: its numeric refactorisation allocates a fresh factor every call
//! and hides the pivots, and a linearisation at every MPC sample must do neither. This wrapper
//! keeps faer's pieces apart: the fill-reducing column order (COLAMD, through faer's symbolic LU)
//! is computed once in [`PreparedLu::new`]; each [`PreparedLu::factorize`] runs faer's simplicial
//! left-looking LU with partial pivoting into factor buffers owned here, with scratch space from
//! one pre-sized [`MemBuffer`]. Owning the simplicial factor also exposes the diagonal of `U`, so
//! a numerically singular `J` is reported with the pivot that failed (equation and unknown), not
//! discovered later as NaNs.
//!
//! Allocation: faer grows the factor buffers only when a factorisation produces more fill than
//! any before it (the fill depends on the pivot sequence). `new` factorises the pattern a few times
//! with pseudo-random values of both signs and spread magnitudes to size the buffers for the usual pivot sequences;
//! after that, refactorisations of the same pattern do not allocate in practice (the counting
//! allocator test checks it), but an unusual pivot sequence may still grow a buffer once.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::perm::PermRef;
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::lu::{LuSymbolicParams, SymbolicLu, factorize_symbolic_lu, simplicial};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par};

/// The pivot that made a factorisation fail: step `step` of the elimination found no usable pivot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct FailedPivot {
    /// The original row (equation) chosen as pivot row, if any row was left.
    pub row: Option<usize>,
    /// The original column (unknown) being eliminated.
    pub col: usize,
    /// |U_jj| relative to the largest entry of that column of `J`.
    pub relative_pivot: f64,
}

/// Sparse LU of a fixed square pattern, prepared once and refactorised in place.
pub(crate) struct PreparedLu {
    n: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    symbolic: SymbolicLu<usize>,
    factor: simplicial::SimplicialLu<usize, f64>,
    row_perm: Vec<usize>,
    row_perm_inv: Vec<usize>,
    /// Largest |J_ij| of each original column at the last factorisation.
    col_scale: Vec<f64>,
    buffer: MemBuffer,
    max_rhs: usize,
    factored: bool,
}

impl std::fmt::Debug for PreparedLu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PreparedLu")
            .field("n", &self.n)
            .field("nnz", &self.row_idx.len())
            .field("factored", &self.factored)
            .finish_non_exhaustive()
    }
}

impl PreparedLu {
    /// Prepares the LU of the `n × n` CSC pattern (`col_ptr`, sorted `row_idx`) for right-hand
    /// sides of up to `max_rhs` columns. The pattern must have a perfect structural matching
    /// (checked by the caller); returns `None` if faer's symbolic analysis fails.
    pub fn new(n: usize, col_ptr: &[usize], row_idx: &[u32], max_rhs: usize) -> Option<Self> {
        let row_idx: Vec<usize> = row_idx.iter().map(|&r| r as usize).collect();
        let col_ptr = col_ptr.to_vec();
        let pattern = SymbolicSparseColMatRef::new_checked(n, n, &col_ptr, None, &row_idx);
        let params = LuSymbolicParams {
            supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SIMPLICIAL,
            ..Default::default()
        };
        let symbolic = factorize_symbolic_lu(pattern, params).ok()?;
        let max_rhs = max_rhs.max(1);
        let req = StackReq::any_of(&[
            simplicial::factorize_simplicial_numeric_lu_scratch::<usize, f64>(n, n),
            simplicial::solve_in_place_scratch::<usize, f64>(n, max_rhs, Par::Seq),
        ]);
        let mut lu = PreparedLu {
            n,
            col_ptr,
            row_idx,
            symbolic,
            factor: simplicial::SimplicialLu::new(),
            row_perm: vec![0; n],
            row_perm_inv: vec![0; n],
            col_scale: vec![0.0; n],
            buffer: MemBuffer::new(req),
            max_rhs,
            factored: false,
        };
        lu.warm_up();
        Some(lu)
    }

    /// Sizes the factor buffers by factorising the pattern with pseudo-random values.
    fn warm_up(&mut self) {
        let nnz = self.row_idx.len();
        let mut values = vec![0.0; nnz];
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        for round in 0..8 {
            for v in &mut values {
                // xorshift64*: |v| in [0.5, 1) for the first rounds, then spread over 1e-3..1e3
                // so that other pivot sequences (and their fill) are seen too; never near zero.
                state ^= state >> 12;
                state ^= state << 25;
                state ^= state >> 27;
                let r =
                    (state.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64;
                let magnitude = if round < 4 {
                    0.5 + (2.0 * r).fract() * 0.5
                } else {
                    10f64.powf(6.0 * (2.0 * r).fract() - 3.0)
                };
                *v = if r < 0.5 { -magnitude } else { magnitude };
            }
            // A failure here only means these random values were singular; sizing is best effort.
            let _ = self.factorize(&values, 0.0);
        }
        self.factored = false;
    }

    /// Refactorises with new `values` (CSC order of the prepared pattern). A pivot whose magnitude
    /// is at most `pivot_tolerance` times the largest entry of its column makes the factorisation
    /// fail with that pivot. Allocation-free after warm-up (see the module doc).
    pub fn factorize(&mut self, values: &[f64], pivot_tolerance: f64) -> Result<(), FailedPivot> {
        self.factored = false;
        for j in 0..self.n {
            self.col_scale[j] = values[self.col_ptr[j]..self.col_ptr[j + 1]]
                .iter()
                .fold(0.0f64, |m, v| m.max(v.abs()));
        }
        let structure = SymbolicSparseColMatRef::new_checked(
            self.n,
            self.n,
            &self.col_ptr,
            None,
            &self.row_idx,
        );
        let a = SparseColMatRef::new(structure, values);
        let stack = MemStack::new(&mut self.buffer);
        let col_perm = self.symbolic.col_perm();
        let result = simplicial::factorize_simplicial_numeric_lu(
            &mut self.row_perm,
            &mut self.row_perm_inv,
            &mut self.factor,
            a,
            col_perm,
            stack,
        );
        let (fwd, _) = col_perm.arrays();
        if let Err(err) = result {
            let step = match err {
                faer::sparse::linalg::LuError::SymbolicSingular { index } => index,
                faer::sparse::linalg::LuError::Generic(_) => 0,
            };
            return Err(FailedPivot {
                row: None,
                col: fwd[step.min(self.n.saturating_sub(1))],
                relative_pivot: 0.0,
            });
        }
        // The diagonal of U is the last entry of each column (faer's simplicial construction);
        // search the column anyway so no layout assumption is needed.
        let u = self.factor.u_factor_unsorted();
        let mut worst: Option<FailedPivot> = None;
        for (j, &col) in fwd.iter().enumerate() {
            let rows = u.row_idx_of_col_raw(j);
            let vals = u.val_of_col(j);
            let pivot = rows
                .iter()
                .zip(vals)
                .rev()
                .find(|(r, _)| **r == j)
                .map_or(0.0, |(_, v)| v.abs());
            let scale = self.col_scale[col];
            let relative = if scale > 0.0 { pivot / scale } else { 0.0 };
            let bad = !relative.is_finite() || relative <= pivot_tolerance;
            if bad && worst.is_none_or(|w| relative < w.relative_pivot) {
                worst = Some(FailedPivot {
                    row: Some(self.row_perm[j]),
                    col,
                    relative_pivot: relative,
                });
            }
        }
        match worst {
            Some(w) => Err(w),
            None => {
                self.factored = true;
                Ok(())
            }
        }
    }

    /// Solves `J X = rhs` in place for the last successful factorisation (`rhs` has `n` rows and
    /// at most `max_rhs` columns). Returns false, leaving `rhs` untouched, if there is none or the
    /// shape is wrong.
    pub fn solve_in_place(&mut self, rhs: MatMut<'_, f64>) -> bool {
        if !self.factored || rhs.nrows() != self.n || rhs.ncols() > self.max_rhs {
            return false;
        }
        let stack = MemStack::new(&mut self.buffer);
        // Written by the successful factorisation as a permutation and its inverse (checked, O(n)).
        let row_perm = PermRef::new_checked(&self.row_perm, &self.row_perm_inv, self.n);
        self.factor.solve_in_place_with_conj(
            row_perm,
            self.symbolic.col_perm(),
            Conj::No,
            rhs,
            Par::Seq,
            stack,
        );
        true
    }
}
