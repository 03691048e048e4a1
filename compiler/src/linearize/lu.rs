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
//! here, so the solves are ours too: by rows of `L` and `U` (a row-oriented copy of the factors,
//! values gathered after each factorisation, indices rebuilt only on a re-pivot), four
//! right-hand sides at a time, so that each row's accumulator stays in registers instead of
//! scattering column updates over rows of `nc` entries (the linearizer solves for 11 columns of
//! `S` at once).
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

/// Right-hand sides per group of the solves.
const LANES: usize = 4;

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
    /// Per pivot column, its entries (index into the values) and their pivot rows: the
    /// scatter of the static refactorisation.
    scatter_ptr: Vec<usize>,
    scatter_src: Vec<u32>,
    scatter_pos: Vec<u32>,
    /// `L` and `U` again by rows for the solves (see [`TriangleRows`]).
    l_rows: TriangleRows,
    u_rows: TriangleRows,
    /// Whether the kept orders and patterns may be refactorised over.
    has_pivots: bool,
    /// Dense accumulator of one column (all zero between columns).
    work: Vec<f64>,
    /// One group of [`LANES`] right-hand sides of a solve, by rows.
    solve_work: Vec<[f64; LANES]>,
    /// Per column of a solve's right-hand side, whether it has a non-zero entry, and the
    /// indices of those that do.
    active: Vec<bool>,
    active_cols: Vec<usize>,
    /// The single right-hand side of a one-column solve (the Newton step), in pivot order.
    solve_single: Vec<f64>,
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
        let nnz = row_idx.len();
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
            scatter_ptr: Vec::with_capacity(n + 1),
            scatter_src: Vec::with_capacity(nnz),
            scatter_pos: Vec::with_capacity(nnz),
            l_rows: TriangleRows::default(),
            u_rows: TriangleRows::default(),
            has_pivots: false,
            work: vec![0.0; n],
            solve_work: vec![[0.0; LANES]; n],
            active: Vec::with_capacity(max_rhs),
            active_cols: Vec::with_capacity(max_rhs),
            solve_single: vec![0.0; n],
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
            self.index_scatter();
            self.l_rows.index(self.n, &self.l_ptr, &self.l_idx);
            self.u_rows.index(self.n, &self.u_ptr, &self.u_idx);
        }
        self.l_rows.gather(&self.l_val);
        self.u_rows.gather(&self.u_val);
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
        let (l_idx, l_val) = (&self.l_idx, &mut self.l_val);
        for j in 0..self.n {
            let (a, b) = (self.scatter_ptr[j], self.scatter_ptr[j + 1]);
            for (&p, &i) in self.scatter_src[a..b].iter().zip(&self.scatter_pos[a..b]) {
                x[i as usize] += values[p as usize];
            }
            let (a, b) = (self.u_ptr[j], self.u_ptr[j + 1]);
            for (&k, u) in self.u_idx[a..b].iter().zip(&mut self.u_val[a..b]) {
                let xk = x[k];
                x[k] = 0.0;
                *u = xk;
                if xk != 0.0 {
                    let (c, d) = (self.l_ptr[k], self.l_ptr[k + 1]);
                    for (&i, &l) in l_idx[c..d].iter().zip(&l_val[c..d]) {
                        x[i] -= l * xk;
                    }
                }
            }
            let pivot = x[j];
            x[j] = 0.0;
            let (c, d) = (self.l_ptr[j], self.l_ptr[j + 1]);
            let below = &l_idx[c..d];
            let largest = below.iter().fold(0.0f64, |m, &i| m.max(x[i].abs()));
            // Written so that NaN fails too.
            let kept = pivot != 0.0 && pivot.abs() >= STATIC_PIVOT_THRESHOLD * largest;
            for (l, &i) in l_val[c..d].iter_mut().zip(below) {
                *l = x[i] / pivot;
                x[i] = 0.0;
            }
            if !kept {
                return false;
            }
            self.diag[j] = pivot;
        }
        true
    }

    /// The entries of each pivot column `j` (original column `col_fwd[j]`) with their pivot
    /// rows, for the static refactorisation; redone after each re-pivot (the row order changed).
    fn index_scatter(&mut self) {
        self.scatter_ptr.clear();
        self.scatter_ptr.push(0);
        self.scatter_src.clear();
        self.scatter_pos.clear();
        for &c in &self.col_fwd {
            for p in self.col_ptr[c]..self.col_ptr[c + 1] {
                self.scatter_src.push(p as u32);
                self.scatter_pos
                    .push(self.row_perm_inv[self.row_idx[p]] as u32);
            }
            self.scatter_ptr.push(self.scatter_src.len());
        }
    }

    /// Solves `J X = B` in place for the last successful factorisation: `rhs` holds `B` row-major
    /// (`n` rows of `nc` entries, row `i` = equation `i`) and receives `X` the same way (row `j` =
    /// unknown `j`). Returns false, leaving `rhs` untouched, if there is no factorisation or the
    /// shape is wrong (`rhs.len() != n·nc` or `nc > max_rhs`).
    pub fn solve_rows(&mut self, rhs: &mut [f64], nc: usize) -> bool {
        if !self.factored || rhs.len() != self.n * nc || nc > self.max_rhs {
            return false;
        }
        if nc == 0 {
            return true;
        }
        // P J Q = L U: y = P b, L U w = y, x = Q w. Only the columns with a non-zero entry are
        // solved (a zero column's solution is zero, and it is zero in place already: on the
        // flash the two input columns of S never reach the 112-unknown block), packed four at a
        // time (zero-padded), each group contiguous by rows, so that a row's accumulator stays
        // in registers and each entry of L and U is read once per group; a lone last column
        // takes the one-lane path. The lanes are independent, so the packing changes no bits.
        let mut active = std::mem::take(&mut self.active);
        active.clear();
        active.resize(nc, false);
        for b in rhs.chunks_exact(nc) {
            for (a, &v) in active.iter_mut().zip(b) {
                *a |= v != 0.0;
            }
        }
        let mut cols = std::mem::take(&mut self.active_cols);
        cols.clear();
        cols.extend((0..nc).filter(|&c| active[c]));
        for group in cols.chunks(LANES) {
            match *group {
                [c] => self.solve_single_rhs(rhs, nc, c),
                _ => self.solve_group(rhs, nc, group),
            }
        }
        self.active = active;
        self.active_cols = cols;
        true
    }

    /// Columns `group` (at most [`LANES`]) of the `nc`-column `rhs`, solved as one group.
    fn solve_group(&mut self, rhs: &mut [f64], nc: usize, group: &[usize]) {
        let y = &mut self.solve_work;
        for (v, &r) in y.iter_mut().zip(&self.row_perm) {
            let b = &rhs[r * nc..(r + 1) * nc];
            // Lane by lane: a `copy_from_slice` of 1 to 4 entries is a `memcpy` call.
            *v = std::array::from_fn(|w| group.get(w).map_or(0.0, |&c| b[c]));
        }
        substitute(y, &self.l_rows, &self.u_rows, &self.diag);
        for (v, &col) in y.iter().zip(&self.col_fwd) {
            let x = &mut rhs[col * nc..(col + 1) * nc];
            for (&c, &s) in group.iter().zip(v) {
                x[c] = s;
            }
        }
    }

    /// Column `c` of the `nc`-column `rhs` alone: the row substitution of [`substitute`] on
    /// plain `f64`s, so that a Newton step (one column) or a lone last column of a multi-column
    /// solve does not carry three zero lanes of a group through `L` and `U` (on the flash's
    /// 112-unknown block that is three quarters of the Newton step's solve).
    fn solve_single_rhs(&mut self, rhs: &mut [f64], nc: usize, c: usize) {
        let y = &mut self.solve_single;
        for (v, &r) in y.iter_mut().zip(&self.row_perm) {
            *v = rhs[r * nc + c];
        }
        substitute_single(y, &self.l_rows, &self.u_rows, &self.diag);
        for (&v, &col) in y.iter().zip(&self.col_fwd) {
            rhs[col * nc + c] = v;
        }
    }
}

/// A strictly triangular factor by rows (CSR over pivot positions), for row-oriented
/// substitution: the values are gathered from the column-oriented factor after each
/// factorisation, the index only when the pattern changes (a re-pivot). Its vectors keep the
/// largest capacity seen, like the factor's own.
#[derive(Debug, Default)]
struct TriangleRows {
    ptr: Vec<usize>,
    col: Vec<u32>,
    /// Index of each entry in the column-oriented values.
    src: Vec<u32>,
    val: Vec<f64>,
    /// Fill cursor of each row while indexing.
    next: Vec<usize>,
}

impl TriangleRows {
    /// Re-indexes from the CSC pattern (`ptr`, `idx`) of an `n × n` factor (counting sort by
    /// row; within a row the columns ascend).
    fn index(&mut self, n: usize, ptr: &[usize], idx: &[usize]) {
        let nnz = idx.len();
        self.ptr.clear();
        self.ptr.resize(n + 1, 0);
        for &r in idx {
            self.ptr[r + 1] += 1;
        }
        for i in 0..n {
            self.ptr[i + 1] += self.ptr[i];
        }
        self.col.clear();
        self.col.resize(nnz, 0);
        self.src.clear();
        self.src.resize(nnz, 0);
        self.val.clear();
        self.val.resize(nnz, 0.0);
        self.next.clear();
        self.next.extend_from_slice(&self.ptr[..n]);
        for j in 0..n {
            for (q, &r) in (ptr[j]..ptr[j + 1]).zip(&idx[ptr[j]..ptr[j + 1]]) {
                let t = &mut self.next[r];
                self.col[*t] = j as u32;
                self.src[*t] = q as u32;
                *t += 1;
            }
        }
    }

    fn gather(&mut self, values: &[f64]) {
        for (v, &q) in self.val.iter_mut().zip(&self.src) {
            *v = values[q as usize];
        }
    }
}

/// `L U w = y` in place for one group of [`LANES`] right-hand sides (`y[i]` = row `i`):
/// forward by rows of `L` (unit diagonal), backward by rows of `U`.
fn substitute(y: &mut [[f64; LANES]], l: &TriangleRows, u: &TriangleRows, diag: &[f64]) {
    for i in 0..y.len() {
        let (a, b) = (l.ptr[i], l.ptr[i + 1]);
        let mut acc = y[i];
        for (&k, &v) in l.col[a..b].iter().zip(&l.val[a..b]) {
            let yk = y[k as usize];
            for w in 0..LANES {
                acc[w] -= v * yk[w];
            }
        }
        y[i] = acc;
    }
    for i in (0..y.len()).rev() {
        let (a, b) = (u.ptr[i], u.ptr[i + 1]);
        let mut acc = y[i];
        for (&j, &v) in u.col[a..b].iter().zip(&u.val[a..b]) {
            let yj = y[j as usize];
            for w in 0..LANES {
                acc[w] -= v * yj[w];
            }
        }
        let inv = 1.0 / diag[i];
        for a in &mut acc {
            *a *= inv;
        }
        y[i] = acc;
    }
}

/// [`substitute`] for a single right-hand side.
fn substitute_single(y: &mut [f64], l: &TriangleRows, u: &TriangleRows, diag: &[f64]) {
    for i in 0..y.len() {
        let (a, b) = (l.ptr[i], l.ptr[i + 1]);
        let mut acc = y[i];
        for (&k, &v) in l.col[a..b].iter().zip(&l.val[a..b]) {
            acc -= v * y[k as usize];
        }
        y[i] = acc;
    }
    for i in (0..y.len()).rev() {
        let (a, b) = (u.ptr[i], u.ptr[i + 1]);
        let mut acc = y[i];
        for (&j, &v) in u.col[a..b].iter().zip(&u.val[a..b]) {
            acc -= v * y[j as usize];
        }
        // The inverse times, as in the grouped solve: both give the same bits.
        y[i] = acc * (1.0 / diag[i]);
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

    /// A 12×12 sparse pattern (diagonal, a band and a few far entries) and values on it that
    /// vary with `seed`; `swap` makes the diagonal tiny so that the kept pivots fail.
    fn sparse_case(
        seed: f64,
        swap: bool,
    ) -> (Vec<usize>, Vec<u32>, Vec<f64>, nalgebra::DMatrix<f64>) {
        let n = 12;
        let dense = nalgebra::DMatrix::from_fn(n, n, |i, j| {
            let on = i == j || i.abs_diff(j) == 1 || (i * 7 + j * 3) % 11 == 0;
            if !on {
                return 0.0;
            }
            let v = ((i * 13 + j * 5) as f64 * 0.37 + seed).sin();
            if i == j {
                if swap { 1e-6 * v } else { 4.0 + v }
            } else {
                v
            }
        });
        let (mut ptr, mut idx, mut val) = (vec![0], Vec::new(), Vec::new());
        for j in 0..n {
            for i in 0..n {
                let on = i == j || i.abs_diff(j) == 1 || (i * 7 + j * 3) % 11 == 0;
                if on {
                    idx.push(i as u32);
                    val.push(dense[(i, j)]);
                }
            }
            ptr.push(idx.len());
        }
        (ptr, idx, val, dense)
    }

    #[test]
    fn grouped_row_solves_match_a_dense_lu_through_static_and_repivoted_factorisations() {
        let (ptr, idx, _, _) = sparse_case(0.0, false);
        let mut lu = PreparedLu::new(12, &ptr, &idx, 9).unwrap();
        // Pivoting, static over the kept pivots, forced re-pivot, static again.
        let cases = [
            (0.0, false, 1),
            (0.3, false, 1),
            (0.5, true, 2),
            (0.6, true, 2),
        ];
        for (seed, swap, repivots) in cases {
            let (_, _, val, dense) = sparse_case(seed, swap);
            lu.factorize(&val, 1e-13).unwrap();
            assert_eq!(lu.repivots(), repivots, "seed {seed}");
            let dense_lu = dense.clone().lu();
            // 1, 5 and 9 right-hand sides: one group, a full and a partial group, and more.
            for nc in [1, 5, 9] {
                let b =
                    nalgebra::DMatrix::from_fn(12, nc, |i, c| (i as f64 - 2.0 * c as f64).cos());
                let want = dense_lu.solve(&b).unwrap();
                let mut rhs: Vec<f64> = (0..12)
                    .flat_map(|i| (0..nc).map(move |c| (i, c)))
                    .map(|(i, c)| b[(i, c)])
                    .collect();
                assert!(lu.solve_rows(&mut rhs, nc));
                let scale = want.amax();
                for i in 0..12 {
                    for c in 0..nc {
                        let d = (rhs[i * nc + c] - want[(i, c)]).abs();
                        assert!(
                            d <= 1e-12 * scale,
                            "seed {seed}, nc {nc}: ({i}, {c}) off by {d:e}"
                        );
                    }
                }
            }
        }
        let mut too_many = vec![0.0; 12 * 10];
        assert!(
            !lu.solve_rows(&mut too_many, 10),
            "more right-hand sides than prepared"
        );
    }

    #[test]
    fn a_single_right_hand_side_gives_the_bits_of_its_column_in_a_group() {
        let (ptr, idx, _, _) = sparse_case(0.0, false);
        let mut lu = PreparedLu::new(12, &ptr, &idx, 5).unwrap();
        for (seed, swap) in [(0.2, false), (0.7, true)] {
            let (_, _, val, dense) = sparse_case(seed, swap);
            lu.factorize(&val, 1e-13).unwrap();
            let b = |i: usize, c: usize| (1.0 + i as f64 * 0.3 + c as f64).sin();
            let mut grouped: Vec<f64> =
                (0..12).flat_map(|i| (0..5).map(move |c| b(i, c))).collect();
            assert!(lu.solve_rows(&mut grouped, 5));
            let want = dense
                .lu()
                .solve(&nalgebra::DMatrix::from_fn(12, 1, |i, _| b(i, 2)));
            let want = want.unwrap();
            let mut single: Vec<f64> = (0..12).map(|i| b(i, 2)).collect();
            assert!(lu.solve_rows(&mut single, 1));
            for i in 0..12 {
                assert_eq!(single[i].to_bits(), grouped[i * 5 + 2].to_bits(), "row {i}");
                let d = (single[i] - want[i]).abs();
                assert!(
                    d <= 1e-12 * want.amax(),
                    "seed {seed}: row {i} off by {d:e}"
                );
            }
        }
    }

    #[test]
    fn zero_columns_are_skipped_and_the_rest_packed_without_changing_the_solution() {
        let (ptr, idx, val, dense) = sparse_case(0.4, false);
        let mut lu = PreparedLu::new(12, &ptr, &idx, 9).unwrap();
        lu.factorize(&val, 1e-13).unwrap();
        let dense_lu = dense.lu();
        // 9 columns, 2 zero: groups of 4 and 3; 6 columns, 1 zero: a group of 4 and a lone one.
        for (nc, zero) in [(9, vec![1, 6]), (6, vec![0]), (3, vec![0, 1, 2])] {
            let b = nalgebra::DMatrix::from_fn(12, nc, |i, c| {
                if zero.contains(&c) {
                    0.0
                } else {
                    (0.7 * i as f64 + c as f64).sin()
                }
            });
            let want = dense_lu.solve(&b).unwrap();
            let mut rhs: Vec<f64> = (0..12)
                .flat_map(|i| (0..nc).map(move |c| (i, c)))
                .map(|(i, c)| b[(i, c)])
                .collect();
            assert!(lu.solve_rows(&mut rhs, nc));
            for i in 0..12 {
                for c in 0..nc {
                    let got = rhs[i * nc + c];
                    if zero.contains(&c) {
                        assert_eq!(got, 0.0, "nc {nc}: zero column {c} stays zero");
                    }
                    let d = (got - want[(i, c)]).abs();
                    assert!(
                        d <= 1e-12 * want.amax().max(1.0),
                        "nc {nc}: ({i}, {c}) off by {d:e}"
                    );
                }
            }
        }
    }
}
