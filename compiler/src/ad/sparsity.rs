//! The structural incidence of a tape's residuals on a chosen list of slots.
//!
//! Dependence is traced through operands that carry derivatives only: the condition of an IF,
//! comparisons and `SGN` contribute no entries, because their derivative is zero everywhere it
//! exists. Both branches of an IF contribute, so the pattern is fixed while events switch branches.
//! The pattern is stored column-compressed (CSC, rows sorted) with a row-compressed view that
//! maps each CSR position back to its CSC position, so values computed once fill both layouts.

use crate::tape::{SlotId, Tape};

/// A fixed `n_rows × n_cols` sparsity pattern (rows = residuals, columns = chosen slots).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SparsityPattern {
    n_rows: usize,
    n_cols: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<u32>,
    row_ptr: Vec<usize>,
    col_idx: Vec<u32>,
    /// `csr_to_csc[k]` is the CSC position of CSR entry `k`.
    csr_to_csc: Vec<usize>,
}

impl SparsityPattern {
    /// Builds a pattern from `(row, col)` entries (duplicates allowed).
    ///
    /// Entries outside `n_rows × n_cols` are ignored by contract of the callers in this crate;
    /// this constructor drops them rather than panicking.
    pub fn from_entries(n_rows: usize, n_cols: usize, entries: &[(u32, u32)]) -> Self {
        let mut columns: Vec<Vec<u32>> = vec![Vec::new(); n_cols];
        for &(r, c) in entries {
            if (r as usize) < n_rows && (c as usize) < n_cols {
                columns[c as usize].push(r);
            }
        }
        let mut col_ptr = Vec::with_capacity(n_cols + 1);
        let mut row_idx = Vec::with_capacity(entries.len());
        col_ptr.push(0);
        for mut col in columns {
            col.sort_unstable();
            col.dedup();
            row_idx.extend_from_slice(&col);
            col_ptr.push(row_idx.len());
        }
        Self::with_csr(n_rows, n_cols, col_ptr, row_idx)
    }

    fn with_csr(n_rows: usize, n_cols: usize, col_ptr: Vec<usize>, row_idx: Vec<u32>) -> Self {
        let mut row_ptr = vec![0usize; n_rows + 1];
        for &r in &row_idx {
            row_ptr[r as usize + 1] += 1;
        }
        for i in 0..n_rows {
            row_ptr[i + 1] += row_ptr[i];
        }
        let mut next = row_ptr.clone();
        let mut col_idx = vec![0u32; row_idx.len()];
        let mut csr_to_csc = vec![0usize; row_idx.len()];
        for c in 0..n_cols {
            for (p, &r) in row_idx
                .iter()
                .enumerate()
                .take(col_ptr[c + 1])
                .skip(col_ptr[c])
            {
                let r = r as usize;
                col_idx[next[r]] = c as u32;
                csr_to_csc[next[r]] = p;
                next[r] += 1;
            }
        }
        SparsityPattern {
            n_rows,
            n_cols,
            col_ptr,
            row_idx,
            row_ptr,
            col_idx,
            csr_to_csc,
        }
    }

    /// The pattern of `∂(tape residuals)/∂(wrt)`; column `j` is slot `wrt[j]`. A slot listed
    /// twice, or out of range, gets an empty column for its repeats.
    pub fn of_tape(tape: &Tape, wrt: &[SlotId]) -> Self {
        // Column of each load register (u32::MAX when the slot is not differentiated).
        let mut column_of_slot = vec![u32::MAX; tape.n_slots()];
        for (j, s) in wrt.iter().enumerate() {
            if let Some(c) = column_of_slot.get_mut(s.index())
                && *c == u32::MAX
            {
                *c = j as u32;
            }
        }
        let loads = tape.loads();
        let first_instr = tape.n_ssa_values() - tape.instrs().len();
        let mut stamp = vec![u32::MAX; tape.n_ssa_values()];
        let mut stack: Vec<u32> = Vec::new();
        let mut entries: Vec<(u32, u32)> = Vec::new();
        for (row, &out) in tape.outputs().iter().enumerate() {
            let row = row as u32;
            stack.push(out);
            while let Some(reg) = stack.pop() {
                if stamp[reg as usize] == row {
                    continue;
                }
                stamp[reg as usize] = row;
                let reg = reg as usize;
                if reg < loads.len() {
                    let col = column_of_slot[loads[reg] as usize];
                    if col != u32::MAX {
                        entries.push((row, col));
                    }
                } else if reg >= first_instr {
                    tape.instrs()[reg - first_instr].for_each_differentiable_operand(|o| {
                        stack.push(o);
                    });
                }
            }
        }
        Self::from_entries(tape.n_outputs(), wrt.len(), &entries)
    }

    /// Number of rows (residuals).
    pub fn n_rows(&self) -> usize {
        self.n_rows
    }

    /// Number of columns (chosen slots).
    pub fn n_cols(&self) -> usize {
        self.n_cols
    }

    /// Number of structural nonzeros.
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// CSC column pointers (`n_cols + 1` entries).
    pub fn col_ptr(&self) -> &[usize] {
        &self.col_ptr
    }

    /// CSC row indices, sorted within each column.
    pub fn row_idx(&self) -> &[u32] {
        &self.row_idx
    }

    /// CSR row pointers (`n_rows + 1` entries).
    pub fn row_ptr(&self) -> &[usize] {
        &self.row_ptr
    }

    /// CSR column indices, sorted within each row.
    pub fn col_idx(&self) -> &[u32] {
        &self.col_idx
    }

    /// For CSR entry `k`, its position in the CSC value array.
    pub fn csr_to_csc(&self) -> &[usize] {
        &self.csr_to_csc
    }

    /// The rows of column `j`.
    pub fn column(&self, j: usize) -> &[u32] {
        &self.row_idx[self.col_ptr[j]..self.col_ptr[j + 1]]
    }

    /// The columns of row `i`.
    pub fn row(&self, i: usize) -> &[u32] {
        &self.col_idx[self.row_ptr[i]..self.row_ptr[i + 1]]
    }
}
