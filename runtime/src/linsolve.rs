//! A square sparse linear system with a fixed pattern, refactorised in place: the Newton
//! matrix of one initialisation block. Small blocks use a dense LU (less overhead); larger
//! ones faer's sparse LU with the symbolic analysis done once per pattern and the numeric
//! factors and scratch memory kept between factorisations, so refactoring and solving do not
//! allocate after the first factorisation (runtime/tests/init_no_alloc.rs).

use std::cell::RefCell;

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::sparse::linalg::lu::{LuRef, NumericLu, SymbolicLu, factorize_symbolic_lu};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, Par};

/// Block size up to which a dense LU is used.
const DENSE_LIMIT: usize = 48;

pub(crate) enum BlockMatrix {
    Dense {
        n: usize,
        /// Column-major n×n values.
        values: Vec<f64>,
        /// Per pattern entry, the position in `values`.
        slot: Vec<usize>,
        pivots: Vec<usize>,
    },
    Sparse(Box<SparseLu>),
}

/// The CSC matrix of a large block and its faer LU workspace.
pub(crate) struct SparseLu {
    n: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    values: Vec<f64>,
    /// Per pattern entry, the position in `values`.
    slot: Vec<usize>,
    /// `None` when the pattern is structurally singular.
    symbolic: Option<SymbolicLu<usize>>,
    /// The factors of the last [`BlockMatrix::factor`] (storage reused by the next one).
    numeric: NumericLu<usize, f64>,
    factored: bool,
    factor_scratch: MemBuffer,
    solve_scratch: RefCell<MemBuffer>,
}

impl BlockMatrix {
    /// `entries`: local (row, column) of each pattern entry of the block.
    pub fn new(n: usize, entries: &[(usize, usize)]) -> Self {
        if n <= DENSE_LIMIT {
            let slot = entries.iter().map(|&(i, j)| j * n + i).collect();
            return BlockMatrix::Dense {
                n,
                values: vec![0.0; n * n],
                slot,
                pivots: vec![0; n],
            };
        }
        let mut order: Vec<usize> = (0..entries.len()).collect();
        order.sort_by_key(|&k| (entries[k].1, entries[k].0));
        let mut col_ptr = vec![0usize; n + 1];
        let mut row_idx = Vec::with_capacity(entries.len());
        let mut slot = vec![0usize; entries.len()];
        for (pos, &k) in order.iter().enumerate() {
            let (i, j) = entries[k];
            col_ptr[j + 1] += 1;
            row_idx.push(i);
            slot[k] = pos;
        }
        for j in 0..n {
            col_ptr[j + 1] += col_ptr[j];
        }
        let symbolic = factorize_symbolic_lu(
            SymbolicSparseColMatRef::new_checked(n, n, &col_ptr, None, &row_idx),
            Default::default(),
        )
        .ok();
        let (factor_req, solve_req) = match &symbolic {
            Some(s) => (
                s.factorize_numeric_lu_scratch::<f64>(Par::Seq, Default::default()),
                s.solve_in_place_scratch::<f64>(1, Par::Seq),
            ),
            None => (StackReq::EMPTY, StackReq::EMPTY),
        };
        BlockMatrix::Sparse(Box::new(SparseLu {
            n,
            values: vec![0.0; row_idx.len()],
            col_ptr,
            row_idx,
            slot,
            symbolic,
            numeric: NumericLu::new(),
            factored: false,
            factor_scratch: MemBuffer::new(factor_req),
            solve_scratch: RefCell::new(MemBuffer::new(solve_req)),
        }))
    }

    /// Overwrite the values: `value_of(k)` for pattern entry `k`.
    pub fn fill(&mut self, mut value_of: impl FnMut(usize) -> f64) {
        match self {
            BlockMatrix::Dense { values, slot, .. } => {
                values.iter_mut().for_each(|v| *v = 0.0);
                for (k, &s) in slot.iter().enumerate() {
                    values[s] += value_of(k);
                }
            }
            BlockMatrix::Sparse(m) => {
                for (k, &s) in m.slot.iter().enumerate() {
                    m.values[s] = value_of(k);
                }
            }
        }
    }

    /// Solve `A x = rhs` in place. Returns false if A is singular or the result is not finite.
    pub fn solve_in_place(&mut self, rhs: &mut [f64]) -> bool {
        self.factor() && self.solve_factored(rhs)
    }

    /// Factor the values last filled in. False if the matrix is singular; then
    /// [`Self::solve_factored`] fails until a successful factorisation.
    pub fn factor(&mut self) -> bool {
        match self {
            BlockMatrix::Dense {
                n, values, pivots, ..
            } => {
                pivots.resize(*n, 0);
                if dense_lu_in_place(*n, values, pivots) {
                    true
                } else {
                    pivots.clear();
                    false
                }
            }
            BlockMatrix::Sparse(m) => {
                let m = &mut **m;
                m.factored = match &m.symbolic {
                    Some(symbolic) => {
                        let sym = SymbolicSparseColMatRef::new_checked(
                            m.n, m.n, &m.col_ptr, None, &m.row_idx,
                        );
                        symbolic
                            .factorize_numeric_lu(
                                &mut m.numeric,
                                SparseColMatRef::new(sym, &m.values),
                                Par::Seq,
                                MemStack::new(&mut m.factor_scratch),
                                Default::default(),
                            )
                            .is_ok()
                    }
                    None => false,
                };
                m.factored
            }
        }
    }

    /// Solve `A x = rhs` in place with the factors of the last [`Self::factor`] (reused for
    /// any number of right-hand sides). False without factors or if the result is not finite.
    pub fn solve_factored(&self, rhs: &mut [f64]) -> bool {
        match self {
            BlockMatrix::Dense {
                n, values, pivots, ..
            } => {
                if pivots.len() != *n {
                    return false;
                }
                dense_lu_solve(*n, values, pivots, rhs);
            }
            BlockMatrix::Sparse(m) => {
                let Some(symbolic) = m.symbolic.as_ref().filter(|_| m.factored) else {
                    return false;
                };
                let lu = LuRef::new_unchecked(symbolic, &m.numeric);
                let mut scratch = m.solve_scratch.borrow_mut();
                lu.solve_in_place_with_conj(
                    Conj::No,
                    faer::MatMut::from_column_major_slice_mut(rhs, m.n, 1),
                    Par::Seq,
                    MemStack::new(&mut scratch),
                );
            }
        }
        rhs.iter().all(|v| v.is_finite())
    }
}

/// LU with partial pivoting of the column-major n×n `a`, in place (no allocation: the
/// initialisation runs again after every input change). False if a pivot is zero.
fn dense_lu_in_place(n: usize, a: &mut [f64], pivots: &mut [usize]) -> bool {
    for k in 0..n {
        let (mut p, mut best) = (k, a[k * n + k].abs());
        for i in k + 1..n {
            let v = a[k * n + i].abs();
            if v > best {
                p = i;
                best = v;
            }
        }
        pivots[k] = p;
        if best == 0.0 || !best.is_finite() {
            return false;
        }
        if p != k {
            for j in 0..n {
                a.swap(j * n + k, j * n + p);
            }
        }
        let inv = 1.0 / a[k * n + k];
        for i in k + 1..n {
            a[k * n + i] *= inv;
        }
        for j in k + 1..n {
            let akj = a[j * n + k];
            if akj != 0.0 {
                for i in k + 1..n {
                    a[j * n + i] -= a[k * n + i] * akj;
                }
            }
        }
    }
    true
}

/// Solve with the factors of [`dense_lu_in_place`].
fn dense_lu_solve(n: usize, lu: &[f64], pivots: &[usize], b: &mut [f64]) {
    // The row swaps were applied to whole rows (LAPACK style), so all of them go first.
    for (k, &p) in pivots.iter().enumerate().take(n) {
        b.swap(k, p);
    }
    for k in 0..n {
        let bk = b[k];
        for i in k + 1..n {
            b[i] -= lu[k * n + i] * bk;
        }
    }
    for k in (0..n).rev() {
        b[k] /= lu[k * n + k];
        let bk = b[k];
        for i in 0..k {
            b[i] -= lu[k * n + i] * bk;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::BlockMatrix;

    /// A 4×4 matrix that needs row exchanges, through both the dense and the sparse path.
    #[test]
    fn both_paths_solve_a_system_that_needs_pivoting() {
        let a = [
            [0.0, 2.0, 0.0, 1.0],
            [3.0, 0.0, 1.0, 0.0],
            [0.0, 1.0, 0.0, 4.0],
            [1.0, 0.0, 5.0, 0.5],
        ];
        let mut entries = Vec::new();
        let mut values = Vec::new();
        for (i, row) in a.iter().enumerate() {
            for (j, &v) in row.iter().enumerate() {
                if v != 0.0 {
                    entries.push((i, j));
                    values.push(v);
                }
            }
        }
        let x_true = [1.0, -2.0, 0.5, 3.0];
        let b: Vec<f64> = a
            .iter()
            .map(|row| row.iter().zip(&x_true).map(|(r, x)| r * x).sum())
            .collect();
        for dense in [true, false] {
            let mut m = if dense {
                BlockMatrix::new(4, &entries)
            } else {
                // Force the sparse representation by embedding in a big identity block.
                let n = 60;
                let mut e = entries.clone();
                e.extend((4..n).map(|i| (i, i)));
                BlockMatrix::new(n, &e)
            };
            let vals = values.clone();
            m.fill(|k| if k < vals.len() { vals[k] } else { 1.0 });
            let mut x = b.clone();
            if !dense {
                x.resize(60, 0.0);
            }
            assert!(m.solve_in_place(&mut x));
            for i in 0..4 {
                assert!((x[i] - x_true[i]).abs() < 1e-12, "dense {dense}: {x:?}");
            }
        }
    }
}
