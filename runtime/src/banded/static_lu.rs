//! Sparse LU that keeps its pivot sequence: refactorisation of a matrix with a fixed pattern.
//!
//! Why: an integrator factors Newton matrices `M - h γ J` whose pattern never changes and whose
//! values change little between factorisations. faer's simplicial LU re-discovers the pattern
//! of every column by a depth-first search and re-pivots each time (≈ 90 µs on the 283-unknown
//! flash flowsheet); once a factorisation with partial pivoting has fixed the row order and
//! the patterns of `L` and `U`, a refactorisation is a left-looking elimination over known
//! index lists (the "refactor" of KLU). Each refactored pivot is checked against the largest
//! entry of its column (threshold `PIVOT_THRESHOLD`); a pivot that has become too small makes
//! the refactorisation fail, and the caller factors again with fresh partial pivoting.
//!
//! Layout: step `k` eliminates column `col_perm[k]` of `A` with original row `pivot_row[k]`.
//! `U` (by step columns) holds the entries above the diagonal by step index, ascending, and
//! the diagonal separately; `L` (unit lower, by step columns) holds original row indices.

use std::cell::RefCell;

/// A refactored pivot must be at least this fraction of the largest entry below it.
const PIVOT_THRESHOLD: f64 = 0.1;

/// Marker of a row not yet chosen as a pivot.
const UNASSIGNED: usize = usize::MAX;

/// Compressed columns of a square matrix (borrowed).
#[derive(Clone, Copy)]
pub(crate) struct Csc<'a> {
    pub col_ptr: &'a [usize],
    pub row_idx: &'a [usize],
    pub val: &'a [f64],
}

pub(crate) struct StaticPivotLu {
    n: usize,
    col_perm: Vec<usize>,
    pivot_row: Vec<usize>,
    /// Step of each original row (inverse of `pivot_row`).
    row_step: Vec<usize>,
    u_ptr: Vec<usize>,
    u_step: Vec<usize>,
    u_val: Vec<f64>,
    diag: Vec<f64>,
    l_ptr: Vec<usize>,
    l_row: Vec<usize>,
    l_val: Vec<f64>,
    /// Whether pattern and pivots are known (a pivoting factorisation succeeded).
    analysed: bool,
    /// Whether the current values are factored.
    factored: bool,
    work: Vec<f64>,
    mark: Vec<bool>,
    touched: Vec<usize>,
    scratch: RefCell<Vec<f64>>,
    /// Factorisations with pivoting (the first, and after a failed pivot check).
    pub pivoting_factorisations: usize,
}

impl StaticPivotLu {
    /// An LU for n×n matrices eliminating the columns in the order `col_perm`.
    pub fn new(n: usize, col_perm: Vec<usize>) -> Self {
        debug_assert_eq!(col_perm.len(), n);
        Self {
            n,
            col_perm,
            pivot_row: vec![0; n],
            row_step: vec![UNASSIGNED; n],
            u_ptr: vec![0; n + 1],
            u_step: Vec::new(),
            u_val: Vec::new(),
            diag: vec![0.0; n],
            l_ptr: vec![0; n + 1],
            l_row: Vec::new(),
            l_val: Vec::new(),
            analysed: false,
            factored: false,
            work: vec![0.0; n],
            mark: vec![false; n],
            touched: Vec::with_capacity(n),
            scratch: RefCell::new(vec![0.0; n]),
            pivoting_factorisations: 0,
        }
    }

    /// Factor `a`: refactor with the known pivots when possible, else with partial pivoting.
    /// False if `a` is singular (or has non-finite entries).
    pub fn factor(&mut self, a: Csc<'_>) -> bool {
        self.factored = (self.analysed && self.refactor(a)) || self.factor_pivoting(a);
        self.factored
    }

    /// Left-looking elimination with partial pivoting; records the pattern and the pivots.
    fn factor_pivoting(&mut self, a: Csc<'_>) -> bool {
        self.pivoting_factorisations += 1;
        self.analysed = false;
        let n = self.n;
        self.row_step.iter_mut().for_each(|s| *s = UNASSIGNED);
        self.u_step.clear();
        self.u_val.clear();
        self.l_row.clear();
        self.l_val.clear();
        for k in 0..n {
            self.scatter(a, self.col_perm[k]);
            // Every earlier step whose pivot row is (structurally) non-zero updates the
            // column, in step order: an update only reaches rows of later steps.
            for i in 0..k {
                let r = self.pivot_row[i];
                if !self.mark[r] {
                    continue;
                }
                let u = self.work[r];
                self.u_step.push(i);
                self.u_val.push(u);
                for p in self.l_ptr[i]..self.l_ptr[i + 1] {
                    let rr = self.l_row[p];
                    if !self.mark[rr] {
                        self.mark[rr] = true;
                        self.touched.push(rr);
                    }
                    self.work[rr] -= self.l_val[p] * u;
                }
            }
            self.u_ptr[k + 1] = self.u_step.len();
            let mut best = (UNASSIGNED, 0.0f64);
            for &r in &self.touched {
                let v = self.work[r].abs();
                if self.row_step[r] == UNASSIGNED && (v > best.1 || v.is_nan()) {
                    best = (r, v);
                }
            }
            let (pr, size) = best;
            if pr == UNASSIGNED || size == 0.0 || !size.is_finite() {
                self.clear_work();
                return false;
            }
            let pivot = self.work[pr];
            self.pivot_row[k] = pr;
            self.row_step[pr] = k;
            self.diag[k] = pivot;
            for t in 0..self.touched.len() {
                let r = self.touched[t];
                if self.row_step[r] == UNASSIGNED {
                    self.l_row.push(r);
                    self.l_val.push(self.work[r] / pivot);
                }
            }
            self.l_ptr[k + 1] = self.l_row.len();
            self.clear_work();
        }
        self.analysed = true;
        true
    }

    /// Numeric elimination over the known pattern; false if a pivot fails its check.
    fn refactor(&mut self, a: Csc<'_>) -> bool {
        for k in 0..self.n {
            self.scatter(a, self.col_perm[k]);
            for p in self.u_ptr[k]..self.u_ptr[k + 1] {
                let i = self.u_step[p];
                let u = self.work[self.pivot_row[i]];
                self.u_val[p] = u;
                for q in self.l_ptr[i]..self.l_ptr[i + 1] {
                    self.work[self.l_row[q]] -= self.l_val[q] * u;
                }
            }
            let pivot = self.work[self.pivot_row[k]];
            let largest = self.l_row[self.l_ptr[k]..self.l_ptr[k + 1]]
                .iter()
                .fold(0.0f64, |m, &r| m.max(self.work[r].abs()));
            let ok = pivot.is_finite()
                && pivot != 0.0
                && largest.is_finite()
                && pivot.abs() >= PIVOT_THRESHOLD * largest;
            if !ok {
                self.clear_pattern_work(k);
                return false;
            }
            self.diag[k] = pivot;
            for q in self.l_ptr[k]..self.l_ptr[k + 1] {
                self.l_val[q] = self.work[self.l_row[q]] / pivot;
            }
            self.clear_pattern_work(k);
        }
        true
    }

    /// Column `j` of `a` into the dense work vector, marking its rows.
    fn scatter(&mut self, a: Csc<'_>, j: usize) {
        for p in a.col_ptr[j]..a.col_ptr[j + 1] {
            let r = a.row_idx[p];
            self.work[r] = a.val[p];
            if !self.mark[r] {
                self.mark[r] = true;
                self.touched.push(r);
            }
        }
    }

    fn clear_work(&mut self) {
        for &r in &self.touched {
            self.work[r] = 0.0;
            self.mark[r] = false;
        }
        self.touched.clear();
    }

    /// Clear the work entries of step `k`'s pattern (and whatever `scatter` marked).
    fn clear_pattern_work(&mut self, k: usize) {
        for p in self.u_ptr[k]..self.u_ptr[k + 1] {
            self.work[self.pivot_row[self.u_step[p]]] = 0.0;
        }
        self.work[self.pivot_row[k]] = 0.0;
        for q in self.l_ptr[k]..self.l_ptr[k + 1] {
            self.work[self.l_row[q]] = 0.0;
        }
        self.clear_work();
    }

    /// Whether the last [`Self::factor`] succeeded.
    pub fn is_factored(&self) -> bool {
        self.factored
    }

    /// Solve `A x = b` in place (`b` by original rows, `x` by original columns).
    ///
    /// The solve runs for every Newton iteration of every integrator stage, on factors with
    /// few entries per column (2–3 on the flash flowsheet), so per-column overhead dominates:
    /// each triangle is one pass over its flat entry arrays (no per-column slicing and its
    /// bounds checks), taking each column's entry count from the pointer array. The
    /// arithmetic and its order are those of a column-by-column solve, so results are the
    /// same to the bit (the entries of one `U` column update distinct unknowns, so walking
    /// them backwards changes nothing).
    pub fn solve(&self, b: &mut [f64]) {
        let n = self.n;
        let mut scratch = self.scratch.borrow_mut();
        let (y, b) = (&mut scratch[..n], &mut b[..n]);
        let mut l = self.l_row.iter().zip(&self.l_val);
        for ((&pr, w), yk_out) in self
            .pivot_row
            .iter()
            .zip(self.l_ptr.windows(2))
            .zip(y.iter_mut())
        {
            let yk = b[pr];
            *yk_out = yk;
            for (&r, &lv) in l.by_ref().take(w[1] - w[0]) {
                b[r] -= lv * yk;
            }
        }
        let mut u = self.u_step.iter().zip(&self.u_val).rev();
        for (k, (w, &d)) in self.u_ptr.windows(2).zip(&self.diag).enumerate().rev() {
            let zk = y[k] / d;
            y[k] = zk;
            for (&i, &uv) in u.by_ref().take(w[1] - w[0]) {
                y[i] -= uv * zk;
            }
        }
        for (&c, &v) in self.col_perm.iter().zip(y.iter()) {
            b[c] = v;
        }
    }

    /// Solve `Aᵀ x = b` in place.
    pub fn solve_transpose(&self, b: &mut [f64]) {
        let mut w = self.scratch.borrow_mut();
        for k in 0..self.n {
            let mut s = b[self.col_perm[k]];
            for p in self.u_ptr[k]..self.u_ptr[k + 1] {
                s -= self.u_val[p] * w[self.u_step[p]];
            }
            w[k] = s / self.diag[k];
        }
        for k in (0..self.n).rev() {
            let mut s = w[k];
            for q in self.l_ptr[k]..self.l_ptr[k + 1] {
                s -= self.l_val[q] * w[self.row_step[self.l_row[q]]];
            }
            w[k] = s;
        }
        for k in 0..self.n {
            b[self.pivot_row[k]] = w[k];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{Csc, StaticPivotLu};

    /// A deterministic sparse matrix with small diagonal entries (pivoting needed) and
    /// off-diagonal couplings, in compressed columns.
    fn matrix(n: usize, seed: u64, diag_scale: f64) -> (Vec<usize>, Vec<usize>, Vec<f64>) {
        let mut state = seed;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 33) as f64) / ((1u64 << 31) as f64) - 0.5
        };
        let mut dense = vec![vec![0.0; n]; n];
        for (i, row) in dense.iter_mut().enumerate() {
            row[i] = diag_scale * (1.0 + next());
            for d in [1, 3, 7] {
                row[(i + d) % n] = 2.0 + next();
                row[(i + n - d) % n] = next();
            }
        }
        let mut col_ptr = vec![0];
        let (mut row_idx, mut val) = (Vec::new(), Vec::new());
        for j in 0..n {
            for (i, row) in dense.iter().enumerate() {
                if row[j] != 0.0 {
                    row_idx.push(i);
                    val.push(row[j]);
                }
            }
            col_ptr.push(row_idx.len());
        }
        (col_ptr, row_idx, val)
    }

    fn residual(a: Csc<'_>, x: &[f64], b: &[f64], transpose: bool) -> f64 {
        let n = b.len();
        let mut ax = vec![0.0; n];
        for j in 0..n {
            for p in a.col_ptr[j]..a.col_ptr[j + 1] {
                let i = a.row_idx[p];
                if transpose {
                    ax[j] += a.val[p] * x[i];
                } else {
                    ax[i] += a.val[p] * x[j];
                }
            }
        }
        ax.iter()
            .zip(b)
            .map(|(l, r)| (l - r).abs())
            .fold(0.0, f64::max)
    }

    fn check(lu: &StaticPivotLu, a: Csc<'_>) {
        let n = a.col_ptr.len() - 1;
        let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin() + 0.5).collect();
        let mut x = b.clone();
        lu.solve(&mut x);
        assert!(residual(a, &x, &b, false) < 1e-10);
        let mut y = b.clone();
        lu.solve_transpose(&mut y);
        assert!(residual(a, &y, &b, true) < 1e-10);
    }

    #[test]
    fn pivoting_factorisation_and_refactorisation_solve_both_ways() {
        let n = 40;
        let order: Vec<usize> = (0..n).rev().collect();
        let (col_ptr, row_idx, val) = matrix(n, 7, 1e-3);
        let a = Csc {
            col_ptr: &col_ptr,
            row_idx: &row_idx,
            val: &val,
        };
        let mut lu = StaticPivotLu::new(n, order);
        assert!(lu.factor(a));
        check(&lu, a);
        assert_eq!(lu.pivoting_factorisations, 1);
        // Nearby values: refactored over the same pattern and pivots.
        let near: Vec<f64> = val.iter().map(|v| v * 1.01).collect();
        let a2 = Csc { val: &near, ..a };
        assert!(lu.factor(a2));
        assert_eq!(lu.pivoting_factorisations, 1);
        check(&lu, a2);
        // A diagonal grown large makes other pivots preferable: the check fails and the
        // factorisation pivots again, still solving correctly.
        let (_, _, big) = matrix(n, 7, 1e4);
        let a3 = Csc { val: &big, ..a };
        assert!(lu.factor(a3));
        assert_eq!(lu.pivoting_factorisations, 2);
        check(&lu, a3);
    }

    /// The column-by-column solve the flat-pass [`StaticPivotLu::solve`] replaced.
    fn solve_by_columns(lu: &StaticPivotLu, b: &mut [f64]) {
        let n = lu.n;
        let mut y = vec![0.0; n];
        for k in 0..n {
            y[k] = b[lu.pivot_row[k]];
            for q in lu.l_ptr[k]..lu.l_ptr[k + 1] {
                b[lu.l_row[q]] -= lu.l_val[q] * y[k];
            }
        }
        for k in (0..n).rev() {
            y[k] /= lu.diag[k];
            for p in lu.u_ptr[k]..lu.u_ptr[k + 1] {
                y[lu.u_step[p]] -= lu.u_val[p] * y[k];
            }
        }
        for k in 0..n {
            b[lu.col_perm[k]] = y[k];
        }
    }

    /// The flat-pass solve does the column-by-column arithmetic in the same order: equal
    /// results bit for bit.
    #[test]
    fn flat_solve_equals_the_column_by_column_solve_bit_for_bit() {
        let n = 60;
        let order: Vec<usize> = (0..n).map(|k| (k * 7) % n).collect();
        let (col_ptr, row_idx, val) = matrix(n, 11, 1e-2);
        let a = Csc {
            col_ptr: &col_ptr,
            row_idx: &row_idx,
            val: &val,
        };
        let mut lu = StaticPivotLu::new(n, order);
        assert!(lu.factor(a));
        let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.71).cos() - 0.2).collect();
        let (mut fast, mut reference) = (b.clone(), b);
        lu.solve(&mut fast);
        solve_by_columns(&lu, &mut reference);
        for (x, y) in fast.iter().zip(&reference) {
            assert_eq!(x.to_bits(), y.to_bits());
        }
        assert!(
            residual(
                a,
                &fast,
                &(0..n)
                    .map(|i| (i as f64 * 0.71).cos() - 0.2)
                    .collect::<Vec<_>>(),
                false
            ) < 1e-10
        );
    }

    #[test]
    fn singular_matrix_is_refused() {
        // Two equal columns.
        let col_ptr = [0, 2, 4, 5];
        let row_idx = [0, 1, 0, 1, 2];
        let val = [1.0, 2.0, 1.0, 2.0, 3.0];
        let a = Csc {
            col_ptr: &col_ptr,
            row_idx: &row_idx,
            val: &val,
        };
        let mut lu = StaticPivotLu::new(3, vec![0, 1, 2]);
        assert!(!lu.factor(a));
        assert!(!lu.is_factored());
    }
}
