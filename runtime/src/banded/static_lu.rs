//! Sparse LU that keeps its pivot sequence: refactorisation of a matrix with a fixed pattern.
//!
//! Why: an integrator factors Newton matrices `M - h γ J` whose pattern never changes and whose
//! values change little between factorisations. faer's simplicial LU re-discovers the pattern
//! of every column by a depth-first search and re-pivots each time (≈ 90 µs on the 283-unknown
//! flash flowsheet); once a factorisation with partial pivoting has fixed the row order and
//! the patterns of `L` and `U`, a refactorisation is a left-looking elimination over known
//! index lists (the "refactor" of KLU). Each refactored pivot is checked against the largest
//! entry of its column (threshold `PIVOT_THRESHOLD`); a pivot that has become too small makes
//! the refactorisation fail, and the caller factors again, choosing new pivots.
//!
//! Pivot choice (the first factorisation and every re-pivot): for matrices of at most
//! [`MARKOWITZ_LIMIT`] unknowns the pivots, rows and columns together, come from the
//! linearizer's [`Markowitz`] (Markowitz's criterion with threshold pivoting,
//! [`MARKOWITZ_THRESHOLD`], on a dense working copy) instead of partial pivoting in faer's COLAMD
//! column order, which fixes the columns from the pattern alone. On the flash's 291-unknown
//! Newton matrix (789 entries) that gives 1 004 factor entries off the diagonal instead of
//! 1 576, and every refactorisation and every Newton solve walks them (BENCHMARKS.md). Larger
//! matrices keep COLAMD (the caller's `col_perm`) with partial pivoting: the dense working copy
//! (17 n² bytes) is what limits Markowitz.
//!
//! Layout: step `k` eliminates column `col_perm[k]` of `A` with original row `pivot_row[k]`.
//! `U` (by step columns) holds the entries above the diagonal by step index, ascending, and
//! the diagonal separately; `L` (unit lower, by step columns) holds original row indices.

use std::cell::RefCell;

use gmpc_compiler::linearize::{MARKOWITZ_THRESHOLD, Markowitz};

/// Largest matrix (unknowns) whose pivots [`Markowitz`] chooses; larger ones keep partial
/// pivoting in faer's COLAMD order. Its dense working copy takes 17 n² bytes (4.5 MB here), once
/// per simulation: the integrator factors one matrix, the whole DAE (291 unknowns on the flash),
/// where the linearizer's blocks stop at 256.
pub(crate) const MARKOWITZ_LIMIT: usize = 512;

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
    /// The Markowitz pivot choice (matrices up to [`MARKOWITZ_LIMIT`] unknowns); `None`:
    /// partial pivoting in the order `col_perm`.
    markowitz: Option<Box<Markowitz>>,
    /// Whether `col_perm` and `pivot_row` hold a sequence Markowitz chose (a re-pivot starts
    /// from it).
    markowitz_sequence: bool,
    /// Step of each original column (inverse of `col_perm`; Markowitz path).
    col_step: Vec<usize>,
    /// Fill cursor per step column while `U` is converted from Markowitz's rows.
    u_next: Vec<usize>,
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
            markowitz: None,
            markowitz_sequence: false,
            col_step: Vec::new(),
            u_next: Vec::new(),
            pivoting_factorisations: 0,
        }
    }

    /// An LU for n×n matrices whose pivots are chosen by Markowitz with threshold (row and column
    /// orders from the values at each pivoting factorisation); `None` when `n` exceeds
    /// [`MARKOWITZ_LIMIT`]. Sized once: the factors can hold a full triangle each, so no
    /// factorisation allocates.
    pub fn with_markowitz(n: usize) -> Option<Self> {
        if n > MARKOWITZ_LIMIT {
            return None;
        }
        let triangle = n * n.saturating_sub(1) / 2;
        let mut lu = Self::new(n, (0..n).collect());
        lu.markowitz = Some(Box::new(Markowitz::new(n)));
        lu.col_step = vec![0; n];
        lu.u_next = vec![0; n];
        for v in [&mut lu.u_step, &mut lu.l_row] {
            v.reserve(triangle);
        }
        for v in [&mut lu.u_val, &mut lu.l_val] {
            v.reserve(triangle);
        }
        Some(lu)
    }

    /// Entries of `L` and `U` off the diagonal (the fill of the pivot sequence).
    #[cfg(test)]
    pub fn factor_entries(&self) -> usize {
        self.l_row.len() + self.u_step.len()
    }

    /// Factor `a`: refactor with the known pivots when possible, else with partial pivoting.
    /// False if `a` is singular (or has non-finite entries).
    pub fn factor(&mut self, a: Csc<'_>) -> bool {
        self.factored = (self.analysed && self.refactor(a)) || self.factor_pivoting(a);
        self.factored
    }

    /// A factorisation that chooses its pivots and records them with the pattern: on the
    /// Markowitz path, a re-pivot first keeps the Markowitz sequence's column order and its
    /// pivot rows wherever they pass the threshold (threshold partial pivoting, see
    /// [`Self::factor_partial`]); a full Markowitz choice costs about 6 M instructions on the
    /// flash's 291 unknowns, 20 solves' worth, and re-pivots come every few factorisations there
    /// (BENCHMARKS.md). Markowitz runs again only when that fails.
    fn factor_pivoting(&mut self, a: Csc<'_>) -> bool {
        self.pivoting_factorisations += 1;
        self.analysed = false;
        match self.markowitz.take() {
            Some(mut m) => {
                let ok = (self.markowitz_sequence && self.factor_partial(a, true))
                    || self.factor_markowitz(&mut m, a);
                self.markowitz = Some(m);
                ok
            }
            None => self.factor_partial(a, false),
        }
    }

    /// Markowitz with threshold, its pivot sequence and factors taken over. False for a
    /// non-finite matrix, a structurally singular pattern, or a zero or non-finite pivot (what
    /// Markowitz takes when no active entry is usable).
    fn factor_markowitz(&mut self, m: &mut Markowitz, a: Csc<'_>) -> bool {
        if !a.val.iter().all(|v| v.is_finite())
            || m.factorize(a.col_ptr, a.row_idx, a.val, MARKOWITZ_THRESHOLD)
                .is_err()
            || !m.diag.iter().all(|d| d.is_finite() && *d != 0.0)
            || !m.l_val.iter().all(|v| v.is_finite())
        {
            return false;
        }
        for k in 0..self.n {
            let (r, c) = (m.pivot_row[k] as usize, m.pivot_col[k] as usize);
            self.pivot_row[k] = r;
            self.row_step[r] = k;
            self.col_perm[k] = c;
            self.col_step[c] = k;
            self.diag[k] = m.diag[k];
        }
        self.l_ptr.copy_from_slice(&m.l_ptr);
        self.l_row.clear();
        self.l_row.extend(m.l_row.iter().map(|&r| r as usize));
        self.l_val.clear();
        self.l_val.extend_from_slice(&m.l_val);
        self.adopt_u_rows(m);
        self.analysed = true;
        self.markowitz_sequence = true;
        true
    }

    /// Markowitz's `U` by rows (step `i`: its original columns) into step columns, the steps of
    /// each column ascending (the order the refactorisation's updates need).
    fn adopt_u_rows(&mut self, m: &Markowitz) {
        self.u_ptr.fill(0);
        for &c in &m.u_col {
            self.u_ptr[self.col_step[c as usize] + 1] += 1;
        }
        for k in 0..self.n {
            self.u_ptr[k + 1] += self.u_ptr[k];
        }
        self.u_next.copy_from_slice(&self.u_ptr[..self.n]);
        self.u_step.clear();
        self.u_step.resize(m.u_col.len(), 0);
        self.u_val.clear();
        self.u_val.resize(m.u_col.len(), 0.0);
        for i in 0..self.n {
            for t in m.u_ptr[i]..m.u_ptr[i + 1] {
                let slot = &mut self.u_next[self.col_step[m.u_col[t] as usize]];
                self.u_step[*slot] = i;
                self.u_val[*slot] = m.u_val[t];
                *slot += 1;
            }
        }
    }

    /// Left-looking elimination with partial pivoting in the order `col_perm`; records the
    /// pattern and the pivots. With `keep_rows`, step `k` keeps its previous pivot row when that
    /// entry is at least [`MARKOWITZ_THRESHOLD`] times the largest candidate (threshold partial
    /// pivoting), so that a re-pivot changes only the pivots that drifted and the fill of the
    /// previous sequence stays.
    fn factor_partial(&mut self, a: Csc<'_>, keep_rows: bool) -> bool {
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
            let (mut pr, size) = best;
            if pr == UNASSIGNED || size == 0.0 || !size.is_finite() {
                self.clear_work();
                return false;
            }
            let kept = self.pivot_row[k];
            if keep_rows
                && self.mark[kept]
                && self.row_step[kept] == UNASSIGNED
                && self.work[kept].abs() >= MARKOWITZ_THRESHOLD * size
            {
                pr = kept;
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
        to_csc(&dense)
    }

    /// The non-zeros of a dense row-major matrix as CSC arrays (column pointers, rows, values).
    fn to_csc(dense: &[Vec<f64>]) -> (Vec<usize>, Vec<usize>, Vec<f64>) {
        let mut col_ptr = vec![0];
        let (mut row_idx, mut val) = (Vec::new(), Vec::new());
        for j in 0..dense.len() {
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

    /// Both solves have a small normwise backward error `‖A x − b‖ / (‖A‖ ‖x‖ + ‖b‖)`
    /// (max norms; `‖A‖` the largest row or column sum of magnitudes).
    fn check(lu: &StaticPivotLu, a: Csc<'_>) {
        let n = a.col_ptr.len() - 1;
        let (mut row_sums, mut col_sums) = (vec![0.0; n], vec![0.0; n]);
        for (j, sum) in col_sums.iter_mut().enumerate() {
            for p in a.col_ptr[j]..a.col_ptr[j + 1] {
                row_sums[a.row_idx[p]] += a.val[p].abs();
                *sum += a.val[p].abs();
            }
        }
        let max = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let b: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin() + 0.5).collect();
        let mut x = b.clone();
        lu.solve(&mut x);
        let backward = residual(a, &x, &b, false) / (max(&row_sums) * max(&x) + max(&b));
        assert!(backward < 1e-13, "{backward:e}");
        let mut y = b.clone();
        lu.solve_transpose(&mut y);
        let backward = residual(a, &y, &b, true) / (max(&col_sums) * max(&y) + max(&b));
        assert!(backward < 1e-13, "transposed: {backward:e}");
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

    /// The dense `A` (by original rows and columns) that the recorded factors multiply out to,
    /// checking on the way that `L` is below and `U` above the diagonal in step order.
    fn factors_product(lu: &StaticPivotLu) -> Vec<Vec<f64>> {
        let n = lu.n;
        let mut l = vec![vec![0.0; n]; n];
        let mut u = vec![vec![0.0; n]; n];
        for k in 0..n {
            l[k][k] = 1.0;
            u[k][k] = lu.diag[k];
            for q in lu.l_ptr[k]..lu.l_ptr[k + 1] {
                let i = lu.row_step[lu.l_row[q]];
                assert!(i > k && i < n, "L entry of step {k} at step {i}");
                l[i][k] = lu.l_val[q];
            }
            for p in lu.u_ptr[k]..lu.u_ptr[k + 1] {
                let i = lu.u_step[p];
                assert!(i < k, "U entry of step {k} at step {i}");
                u[i][k] = lu.u_val[p];
            }
        }
        let mut a = vec![vec![0.0; n]; n];
        for (r, &pr) in lu.pivot_row.iter().enumerate() {
            for (c, &pc) in lu.col_perm.iter().enumerate() {
                a[pr][pc] = (0..=r.min(c)).map(|k| l[r][k] * u[k][c]).sum();
            }
        }
        a
    }

    /// Largest `|L U − A|` relative to the largest `|A|`.
    fn reproduction_error(lu: &StaticPivotLu, a: Csc<'_>) -> f64 {
        let n = lu.n;
        let mut dense = vec![vec![0.0; n]; n];
        for (j, w) in a.col_ptr.windows(2).enumerate() {
            for p in w[0]..w[1] {
                dense[a.row_idx[p]][j] += a.val[p];
            }
        }
        let scale = a.val.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let product = factors_product(lu);
        let mut worst = 0.0f64;
        for (pr, dr) in product.iter().zip(&dense) {
            for (x, y) in pr.iter().zip(dr) {
                worst = worst.max((x - y).abs());
            }
        }
        worst / scale
    }

    /// A random sparse matrix: a diagonal of random size (small ones need pivoting) and about
    /// `per_row` random off-diagonal entries per row, compressed columns, rows ascending.
    fn random_sparse(n: usize, per_row: usize, seed: u64) -> (Vec<usize>, Vec<usize>, Vec<f64>) {
        let mut state = seed;
        let mut next = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 33) as f64) / ((1u64 << 31) as f64)
        };
        let mut dense = vec![vec![0.0; n]; n];
        for (i, row) in dense.iter_mut().enumerate() {
            row[i] = 10f64.powf(4.0 * next() - 3.0);
            for _ in 0..per_row {
                let j = ((next() * n as f64) as usize).min(n - 1);
                row[j] = 2.0 * next() - 1.0;
            }
        }
        to_csc(&dense)
    }

    /// Markowitz pivots on random sparse matrices: the factors multiply out to `A` (against
    /// the dense matrix), solve both ways, and refactorise nearby values over the same pivots.
    #[test]
    fn markowitz_factors_reproduce_random_sparse_matrices() {
        for (n, per_row, seed) in [(1, 0, 1), (7, 2, 2), (40, 3, 3), (120, 2, 4), (200, 4, 5)] {
            let (col_ptr, row_idx, val) = random_sparse(n, per_row, seed);
            let a = Csc {
                col_ptr: &col_ptr,
                row_idx: &row_idx,
                val: &val,
            };
            let mut lu = StaticPivotLu::with_markowitz(n).unwrap();
            assert!(lu.factor(a), "n {n}");
            let error = reproduction_error(&lu, a);
            assert!(error < 1e-12, "n {n}: {error:e}");
            check(&lu, a);
            let near: Vec<f64> = val
                .iter()
                .enumerate()
                .map(|(p, v)| v * (1.0 + 1e-3 * ((p as f64) * 0.9).sin()))
                .collect();
            let a2 = Csc { val: &near, ..a };
            assert!(lu.factor(a2));
            assert_eq!(lu.pivoting_factorisations, 1, "n {n}: refactorised");
            let error = reproduction_error(&lu, a2);
            assert!(error < 1e-12, "n {n}: refactorised {error:e}");
            check(&lu, a2);
        }
        assert!(StaticPivotLu::with_markowitz(super::MARKOWITZ_LIMIT + 1).is_none());
    }

    /// The first step whose pivot is an entry of `A` untouched by updates (no `U` entries) and
    /// has entries below it: scaling that entry down fails the refactorisation's check.
    fn drift_target(lu: &StaticPivotLu, a: Csc<'_>) -> usize {
        let k = (0..lu.n)
            .find(|&k| lu.u_ptr[k] == lu.u_ptr[k + 1] && lu.l_ptr[k] < lu.l_ptr[k + 1])
            .expect("a step without updates and with multipliers");
        let c = lu.col_perm[k];
        (a.col_ptr[c]..a.col_ptr[c + 1])
            .find(|&p| a.row_idx[p] == lu.pivot_row[k])
            .unwrap()
    }

    /// The column of CSC entry `p`.
    fn row_idx_col(col_ptr: &[usize], p: usize) -> usize {
        col_ptr.partition_point(|&start| start <= p) - 1
    }

    /// A drifted value whose kept pivot fails the check makes the factorisation choose new
    /// pivots (keeping the others where they pass the threshold), and those factors reproduce
    /// the new matrix.
    #[test]
    fn markowitz_repivots_after_a_drifted_value() {
        let n = 60;
        let (col_ptr, row_idx, val) = random_sparse(n, 3, 9);
        let a = Csc {
            col_ptr: &col_ptr,
            row_idx: &row_idx,
            val: &val,
        };
        let mut lu = StaticPivotLu::with_markowitz(n).unwrap();
        assert!(lu.factor(a));
        let p = drift_target(&lu, a);
        let (columns, rows) = (lu.col_perm.clone(), lu.pivot_row.clone());
        let mut drifted = val.clone();
        drifted[p] *= 1e-6;
        let a2 = Csc { val: &drifted, ..a };
        assert!(lu.factor(a2));
        assert_eq!(lu.pivoting_factorisations, 2);
        // The re-pivot kept Markowitz's column order and changed the drifted pivot's row.
        assert_eq!(lu.col_perm, columns);
        let k = columns
            .iter()
            .position(|&c| c == row_idx_col(&col_ptr, p))
            .unwrap();
        assert_ne!(lu.pivot_row[k], rows[k], "the drifted pivot was replaced");
        let error = reproduction_error(&lu, a2);
        assert!(error < 1e-12, "{error:e}");
        check(&lu, a2);
        // The new pivots are kept: the drifted matrix again is a refactorisation.
        assert!(lu.factor(a2));
        assert_eq!(lu.pivoting_factorisations, 2);
    }

    /// A 3×3 matrix whose first two columns are equal (singular), as CSC.
    fn equal_columns() -> Csc<'static> {
        Csc {
            col_ptr: &[0, 2, 4, 5],
            row_idx: &[0, 1, 0, 1, 2],
            val: &[1.0, 2.0, 1.0, 2.0, 3.0],
        }
    }

    /// Singular matrices are refused on the Markowitz path as on the other: equal columns
    /// (a zero pivot), a column without entries (structurally singular), a NaN entry.
    #[test]
    fn markowitz_refuses_singular_and_non_finite_matrices() {
        let a = equal_columns();
        let mut lu = StaticPivotLu::with_markowitz(3).unwrap();
        assert!(!lu.factor(a));
        assert!(!lu.is_factored());
        let empty_column = Csc {
            col_ptr: &[0, 2, 2, 3],
            row_idx: &[0, 1, 2],
            val: &[1.0, 2.0, 3.0],
        };
        assert!(!lu.factor(empty_column));
        let nan = [1.0, 2.0, 3.0, f64::NAN, 3.0];
        assert!(!lu.factor(Csc { val: &nan, ..a }));
        // A regular matrix of the same pattern still factors afterwards.
        let regular = [1.0, 2.0, 3.0, 1.0, 3.0];
        assert!(lu.factor(Csc { val: &regular, ..a }));
        check(&lu, Csc { val: &regular, ..a });
    }

    /// The flash SL-MPC plant's Newton matrix `M − hγ J` (ESDIRK3(4)'s γ, a 0.02 s step) at its
    /// consistent steady state, as the integrator assembles it (hoisted DAE), in compressed
    /// columns.
    fn flash_newton_matrix() -> (Vec<usize>, Vec<usize>, Vec<f64>) {
        use crate::{CompiledDae, InitOptions, InitSpec, InitialSystem, SemiExplicitDae};
        use crate::{hoist_for_run, initialise};
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/flash.gpm");
        let mut lib = gmpc_compiler::Library::new();
        lib.add(path.to_string(), std::fs::read_to_string(path).unwrap());
        let p = gmpc_compiler::compile(&lib, Some("FlashSLMPC")).expect("compiles");
        let hoisted = hoist_for_run(&p.dae, &p.structure, &p.procedure).unwrap();
        let dae = hoisted.as_ref().map_or(&p.dae, |(d, _)| d);
        let model = CompiledDae::new(dae).unwrap();
        let system = InitialSystem::new(&model).unwrap();
        let mut y = model.default_guess();
        let u = model.system().input_values.clone();
        let blocks = system.blocks();
        let spec = InitSpec::fixed(0);
        let options = InitOptions::default();
        initialise(&system, 0.0, &mut y, &u, &spec, blocks.as_deref(), &options).unwrap();
        let pattern = model.jacobian_pattern();
        let mut jac = vec![0.0; pattern.len()];
        model.jacobian_values(0.0, &y, &u, &mut jac);
        let (n, nx) = (y.len(), model.n_differential());
        let h_gamma = 0.02 * 0.435_866_521_508_459;
        let mut columns = vec![Vec::new(); n];
        for (&(i, j), &v) in pattern.iter().zip(&jac) {
            columns[j].push((i, -h_gamma * v + if i == j && i < nx { 1.0 } else { 0.0 }));
        }
        for (i, column) in columns.iter_mut().enumerate().take(nx) {
            if !column.iter().any(|&(r, _)| r == i) {
                column.push((i, 1.0));
            }
        }
        let mut col_ptr = vec![0];
        let (mut row_idx, mut val) = (Vec::new(), Vec::new());
        for mut column in columns {
            column.sort_by_key(|&(r, _)| r);
            row_idx.extend(column.iter().map(|&(r, _)| r));
            val.extend(column.iter().map(|&(_, v)| v));
            col_ptr.push(row_idx.len());
        }
        (col_ptr, row_idx, val)
    }

    /// On the flash Newton matrix the Markowitz factors reproduce `A` and have less fill than
    /// partial pivoting in faer's COLAMD order (the fill is printed: BENCHMARKS.md).
    #[test]
    fn markowitz_on_the_flash_newton_matrix_has_less_fill_than_colamd() {
        use faer::sparse::SymbolicSparseColMatRef;
        use faer::sparse::linalg::lu::factorize_symbolic_lu;
        let (col_ptr, row_idx, val) = flash_newton_matrix();
        let n = col_ptr.len() - 1;
        let a = Csc {
            col_ptr: &col_ptr,
            row_idx: &row_idx,
            val: &val,
        };
        let mut markowitz = StaticPivotLu::with_markowitz(n).unwrap();
        assert!(markowitz.factor(a));
        let error = reproduction_error(&markowitz, a);
        assert!(error < 1e-12, "{error:e}");
        check(&markowitz, a);
        let structure = SymbolicSparseColMatRef::new_checked(n, n, &col_ptr, None, &row_idx);
        let symbolic = factorize_symbolic_lu(structure, Default::default()).unwrap();
        let mut colamd = StaticPivotLu::new(n, symbolic.col_perm().arrays().0.to_vec());
        assert!(colamd.factor(a));
        assert!(reproduction_error(&colamd, a) < 1e-12);
        let (fill_m, fill_c) = (markowitz.factor_entries(), colamd.factor_entries());
        println!(
            "flash Newton matrix: n {n}, {} entries; L + U off the diagonal: Markowitz {} + {} = \
             {fill_m}, COLAMD + partial pivoting {} + {} = {fill_c}",
            row_idx.len(),
            markowitz.l_row.len(),
            markowitz.u_step.len(),
            colamd.l_row.len(),
            colamd.u_step.len()
        );
        assert!(fill_m < fill_c, "{fill_m} vs {fill_c}");
        // Refactorised at a neighbouring step size: same pivots, still reproducing A.
        let near: Vec<f64> = val.iter().map(|v| v * 1.001).collect();
        let a2 = Csc { val: &near, ..a };
        assert!(markowitz.factor(a2));
        assert_eq!(markowitz.pivoting_factorisations, 1);
        assert!(reproduction_error(&markowitz, a2) < 1e-12);
    }

    #[test]
    fn singular_matrix_is_refused() {
        let a = equal_columns();
        let mut lu = StaticPivotLu::new(3, vec![0, 1, 2]);
        assert!(!lu.factor(a));
        assert!(!lu.is_factored());
    }
}
