//! The prepared sparse LU of one diagonal block of the Newton matrix `J = [F_x'  F_z]` (see
//! `block_lu.rs`), refactorised without allocation.
//!
//! Why not faer's high-level `Lu`: its numeric refactorisation allocates a fresh factor every call
//! and hides the pivots, and a linearisation at every MPC sample must do neither. Pivots are
//! chosen in one of two ways ([`Pivoting`]). A block of at most
//! [`DENSE_PIVOTING_LIMIT`](super::markowitz::DENSE_PIVOTING_LIMIT) unknowns (the flash's
//! 112-unknown drum block) takes Markowitz's criterion with threshold pivoting on a dense working
//! copy (`markowitz.rs`): row and column order chosen together from the values, about half the
//! fill of faer's COLAMD order with partial pivoting on the flash (733 against 1 424 factor
//! entries off the diagonal, for 380 in the block), which every static refactorisation and solve
//! then pays for. A larger block keeps faer's pieces apart: the fill-reducing column order
//! (COLAMD, through faer's symbolic LU) is computed once in [`PreparedLu::new`]; a re-pivot runs
//! faer's simplicial left-looking LU with partial pivoting into factor buffers owned here, with
//! scratch space from one pre-sized [`MemBuffer`]. Owning the factors also exposes the diagonal of
//! `U`, so a numerically singular `J` is reported with the pivot that failed (equation and
//! unknown), not discovered later as NaNs.
//!
//! Static pivots: after one factorisation that chose its pivots, the row and column orders
//! and the structural patterns of `L` and `U` are kept, and later factorisations are a purely
//! numeric left-looking sweep over those patterns (no reach computation, no pivot search): column
//! `j` of `P J Q` is scattered, updated by the columns of `L` its `U` pattern names in ascending
//! order, and accepted if its pivot is at least [`STATIC_PIVOT_THRESHOLD`] times the largest
//! entry below it (threshold partial pivoting). A column that fails sends the whole factorisation
//! back to choosing pivots, whose new orders are kept from then on (the runtime's
//! `StaticPivotLu` does the same for the integrator's matrix). The factors live in buffers owned
//! here, so the solves are ours too: by rows of `L` and `U` (a row-oriented copy of the factors,
//! values gathered after each factorisation, indices rebuilt only on a re-pivot), four
//! right-hand sides at a time, so that each row's accumulator stays in registers instead of
//! scattering column updates over rows of `nc` entries (the linearizer solves for 11 columns of
//! `S` at once).
//!
//! Allocation: on the Markowitz path every buffer is sized in `new` for a full triangle, so no
//! factorisation allocates. On faer's, faer grows the factor buffers only when a factorisation produces more fill than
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

use super::markowitz::{DENSE_PIVOTING_LIMIT, MARKOWITZ_THRESHOLD, Markowitz};

/// A kept pivot must be at least this fraction of the largest entry below it in its column.
const STATIC_PIVOT_THRESHOLD: f64 = 0.1;

/// Most right-hand sides packed into one pass over the factors (a row of the packed work is
/// `[f64; W]` with `W` = 4, 8, 12 or 16, the smallest that holds the batch).
const MAX_PACK: usize = 16;

/// The packed width for a batch of `m` columns (`2 ≤ m ≤ MAX_PACK`).
fn pack_width(m: usize) -> usize {
    m.div_ceil(4).max(1) * 4
}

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

/// How pivots are chosen when the kept ones fail (or at the first factorisation).
enum Pivoting {
    /// Markowitz with threshold on a dense working copy (blocks up to
    /// [`DENSE_PIVOTING_LIMIT`] unknowns; see `markowitz.rs`).
    Markowitz(Box<Markowitz>),
    /// faer's simplicial LU with partial pivoting over a COLAMD column order fixed in `new`.
    Faer(Box<FaerPivoting>),
}

/// faer's pieces of [`Pivoting::Faer`].
struct FaerPivoting {
    symbolic: SymbolicLu<usize>,
    factor: simplicial::SimplicialLu<usize, f64>,
    buffer: MemBuffer,
}

/// Which pivoting a [`PreparedLu`] uses (tests choose; `new` decides by size).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum PivotChoice {
    Markowitz,
    Faer,
}

/// Sparse LU of a fixed square pattern, prepared once and refactorised in place.
pub(crate) struct PreparedLu {
    n: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    pivoting: Pivoting,
    row_perm: Vec<usize>,
    row_perm_inv: Vec<usize>,
    /// Largest |J_ij| of each original column at the last factorisation.
    col_scale: Vec<f64>,
    max_rhs: usize,
    factored: bool,
    /// Column order (position → original column): faer's COLAMD order, or the Markowitz pivot
    /// sequence of the last re-pivot.
    col_fwd: Vec<usize>,
    /// Original column → position (Markowitz path).
    col_pos: Vec<usize>,
    /// Fill cursor per column while converting the Markowitz `U` to CSC.
    u_next: Vec<usize>,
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
    /// The packed right-hand sides of a multi-column solve: `n` rows of `W` entries.
    packed: Vec<f64>,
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
            .field("nnz_l", &self.l_idx.len())
            .field("nnz_u", &self.u_idx.len())
            .field("factored", &self.factored)
            .finish_non_exhaustive()
    }
}

impl FaerPivoting {
    /// faer's symbolic LU (COLAMD column order) of the pattern and its scratch space.
    fn new(n: usize, col_ptr: &[usize], row_idx: &[usize], max_rhs: usize) -> Option<Self> {
        let pattern = SymbolicSparseColMatRef::new_checked(n, n, col_ptr, None, row_idx);
        let params = LuSymbolicParams {
            supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SIMPLICIAL,
            ..Default::default()
        };
        let symbolic = factorize_symbolic_lu(pattern, params).ok()?;
        let req = StackReq::any_of(&[
            simplicial::factorize_simplicial_numeric_lu_scratch::<usize, f64>(n, n),
            simplicial::solve_in_place_scratch::<usize, f64>(n, max_rhs, Par::Seq),
        ]);
        Some(FaerPivoting {
            symbolic,
            factor: simplicial::SimplicialLu::new(),
            buffer: MemBuffer::new(req),
        })
    }
}

impl PreparedLu {
    /// Prepares the LU of the `n × n` CSC pattern (`col_ptr`, sorted `row_idx`) for right-hand
    /// sides of up to `max_rhs` columns. The pattern must have a perfect structural matching
    /// (checked by the caller); returns `None` if faer's symbolic analysis fails.
    pub fn new(n: usize, col_ptr: &[usize], row_idx: &[u32], max_rhs: usize) -> Option<Self> {
        let choice = if n <= DENSE_PIVOTING_LIMIT {
            PivotChoice::Markowitz
        } else {
            PivotChoice::Faer
        };
        Self::with_pivoting(n, col_ptr, row_idx, max_rhs, choice)
    }

    /// [`PreparedLu::new`] with the pivoting given instead of chosen by size (Markowitz needs
    /// `n ≤ DENSE_PIVOTING_LIMIT`: None above).
    pub fn with_pivoting(
        n: usize,
        col_ptr: &[usize],
        row_idx: &[u32],
        max_rhs: usize,
        choice: PivotChoice,
    ) -> Option<Self> {
        let row_idx: Vec<usize> = row_idx.iter().map(|&r| r as usize).collect();
        let nnz = row_idx.len();
        let col_ptr = col_ptr.to_vec();
        let max_rhs = max_rhs.max(1);
        let (pivoting, col_fwd) = match choice {
            PivotChoice::Markowitz if n <= DENSE_PIVOTING_LIMIT => (
                Pivoting::Markowitz(Box::new(Markowitz::new(n))),
                (0..n).collect(),
            ),
            PivotChoice::Markowitz => return None,
            PivotChoice::Faer => {
                let faer = FaerPivoting::new(n, &col_ptr, &row_idx, max_rhs)?;
                let col_fwd = faer.symbolic.col_perm().arrays().0.to_vec();
                (Pivoting::Faer(Box::new(faer)), col_fwd)
            }
        };
        // The Markowitz factors can hold a full triangle each, so they never outgrow these.
        let triangle = match pivoting {
            Pivoting::Markowitz(_) => n * n.saturating_sub(1) / 2,
            Pivoting::Faer(_) => 0,
        };
        let mut lu = PreparedLu {
            n,
            col_ptr,
            row_idx,
            pivoting,
            row_perm: vec![0; n],
            row_perm_inv: vec![0; n],
            col_scale: vec![0.0; n],
            max_rhs,
            factored: false,
            col_fwd,
            col_pos: vec![0; n],
            u_next: vec![0; n],
            l_ptr: vec![0; n + 1],
            l_idx: Vec::with_capacity(triangle),
            l_val: Vec::with_capacity(triangle),
            u_ptr: vec![0; n + 1],
            u_idx: Vec::with_capacity(triangle),
            u_val: Vec::with_capacity(triangle),
            diag: vec![0.0; n],
            scatter_ptr: Vec::with_capacity(n + 1),
            scatter_src: Vec::with_capacity(nnz),
            scatter_pos: Vec::with_capacity(nnz),
            l_rows: TriangleRows::with_capacity(n, triangle),
            u_rows: TriangleRows::with_capacity(n, triangle),
            has_pivots: false,
            work: vec![0.0; n],
            packed: vec![0.0; n * pack_width(max_rhs.min(MAX_PACK))],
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

    /// Unknowns, entries of the pattern, and entries of `L` and `U` off the diagonal at the last
    /// factorisation.
    pub fn sizes(&self) -> (usize, usize, usize) {
        (
            self.n,
            self.row_idx.len(),
            self.l_idx.len() + self.u_idx.len(),
        )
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
            match self.pivoting {
                Pivoting::Markowitz(_) => self.factorize_markowitz(values)?,
                Pivoting::Faer(_) => self.factorize_pivoting(values)?,
            }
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

    /// Markowitz with threshold (`markowitz.rs`); keeps its pivot sequence as the row and
    /// column orders and its factors in pivot positions.
    fn factorize_markowitz(&mut self, values: &[f64]) -> Result<(), FailedPivot> {
        self.has_pivots = false;
        self.repivots += 1;
        let Pivoting::Markowitz(m) = &mut self.pivoting else {
            unreachable!("called for the Markowitz path only")
        };
        m.factorize(&self.col_ptr, &self.row_idx, values, MARKOWITZ_THRESHOLD)
            .map_err(|col| FailedPivot {
                row: None,
                col,
                relative_pivot: 0.0,
            })?;
        for k in 0..self.n {
            let (r, c) = (m.pivot_row[k] as usize, m.pivot_col[k] as usize);
            self.row_perm[k] = r;
            self.row_perm_inv[r] = k;
            self.col_fwd[k] = c;
            self.col_pos[c] = k;
            self.diag[k] = m.diag[k];
        }
        self.l_idx.clear();
        self.l_idx
            .extend(m.l_row.iter().map(|&r| self.row_perm_inv[r as usize]));
        self.l_val.clear();
        self.l_val.extend_from_slice(&m.l_val);
        self.l_ptr.copy_from_slice(&m.l_ptr);
        // U by rows (step k: its columns) to CSC over positions; k ascends, so do the rows
        // within each column.
        self.u_ptr.fill(0);
        for &c in &m.u_col {
            self.u_ptr[self.col_pos[c as usize] + 1] += 1;
        }
        for j in 0..self.n {
            self.u_ptr[j + 1] += self.u_ptr[j];
        }
        self.u_next.copy_from_slice(&self.u_ptr[..self.n]);
        self.u_idx.clear();
        self.u_idx.resize(m.u_col.len(), 0);
        self.u_val.clear();
        self.u_val.resize(m.u_col.len(), 0.0);
        for k in 0..self.n {
            for t in m.u_ptr[k]..m.u_ptr[k + 1] {
                let slot = &mut self.u_next[self.col_pos[m.u_col[t] as usize]];
                self.u_idx[*slot] = k;
                self.u_val[*slot] = m.u_val[t];
                *slot += 1;
            }
        }
        self.has_pivots = true;
        Ok(())
    }

    /// faer's left-looking LU with partial pivoting; keeps its orders and copies its factors.
    fn factorize_pivoting(&mut self, values: &[f64]) -> Result<(), FailedPivot> {
        self.has_pivots = false;
        self.repivots += 1;
        let Pivoting::Faer(faer) = &mut self.pivoting else {
            unreachable!("called for the faer path only")
        };
        let structure = SymbolicSparseColMatRef::new_checked(
            self.n,
            self.n,
            &self.col_ptr,
            None,
            &self.row_idx,
        );
        let a = SparseColMatRef::new(structure, values);
        let stack = MemStack::new(&mut faer.buffer);
        let col_perm = faer.symbolic.col_perm();
        let result = simplicial::factorize_simplicial_numeric_lu(
            &mut self.row_perm,
            &mut self.row_perm_inv,
            &mut faer.factor,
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
        let l = faer.factor.l_factor_unsorted();
        let u = faer.factor.u_factor_unsorted();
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
        // Only the columns with a non-zero entry are solved (a zero column's solution is zero,
        // and it is zero in place already).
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
        self.solve_columns(rhs, nc, &cols);
        self.active = active;
        self.active_cols = cols;
        true
    }

    /// [`PreparedLu::solve_rows`] for the columns `cols` of `rhs` only, named by the caller
    /// (who knows that the others are zero, so their solution is zero in place: no scan of
    /// `rhs` for them). Returns false, leaving `rhs` untouched, under the conditions of
    /// `solve_rows` or if a column is out of range.
    pub fn solve_rows_columns(&mut self, rhs: &mut [f64], nc: usize, cols: &[usize]) -> bool {
        if !self.factored || rhs.len() != self.n * nc || nc > self.max_rhs {
            return false;
        }
        if cols.iter().any(|&c| c >= nc) {
            return false;
        }
        self.solve_columns(rhs, nc, cols);
        true
    }

    /// `P J Q = L U`: y = P b, L U w = y, x = Q w for the columns `cols` of `rhs`, packed up to
    /// [`MAX_PACK`] at a time into rows of a width that is a multiple of four (zero-padded),
    /// contiguous by rows, so that a row's accumulators stay in registers and each entry of L
    /// and U is read once per batch; a lone column takes the one-lane path. The lanes are
    /// independent, so the packing changes no bits.
    fn solve_columns(&mut self, rhs: &mut [f64], nc: usize, cols: &[usize]) {
        for batch in cols.chunks(MAX_PACK) {
            match pack_width(batch.len()) {
                _ if batch.len() == 1 => self.solve_single_rhs(rhs, nc, batch[0]),
                4 => self.solve_packed::<4>(rhs, nc, batch),
                8 => self.solve_packed::<8>(rhs, nc, batch),
                12 => self.solve_packed::<12>(rhs, nc, batch),
                _ => self.solve_packed::<MAX_PACK>(rhs, nc, batch),
            }
        }
    }

    /// Columns `batch` (at most `W`) of the `nc`-column `rhs`, solved as one packed group.
    fn solve_packed<const W: usize>(&mut self, rhs: &mut [f64], nc: usize, batch: &[usize]) {
        let (y, _) = self.packed.as_chunks_mut::<W>();
        let y = &mut y[..self.n];
        for (v, &r) in y.iter_mut().zip(&self.row_perm) {
            let b = &rhs[r * nc..(r + 1) * nc];
            *v = [0.0; W];
            for (x, &c) in v.iter_mut().zip(batch) {
                *x = b[c];
            }
        }
        substitute(y, &self.l_rows, &self.u_rows, &self.diag);
        for (v, &col) in y.iter().zip(&self.col_fwd) {
            let x = &mut rhs[col * nc..(col + 1) * nc];
            for (&c, &s) in batch.iter().zip(v) {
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
    /// Room for an `n × n` factor of up to `nnz` entries.
    fn with_capacity(n: usize, nnz: usize) -> Self {
        TriangleRows {
            ptr: Vec::with_capacity(n + 1),
            col: Vec::with_capacity(nnz),
            src: Vec::with_capacity(nnz),
            val: Vec::with_capacity(nnz),
            next: Vec::with_capacity(n),
        }
    }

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

/// `L U w = y` in place for one packed group of `W` right-hand sides (`y[i]` = row `i`):
/// forward by rows of `L` (unit diagonal), backward by rows of `U`.
fn substitute<const W: usize>(
    y: &mut [[f64; W]],
    l: &TriangleRows,
    u: &TriangleRows,
    diag: &[f64],
) {
    for i in 0..y.len() {
        let (a, b) = (l.ptr[i], l.ptr[i + 1]);
        let mut acc = y[i];
        for (&k, &v) in l.col[a..b].iter().zip(&l.val[a..b]) {
            let yk = y[k as usize];
            for w in 0..W {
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
            for w in 0..W {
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
    use super::{PivotChoice, PreparedLu};

    const BOTH: [PivotChoice; 2] = [PivotChoice::Markowitz, PivotChoice::Faer];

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
        for choice in BOTH {
            keeps_pivots_until_the_threshold_fails(choice);
        }
    }

    fn keeps_pivots_until_the_threshold_fails(choice: PivotChoice) {
        let mut lu = PreparedLu::with_pivoting(2, &[0, 2, 4], &[0, 1, 0, 1], 1, choice).unwrap();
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
        for choice in BOTH {
            grouped_row_solves_match_a_dense_lu(choice);
        }
    }

    fn grouped_row_solves_match_a_dense_lu(choice: PivotChoice) {
        let (ptr, idx, _, _) = sparse_case(0.0, false);
        let mut lu = PreparedLu::with_pivoting(12, &ptr, &idx, 9, choice).unwrap();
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
            assert_eq!(lu.repivots(), repivots, "{choice:?}, seed {seed}");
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
                            "{choice:?}, seed {seed}, nc {nc}: ({i}, {c}) off by {d:e}"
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

    /// An arrowhead (dense first row and column, diagonal otherwise) of 40 unknowns: the
    /// Markowitz path factorises it without fill, and both paths solve it as a dense LU does.
    #[test]
    fn markowitz_pivots_factorise_an_arrowhead_without_fill() {
        let n = 40;
        let dense = nalgebra::DMatrix::from_fn(n, n, |i, j| match (i, j) {
            _ if i == j => 2.0 + (i as f64 * 0.3).sin(),
            (0, _) | (_, 0) => 0.5 + 0.01 * (i + j) as f64,
            _ => 0.0,
        });
        let (mut ptr, mut idx, mut val) = (vec![0], Vec::new(), Vec::new());
        for j in 0..n {
            for i in 0..n {
                if dense[(i, j)] != 0.0 {
                    idx.push(i as u32);
                    val.push(dense[(i, j)]);
                }
            }
            ptr.push(idx.len());
        }
        let b = nalgebra::DMatrix::from_fn(n, 1, |i, _| (i as f64 * 0.7).cos());
        let want = dense.clone().lu().solve(&b).unwrap();
        for choice in BOTH {
            let mut lu = PreparedLu::with_pivoting(n, &ptr, &idx, 1, choice).unwrap();
            lu.factorize(&val, 1e-13).unwrap();
            if choice == PivotChoice::Markowitz {
                assert_eq!(lu.l_idx.len() + lu.u_idx.len(), idx.len() - n, "no fill");
            }
            let mut x: Vec<f64> = b.iter().copied().collect();
            assert!(lu.solve_rows(&mut x, 1));
            for i in 0..n {
                let d = (x[i] - want[i]).abs();
                assert!(d <= 1e-12 * want.amax(), "{choice:?}: row {i} off by {d:e}");
            }
        }
        let big = super::DENSE_PIVOTING_LIMIT + 1;
        let diagonal: Vec<usize> = (0..=big).collect();
        let rows: Vec<u32> = (0..big as u32).collect();
        assert!(
            PreparedLu::with_pivoting(big, &diagonal, &rows, 1, PivotChoice::Markowitz).is_none(),
            "no dense working copy above the limit"
        );
        let lu = PreparedLu::new(big, &diagonal, &rows, 1).unwrap();
        assert!(matches!(lu.pivoting, super::Pivoting::Faer(_)));
    }

    /// The packed solve of named columns: every width (4, 8, 12, 16) and more than one batch,
    /// each column to a dense LU and bit for bit as its own one-column solve; the columns not
    /// named are left as they were.
    #[test]
    fn named_columns_are_solved_packed_and_the_rest_left_alone() {
        let (ptr, idx, val, dense) = sparse_case(0.45, false);
        let nc = 37;
        let mut lu = PreparedLu::new(12, &ptr, &idx, nc).unwrap();
        lu.factorize(&val, 1e-13).unwrap();
        let dense_lu = dense.lu();
        let b = |i: usize, c: usize| (0.3 * i as f64 - 0.11 * c as f64).sin();
        for m in [2, 4, 5, 9, 12, 13, 16, 17, 37] {
            // m columns in a scattered order.
            let cols: Vec<usize> = (0..m).map(|k| (k * 7 + 3) % nc).collect();
            let mut rhs: Vec<f64> = (0..12)
                .flat_map(|i| (0..nc).map(move |c| (i, c)))
                .map(|(i, c)| if cols.contains(&c) { b(i, c) } else { 99.0 })
                .collect();
            assert!(lu.solve_rows_columns(&mut rhs, nc, &cols));
            for c in 0..nc {
                if !cols.contains(&c) {
                    assert!(
                        (0..12).all(|i| rhs[i * nc + c] == 99.0),
                        "m {m}: column {c}"
                    );
                    continue;
                }
                let want = dense_lu
                    .solve(&nalgebra::DMatrix::from_fn(12, 1, |i, _| b(i, c)))
                    .unwrap();
                let mut single: Vec<f64> = (0..12).map(|i| b(i, c)).collect();
                assert!(lu.solve_rows(&mut single, 1));
                for i in 0..12 {
                    let got = rhs[i * nc + c];
                    assert_eq!(got.to_bits(), single[i].to_bits(), "m {m}: ({i}, {c})");
                    let d = (got - want[i]).abs();
                    assert!(d <= 1e-12 * want.amax(), "m {m}: ({i}, {c}) off by {d:e}");
                }
            }
        }
        let mut rhs = vec![0.0; 12 * nc];
        assert!(
            !lu.solve_rows_columns(&mut rhs, nc, &[nc]),
            "column out of range"
        );
    }
}
