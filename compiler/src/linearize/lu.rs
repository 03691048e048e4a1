//! The prepared sparse LU of one diagonal block of the Newton matrix `J = [F_x'  F_z]` (see
//! `block_lu.rs`), refactorised without allocation.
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
//! Static pivots: after one factorisation with partial pivoting (faer), the row and column orders
//! and the structural patterns of `L` and `U` are kept, and later factorisations are a purely
//! numeric left-looking sweep over those patterns (no reach computation, no pivot search): column
//! `j` of `P J Q` is scattered, updated by the columns of `L` its `U` pattern names in ascending
//! order, and accepted if its pivot is at least [`STATIC_PIVOT_THRESHOLD`] times the largest
//! entry below it (threshold partial pivoting). A column that fails sends the whole factorisation
//! back to faer's partial pivoting, whose new orders are kept from then on (the runtime's
//! `StaticPivotLu` does the same for the integrator's matrix). The factors live in buffers owned
//! here, so the solves are ours too.
//!
//! Allocation: faer grows the factor buffers only when a factorisation produces more fill than
//! any before it (the fill depends on the pivot sequence). `new` factorises the pattern a few times
//! with pseudo-random values of both signs and spread magnitudes to size the buffers for the usual pivot sequences;
//! after that, refactorisations of the same pattern do not allocate in practice (the counting
//! allocator test checks it), but an unusual pivot sequence may still grow a buffer once (faer's,
//! and the copies here, which keep the largest capacity seen). A static-pivot refactorisation
//! never allocates: it writes into the kept patterns.

use faer::Par;
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::lu::{LuSymbolicParams, SymbolicLu, factorize_symbolic_lu, simplicial};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};

/// A kept pivot must be at least this fraction of the largest entry below it in its column.
const STATIC_PIVOT_THRESHOLD: f64 = 0.1;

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
    /// Fill-reducing column order (position → original column).
    col_fwd: Vec<usize>,
    /// Strictly lower part of `L` (unit diagonal implied), CSC over pivot positions.
    l_ptr: Vec<usize>,
    l_idx: Vec<usize>,
    l_val: Vec<f64>,
    /// Strictly upper part of `U`, CSC over pivot positions, rows ascending in each column.
    u_ptr: Vec<usize>,
    u_idx: Vec<usize>,
    u_val: Vec<f64>,
    /// Diagonal of `U`.
    diag: Vec<f64>,
    /// Whether the kept orders and patterns may be refactorised over.
    has_pivots: bool,
    /// Dense accumulator of one column (all zero between columns); the solve's right-hand sides
    /// (row-major, `n × max_rhs`).
    work: Vec<f64>,
    solve_work: Vec<f64>,
    sort_scratch: Vec<(usize, f64)>,
    /// Factorisations that had to re-pivot (faer's partial pivoting), including the first.
    repivots: usize,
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
        let col_fwd = symbolic.col_perm().arrays().0.to_vec();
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
            col_fwd,
            l_ptr: vec![0; n + 1],
            l_idx: Vec::new(),
            l_val: Vec::new(),
            u_ptr: vec![0; n + 1],
            u_idx: Vec::new(),
            u_val: Vec::new(),
            diag: vec![0.0; n],
            has_pivots: false,
            work: vec![0.0; n],
            solve_work: vec![0.0; n * max_rhs],
            sort_scratch: Vec::with_capacity(n),
            repivots: 0,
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
            self.has_pivots = false;
            let _ = self.factorize(&values, 0.0);
        }
        self.factored = false;
        self.has_pivots = false;
        self.repivots = 0;
    }

    /// Factorisations so far that chose their pivots (faer's partial pivoting) rather than
    /// refactorising over the kept ones.
    pub fn repivots(&self) -> usize {
        self.repivots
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
        if !(self.has_pivots && self.refactorize_static(values)) {
            self.factorize_pivoting(values)?;
        }
        let mut worst: Option<FailedPivot> = None;
        for (j, &col) in self.col_fwd.iter().enumerate() {
            let pivot = self.diag[j].abs();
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

    /// faer's left-looking LU with partial pivoting; keeps its orders and copies its factors.
    fn factorize_pivoting(&mut self, values: &[f64]) -> Result<(), FailedPivot> {
        self.has_pivots = false;
        self.repivots += 1;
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
        if let Err(err) = result {
            let step = match err {
                faer::sparse::linalg::LuError::SymbolicSingular { index } => index,
                faer::sparse::linalg::LuError::Generic(_) => 0,
            };
            return Err(FailedPivot {
                row: None,
                col: self.col_fwd[step.min(self.n.saturating_sub(1))],
                relative_pivot: 0.0,
            });
        }
        // faer's L: unit diagonal first in each column, rows already in pivot positions; U:
        // rows in pivot positions, the diagonal among them (last, but searched for anyway).
        let l = self.factor.l_factor_unsorted();
        let u = self.factor.u_factor_unsorted();
        self.l_idx.clear();
        self.l_val.clear();
        self.u_idx.clear();
        self.u_val.clear();
        for j in 0..self.n {
            for (&r, &v) in l.row_idx_of_col_raw(j).iter().zip(l.val_of_col(j)) {
                if r != j {
                    self.l_idx.push(r);
                    self.l_val.push(v);
                }
            }
            self.l_ptr[j + 1] = self.l_idx.len();
            self.sort_scratch.clear();
            self.diag[j] = 0.0;
            for (&r, &v) in u.row_idx_of_col_raw(j).iter().zip(u.val_of_col(j)) {
                if r == j {
                    self.diag[j] = v;
                } else {
                    self.sort_scratch.push((r, v));
                }
            }
            self.sort_scratch.sort_unstable_by_key(|&(r, _)| r);
            for &(r, v) in &self.sort_scratch {
                self.u_idx.push(r);
                self.u_val.push(v);
            }
            self.u_ptr[j + 1] = self.u_idx.len();
        }
        self.has_pivots = true;
        Ok(())
    }

    /// The numeric left-looking sweep over the kept orders and patterns (module doc). Returns
    /// false, leaving the accumulator clean, when a pivot fails the threshold.
    fn refactorize_static(&mut self, values: &[f64]) -> bool {
        let x = &mut self.work;
        for j in 0..self.n {
            let pj = self.col_fwd[j];
            for p in self.col_ptr[pj]..self.col_ptr[pj + 1] {
                x[self.row_perm_inv[self.row_idx[p]]] += values[p];
            }
            for q in self.u_ptr[j]..self.u_ptr[j + 1] {
                let k = self.u_idx[q];
                let xk = x[k];
                x[k] = 0.0;
                self.u_val[q] = xk;
                if xk != 0.0 {
                    for r in self.l_ptr[k]..self.l_ptr[k + 1] {
                        x[self.l_idx[r]] -= self.l_val[r] * xk;
                    }
                }
            }
            let pivot = x[j];
            x[j] = 0.0;
            let below = &self.l_idx[self.l_ptr[j]..self.l_ptr[j + 1]];
            let largest = below.iter().fold(0.0f64, |m, &i| m.max(x[i].abs()));
            // Written so that NaN fails too.
            let kept = pivot != 0.0 && pivot.abs() >= STATIC_PIVOT_THRESHOLD * largest;
            for (r, &i) in (self.l_ptr[j]..).zip(below) {
                self.l_val[r] = x[i] / pivot;
                x[i] = 0.0;
            }
            if !kept {
                return false;
            }
            self.diag[j] = pivot;
        }
        true
    }

    /// Solves `J X = B` in place for the last successful factorisation: `rhs` holds `B` row-major
    /// (`n` rows of `nc` entries, row `i` = equation `i`) and receives `X` the same way (row `j` =
    /// unknown `j`). Returns false, leaving `rhs` untouched, if there is no factorisation or the
    /// shape is wrong (`rhs.len() != n·nc` or `nc > max_rhs`).
    pub fn solve_rows(&mut self, rhs: &mut [f64], nc: usize) -> bool {
        if !self.factored || rhs.len() != self.n * nc || nc > self.max_rhs {
            return false;
        }
        // All columns at once, row-major, so each entry of L and U is read once per solve.
        let y = &mut self.solve_work[..self.n * nc];
        // P J Q = L U: y = P b, L U w = y, x = Q w.
        for (i, &r) in self.row_perm.iter().enumerate() {
            y[i * nc..(i + 1) * nc].copy_from_slice(&rhs[r * nc..(r + 1) * nc]);
        }
        for k in 0..self.n {
            for r in self.l_ptr[k]..self.l_ptr[k + 1] {
                let (i, l) = (self.l_idx[r], self.l_val[r]);
                // i > k: split so both rows can be borrowed.
                let (head, tail) = y.split_at_mut(i * nc);
                let yk = &head[k * nc..(k + 1) * nc];
                for (t, &s) in tail[..nc].iter_mut().zip(yk) {
                    *t -= l * s;
                }
            }
        }
        for j in (0..self.n).rev() {
            let inv = 1.0 / self.diag[j];
            for v in &mut y[j * nc..(j + 1) * nc] {
                *v *= inv;
            }
            for q in self.u_ptr[j]..self.u_ptr[j + 1] {
                let (i, u) = (self.u_idx[q], self.u_val[q]);
                // i < j.
                let (head, tail) = y.split_at_mut(j * nc);
                let wj = &tail[..nc];
                for (t, &s) in head[i * nc..(i + 1) * nc].iter_mut().zip(wj) {
                    *t -= u * s;
                }
            }
        }
        for (j, &col) in self.col_fwd.iter().enumerate() {
            rhs[col * nc..(col + 1) * nc].copy_from_slice(&y[j * nc..(j + 1) * nc]);
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::PreparedLu;

    /// Solves the 2×2 `[[a00, a01], [a10, a11]] x = (1, 2)` and checks it by Cramer's rule.
    fn check_solve(lu: &mut PreparedLu, a: [[f64; 2]; 2]) {
        let values = [a[0][0], a[1][0], a[0][1], a[1][1]];
        lu.factorize(&values, 1e-13).unwrap();
        let mut rhs = [1.0, 2.0];
        assert!(lu.solve_rows(&mut rhs, 1));
        let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
        let x0 = (a[1][1] - 2.0 * a[0][1]) / det;
        let x1 = (2.0 * a[0][0] - a[1][0]) / det;
        assert!((rhs[0] - x0).abs() <= 1e-12 * x0.abs().max(1.0), "{a:?}");
        assert!((rhs[1] - x1).abs() <= 1e-12 * x1.abs().max(1.0), "{a:?}");
    }

    #[test]
    fn refactorisation_keeps_pivots_until_the_threshold_fails() {
        let mut lu = PreparedLu::new(2, &[0, 2, 4], &[0, 1, 0, 1], 1).unwrap();
        check_solve(&mut lu, [[4.0, 1.0], [1.0, 3.0]]);
        assert_eq!(lu.repivots(), 1, "the first factorisation pivots");
        check_solve(&mut lu, [[3.0, -1.0], [2.0, 5.0]]);
        assert_eq!(lu.repivots(), 1, "diagonal pivots still pass the threshold");
        // The diagonal pivots are now far below the entries under them: re-pivot.
        check_solve(&mut lu, [[1e-4, 1.0], [1.0, 1e-4]]);
        assert_eq!(lu.repivots(), 2);
        // The new (anti-diagonal) pivots are kept for a matrix of the same kind.
        check_solve(&mut lu, [[2e-3, 3.0], [-2.0, 1e-3]]);
        assert_eq!(lu.repivots(), 2);
    }
}
