//! A square sparse linear system with a fixed pattern, refactorised in place: the Newton
//! matrix of one initialisation block. Small blocks use a dense nalgebra LU (less overhead);
//! larger ones faer's sparse LU with the symbolic analysis done once per pattern.

use faer::prelude::*;
use faer::sparse::linalg::solvers::{Lu, SymbolicLu};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};

/// Block size up to which a dense LU is used.
const DENSE_LIMIT: usize = 48;

pub(crate) enum BlockMatrix {
    Dense {
        n: usize,
        /// Column-major n×n values.
        values: Vec<f64>,
        /// Per pattern entry, the position in `values`.
        slot: Vec<usize>,
    },
    Sparse {
        n: usize,
        col_ptr: Vec<usize>,
        row_idx: Vec<usize>,
        values: Vec<f64>,
        slot: Vec<usize>,
        symbolic: Option<SymbolicLu<usize>>,
    },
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
        let symbolic = SymbolicLu::try_new(SymbolicSparseColMatRef::new_checked(
            n, n, &col_ptr, None, &row_idx,
        ))
        .ok();
        BlockMatrix::Sparse {
            n,
            values: vec![0.0; row_idx.len()],
            col_ptr,
            row_idx,
            slot,
            symbolic,
        }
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
            BlockMatrix::Sparse { values, slot, .. } => {
                for (k, &s) in slot.iter().enumerate() {
                    values[s] = value_of(k);
                }
            }
        }
    }

    /// Solve `A x = rhs` in place. Returns false if A is singular or the result is not finite.
    pub fn solve_in_place(&self, rhs: &mut [f64]) -> bool {
        match self {
            BlockMatrix::Dense { n, values, .. } => {
                let a = nalgebra::DMatrix::from_column_slice(*n, *n, values);
                let lu = a.lu();
                let mut b = nalgebra::DVector::from_column_slice(rhs);
                if !lu.solve_mut(&mut b) {
                    return false;
                }
                rhs.copy_from_slice(b.as_slice());
            }
            BlockMatrix::Sparse {
                n,
                col_ptr,
                row_idx,
                values,
                symbolic,
                ..
            } => {
                let Some(symbolic) = symbolic else {
                    return false;
                };
                let sym = SymbolicSparseColMatRef::new_checked(*n, *n, col_ptr, None, row_idx);
                let a = SparseColMatRef::new(sym, values);
                let Ok(lu) = Lu::try_new_with_symbolic(symbolic.clone(), a) else {
                    return false;
                };
                lu.solve_in_place(faer::MatMut::from_column_major_slice_mut(rhs, *n, 1));
            }
        }
        rhs.iter().all(|v| v.is_finite())
    }
}
