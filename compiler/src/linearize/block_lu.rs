//! The block-triangular LU of the Newton matrix `J = [F_x'  F_z]`: factor only the diagonal
//! blocks of its BLT form, solve by block forward substitution.
//!
//! Why: `J` of a flowsheet is mostly lower triangular after the BLT permutation (Tarjan's strongly
//! connected components of the matched incidence graph, [`crate::structure::block_triangular`]):
//! the flash of `examples/flash.gpm` has 283 unknowns in 91 blocks, 89 of them scalar. A scalar
//! block needs no factorisation (its pivot is the matched entry, checked against its column), a
//! non-scalar block gets its own prepared sparse LU ([`PreparedLu`], static pivots within the
//! block), and the off-diagonal part is applied as sparse row updates during the substitution.
//! Pivoting never crosses a block boundary, which loses nothing: `det J` is the product of the
//! blocks' determinants, so `J` is singular exactly when some block is, and each block's LU pivots
//! within the block (KLU's scheme). A row whose only entry is its matched unknown (a unit row
//! `z − c` of a hoisted parameter-only equation) is a scalar block with no off-diagonal entries:
//! one division per solve and column.
//!
//! Pruned solves: [`BlockLu::solve`] can be restricted to a list of blocks
//! ([`BlockLu::blocks_between`]): the sensitivities `S = −J⁻¹ F_v` are needed only in the blocks
//! that are both downstream of a row where `F_v` has entries (elsewhere `S` is exactly zero) and
//! upstream of an unknown the model reads (the kept states' derivatives, the outputs). Rows outside
//! the list come back as zero. Blocks whose right-hand side is exactly zero after the off-diagonal
//! updates are skipped in any solve (their solution is zero), so parameter-only blocks whose
//! residual vanishes cost nothing in a Newton step.

use super::lu::{FailedPivot, PreparedLu};
use crate::structure::{Incidence, Matching, VarIdx, block_triangular};

/// How a diagonal block is solved.
#[derive(Clone, Copy, Debug)]
enum Diagonal {
    /// A 1×1 block: the CSC index of its entry in `J`.
    Scalar(usize),
    /// A larger block: its index in `BlockLu::lus`.
    Lu(usize),
}

/// The prepared LU of one non-scalar diagonal block.
#[derive(Debug)]
struct BlockFactor {
    lu: PreparedLu,
    /// CSC index in `J` of each entry of the block's local CSC pattern.
    entries: Vec<usize>,
    /// The block's values, local CSC order (refilled each factorisation).
    values: Vec<f64>,
}

/// Block-triangular LU of a fixed square pattern with a perfect structural matching.
#[derive(Debug)]
pub(crate) struct BlockLu {
    n: usize,
    max_rhs: usize,
    /// BLT position → row (equation) and column (unknown) of `J`.
    pos_row: Vec<u32>,
    pos_col: Vec<u32>,
    /// Block `b` covers positions `block_start[b]..block_start[b + 1]`.
    block_start: Vec<u32>,
    /// Block of each position.
    block_of_pos: Vec<u32>,
    diagonal: Vec<Diagonal>,
    lus: Vec<BlockFactor>,
    /// Off-diagonal entries of each position's row, CSR: earlier positions and CSC indices in `J`.
    off_ptr: Vec<usize>,
    off_pos: Vec<u32>,
    off_entry: Vec<usize>,
    /// Their values at the last factorisation.
    off_val: Vec<f64>,
    /// `J`'s column pointers (for the column scales of the scalar pivots).
    col_ptr: Vec<usize>,
    /// The pivot of each position of a scalar block at the last factorisation.
    pivot: Vec<f64>,
    factored: bool,
    /// Row-major `n × max_rhs` right-hand sides in BLT position order.
    work: Vec<f64>,
}

impl BlockFactor {
    /// The prepared LU of the block at positions `s..s + cols.len()` (its columns `cols`, its
    /// rows the equations at those positions): local CSC, column `j` = `cols[j]`, row `i` = the
    /// equation at position `s + i`.
    fn new(
        col_ptr: &[usize],
        row_idx: &[u32],
        cols: &[u32],
        pos_of_row: &[u32],
        s: usize,
        max_rhs: usize,
    ) -> Option<Self> {
        let positions = s..s + cols.len();
        let mut local_ptr = vec![0usize];
        let mut local_rows = Vec::new();
        let mut entries = Vec::new();
        for &c in cols {
            let c = c as usize;
            let mut column: Vec<(u32, usize)> = (col_ptr[c]..col_ptr[c + 1])
                .filter_map(|k| {
                    let q = pos_of_row[row_idx[k] as usize] as usize;
                    positions.contains(&q).then(|| ((q - s) as u32, k))
                })
                .collect();
            column.sort_unstable();
            for (i, k) in column {
                local_rows.push(i);
                entries.push(k);
            }
            local_ptr.push(local_rows.len());
        }
        let lu = PreparedLu::new(cols.len(), &local_ptr, &local_rows, max_rhs)?;
        Some(BlockFactor {
            lu,
            values: vec![0.0; entries.len()],
            entries,
        })
    }
}

/// The off-diagonal entries of each BLT position's row (CSR over positions: pointers, the
/// earlier positions they couple to, their CSC indices in `J`), given the rows of `J` with CSC
/// indices, the row of each position, the position of each column and the block of each position.
fn off_diagonal(
    rows: &[Vec<(u32, usize)>],
    pos_row: &[u32],
    pos_of_col: &[u32],
    block_of_pos: &[u32],
) -> (Vec<usize>, Vec<u32>, Vec<usize>) {
    let mut off_ptr = vec![0usize];
    let mut off_pos = Vec::new();
    let mut off_entry = Vec::new();
    for (p, &row) in pos_row.iter().enumerate() {
        let b = block_of_pos[p];
        let mut entries: Vec<(u32, usize)> = rows[row as usize]
            .iter()
            .map(|&(c, k)| (pos_of_col[c as usize], k))
            .filter(|&(q, _)| block_of_pos[q as usize] != b)
            .collect();
        entries.sort_unstable();
        for (q, k) in entries {
            debug_assert!(
                block_of_pos[q as usize] < b,
                "BLT order is lower triangular"
            );
            off_pos.push(q);
            off_entry.push(k);
        }
        off_ptr.push(off_pos.len());
    }
    (off_ptr, off_pos, off_entry)
}

impl BlockLu {
    /// Prepares the LU of the `n × n` CSC pattern (`col_ptr`, sorted `row_idx`) for right-hand
    /// sides of up to `max_rhs` columns. Returns `None` if the pattern has no perfect matching
    /// (structurally singular) or a block's symbolic analysis fails.
    pub fn new(n: usize, col_ptr: &[usize], row_idx: &[u32], max_rhs: usize) -> Option<Self> {
        let max_rhs = max_rhs.max(1);
        // Rows of J with the CSC index of every entry.
        let mut rows: Vec<Vec<(u32, usize)>> = vec![Vec::new(); n];
        for c in 0..n {
            for k in col_ptr[c]..col_ptr[c + 1] {
                rows[row_idx[k] as usize].push((c as u32, k));
            }
        }
        let graph = Incidence::from_equations(
            n,
            rows.iter()
                .map(|r| r.iter().map(|&(c, _)| VarIdx::new(c)).collect::<Vec<_>>()),
        )
        .ok()?;
        let matching = Matching::maximum(&graph);
        if !matching.is_perfect() {
            return None;
        }
        let order = block_triangular(&graph, &matching, |_| true);
        let mut pos_row = Vec::with_capacity(n);
        let mut pos_col = Vec::with_capacity(n);
        let mut block_start = vec![0u32];
        let mut block_of_pos = Vec::with_capacity(n);
        for (b, block) in order.iter().enumerate() {
            for (e, v) in block.equations.iter().zip(block.variables) {
                pos_row.push(e.raw());
                pos_col.push(v.raw());
                block_of_pos.push(b as u32);
            }
            block_start.push(pos_row.len() as u32);
        }
        if pos_row.len() != n {
            return None;
        }
        let mut pos_of_row = vec![0u32; n];
        let mut pos_of_col = vec![0u32; n];
        for p in 0..n {
            pos_of_row[pos_row[p] as usize] = p as u32;
            pos_of_col[pos_col[p] as usize] = p as u32;
        }
        let (off_ptr, off_pos, off_entry) =
            off_diagonal(&rows, &pos_row, &pos_of_col, &block_of_pos);
        let mut diagonal = Vec::with_capacity(order.len());
        let mut lus = Vec::new();
        for b in 0..order.len() {
            let (s, e) = (block_start[b] as usize, block_start[b + 1] as usize);
            if e - s == 1 {
                let k = rows[pos_row[s] as usize]
                    .iter()
                    .find(|&&(c, _)| c == pos_col[s])
                    .map(|&(_, k)| k)?;
                diagonal.push(Diagonal::Scalar(k));
            } else {
                diagonal.push(Diagonal::Lu(lus.len()));
                let cols = &pos_col[s..e];
                lus.push(BlockFactor::new(
                    col_ptr,
                    row_idx,
                    cols,
                    &pos_of_row,
                    s,
                    max_rhs,
                )?);
            }
        }
        Some(BlockLu {
            n,
            max_rhs,
            pos_row,
            pos_col,
            block_start,
            block_of_pos,
            diagonal,
            lus,
            off_val: vec![0.0; off_pos.len()],
            off_ptr,
            off_pos,
            off_entry,
            col_ptr: col_ptr.to_vec(),
            pivot: vec![0.0; n],
            factored: false,
            work: vec![0.0; n * max_rhs],
        })
    }

    /// Number of diagonal blocks.
    pub fn n_blocks(&self) -> usize {
        self.diagonal.len()
    }

    /// Sizes of the non-scalar diagonal blocks, in BLT order.
    pub fn large_blocks(&self) -> impl Iterator<Item = usize> + '_ {
        self.block_start
            .windows(2)
            .map(|w| (w[1] - w[0]) as usize)
            .filter(|&m| m > 1)
    }

    /// Factorisations of the non-scalar blocks that chose new pivots (summed over the blocks).
    pub fn repivots(&self) -> usize {
        self.lus.iter().map(|f| f.lu.repivots()).sum()
    }

    /// The blocks, in BLT order, that are downstream of some row in `source_rows` and upstream
    /// of (or containing) some column in `target_cols`: the blocks a solve whose right-hand side
    /// has entries only in `source_rows`, read only at `target_cols`, must visit.
    pub fn blocks_between(
        &self,
        source_rows: impl IntoIterator<Item = usize>,
        target_cols: impl IntoIterator<Item = usize>,
    ) -> Vec<u32> {
        let nb = self.n_blocks();
        let mut pos_of_row = vec![0u32; self.n];
        let mut pos_of_col = vec![0u32; self.n];
        for p in 0..self.n {
            pos_of_row[self.pos_row[p] as usize] = p as u32;
            pos_of_col[self.pos_col[p] as usize] = p as u32;
        }
        let mut down = vec![false; nb];
        for r in source_rows {
            down[self.block_of_pos[pos_of_row[r] as usize] as usize] = true;
        }
        // Blocks are in dependency order: one forward sweep closes downstream reachability...
        for b in 0..nb {
            if !down[b] {
                let rows = self.block_start[b] as usize..self.block_start[b + 1] as usize;
                down[b] = rows
                    .flat_map(|p| &self.off_pos[self.off_ptr[p]..self.off_ptr[p + 1]])
                    .any(|&q| down[self.block_of_pos[q as usize] as usize]);
            }
        }
        // ... and one backward sweep the upstream one.
        let mut up = vec![false; nb];
        for c in target_cols {
            up[self.block_of_pos[pos_of_col[c] as usize] as usize] = true;
        }
        for b in (0..nb).rev() {
            if up[b] {
                for p in self.block_start[b] as usize..self.block_start[b + 1] as usize {
                    for &q in &self.off_pos[self.off_ptr[p]..self.off_ptr[p + 1]] {
                        up[self.block_of_pos[q as usize] as usize] = true;
                    }
                }
            }
        }
        (0..nb as u32)
            .filter(|&b| down[b as usize] && up[b as usize])
            .collect()
    }

    /// Refactorises with new `values` of `J` (CSC order of the prepared pattern). A scalar pivot
    /// whose magnitude is at most `pivot_tolerance` times the largest entry of its column of `J`
    /// fails, as does a pivot of a block's LU against the largest entry of its column within the
    /// block ([`PreparedLu::factorize`]); the failure with the smallest relative pivot is
    /// returned, in the row and column numbers of `J`. Allocation-free after preparation.
    pub fn factorize(&mut self, values: &[f64], pivot_tolerance: f64) -> Result<(), FailedPivot> {
        self.factored = false;
        let mut worst: Option<FailedPivot> = None;
        let mut note = |failure: FailedPivot| {
            if worst.is_none_or(|w| failure.relative_pivot < w.relative_pivot) {
                worst = Some(failure);
            }
        };
        for (v, &k) in self.off_val.iter_mut().zip(&self.off_entry) {
            *v = values[k];
        }
        for (b, diagonal) in self.diagonal.iter().enumerate() {
            let s = self.block_start[b] as usize;
            match *diagonal {
                Diagonal::Scalar(k) => {
                    let c = self.pos_col[s] as usize;
                    let scale = values[self.col_ptr[c]..self.col_ptr[c + 1]]
                        .iter()
                        .fold(0.0f64, |m, v| m.max(v.abs()));
                    let pivot = values[k];
                    let relative = if scale > 0.0 {
                        pivot.abs() / scale
                    } else {
                        0.0
                    };
                    if !relative.is_finite() || relative <= pivot_tolerance {
                        note(FailedPivot {
                            row: Some(self.pos_row[s] as usize),
                            col: c,
                            relative_pivot: relative,
                        });
                    }
                    self.pivot[s] = pivot;
                }
                Diagonal::Lu(i) => {
                    let f = &mut self.lus[i];
                    for (v, &k) in f.values.iter_mut().zip(&f.entries) {
                        *v = values[k];
                    }
                    if let Err(p) = f.lu.factorize(&f.values, pivot_tolerance) {
                        note(FailedPivot {
                            row: p.row.map(|r| self.pos_row[s + r] as usize),
                            col: self.pos_col[s + p.col] as usize,
                            relative_pivot: p.relative_pivot,
                        });
                    }
                }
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

    /// Solves `J X = B` in place: `rhs` holds `B` row-major (`n` rows of `nc ≤ max_rhs` entries,
    /// row `i` = equation `i`) and receives `X` the same way (row `j` = unknown `j`), over all
    /// blocks, or only over `only` (block numbers in BLT order, as from
    /// [`BlockLu::blocks_between`]): the rows of unknowns outside those blocks are then returned
    /// as zero. Returns false, leaving `rhs` untouched, if there is no factorisation or the
    /// shape is wrong.
    pub fn solve(&mut self, rhs: &mut [f64], nc: usize, only: Option<&[u32]>) -> bool {
        if !self.factored || nc > self.max_rhs || rhs.len() != self.n * nc {
            return false;
        }
        let y = &mut self.work[..self.n * nc];
        if only.is_some() {
            // Positions outside the list must read as zero in the off-diagonal updates.
            y.fill(0.0);
        }
        let mut solve_block = |b: usize| {
            let (s, e) = (
                self.block_start[b] as usize,
                self.block_start[b + 1] as usize,
            );
            let mut nonzero = false;
            for p in s..e {
                let r = self.pos_row[p] as usize;
                // Earlier positions are finished: split so both can be borrowed.
                let (done, rest) = y.split_at_mut(p * nc);
                let yp = &mut rest[..nc];
                yp.copy_from_slice(&rhs[r * nc..(r + 1) * nc]);
                for k in self.off_ptr[p]..self.off_ptr[p + 1] {
                    let (q, a) = (self.off_pos[k] as usize, self.off_val[k]);
                    for (v, &x) in yp.iter_mut().zip(&done[q * nc..(q + 1) * nc]) {
                        *v -= a * x;
                    }
                }
                nonzero |= yp.iter().any(|&v| v != 0.0);
            }
            if !nonzero {
                return;
            }
            match self.diagonal[b] {
                Diagonal::Scalar(_) => {
                    let inv = 1.0 / self.pivot[s];
                    for v in &mut y[s * nc..e * nc] {
                        *v *= inv;
                    }
                }
                Diagonal::Lu(i) => {
                    let solved = self.lus[i].lu.solve_rows(&mut y[s * nc..e * nc], nc);
                    debug_assert!(solved, "every block is factorised when J is");
                }
            }
        };
        match only {
            None => (0..self.diagonal.len()).for_each(&mut solve_block),
            Some(blocks) => blocks.iter().for_each(|&b| solve_block(b as usize)),
        }
        for (p, &c) in self.pos_col.iter().enumerate() {
            let c = c as usize;
            rhs[c * nc..(c + 1) * nc].copy_from_slice(&y[p * nc..(p + 1) * nc]);
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::BlockLu;

    /// A 5×5 matrix with BLT blocks {0}, {1, 2} (a 2-cycle), {3, 4} (a 2-cycle) and
    /// off-diagonal couplings, as dense rows.
    const A: [[f64; 5]; 5] = [
        [2.0, 0.0, 0.0, 0.0, 0.0],
        [1.0, 3.0, -1.0, 0.0, 0.0],
        [0.0, 2.0, 0.5, 0.0, 0.0],
        [0.0, 0.0, 4.0, 1.0, 2.0],
        [-1.0, 0.0, 0.0, 3.0, -1.0],
    ];

    fn csc(a: &[[f64; 5]; 5]) -> (Vec<usize>, Vec<u32>, Vec<f64>) {
        let (mut ptr, mut idx, mut val) = (vec![0], Vec::new(), Vec::new());
        for j in 0..5 {
            for (i, row) in a.iter().enumerate() {
                if row[j] != 0.0 {
                    idx.push(i as u32);
                    val.push(row[j]);
                }
            }
            ptr.push(idx.len());
        }
        (ptr, idx, val)
    }

    #[test]
    fn block_solve_matches_the_product() {
        let (ptr, idx, val) = csc(&A);
        let mut lu = BlockLu::new(5, &ptr, &idx, 2).unwrap();
        assert_eq!(lu.n_blocks(), 3);
        assert_eq!(lu.large_blocks().collect::<Vec<_>>(), [2, 2]);
        lu.factorize(&val, 1e-13).unwrap();
        let x = |i: usize, j: usize| (i as f64 + 1.0) * if j == 0 { 1.0 } else { -0.3 };
        let mut b: Vec<f64> = (0..10)
            .map(|k| (0..5).map(|c| A[k / 2][c] * x(c, k % 2)).sum())
            .collect();
        assert!(lu.solve(&mut b, 2, None));
        for (k, v) in b.iter().enumerate() {
            assert!((v - x(k / 2, k % 2)).abs() < 1e-13, "{k}: {b:?}");
        }
    }

    #[test]
    fn pruned_solve_visits_only_the_blocks_between_sources_and_targets() {
        let (ptr, idx, val) = csc(&A);
        let mut lu = BlockLu::new(5, &ptr, &idx, 1).unwrap();
        lu.factorize(&val, 1e-13).unwrap();
        // A right-hand side in row 2 moves unknowns 1..=4, not 0; reading unknown 2 needs only
        // the block {1, 2}.
        assert_eq!(lu.blocks_between([2], [2]), [1]);
        assert_eq!(lu.blocks_between([2], [4]), [1, 2]);
        assert_eq!(lu.blocks_between([3], [2]), Vec::<u32>::new());
        let mut b = [0.0, 0.0, 1.0, 0.0, 0.0];
        let mut full = b;
        assert!(lu.solve(&mut b, 1, Some(&[1])));
        assert!(lu.solve(&mut full, 1, None));
        assert_eq!(b[0], 0.0);
        assert!((b[1] - full[1]).abs() < 1e-15);
        assert!((b[2] - full[2]).abs() < 1e-15);
        assert_eq!((b[3], b[4]), (0.0, 0.0), "outside the list: zero");
        assert!(full[3] != 0.0);
    }

    #[test]
    fn a_singular_block_reports_its_pivot_in_the_numbers_of_j() {
        let (ptr, idx, _) = csc(&A);
        let mut lu = BlockLu::new(5, &ptr, &idx, 1).unwrap();
        // Values on A's pattern: the scalar block {0} with a zero pivot.
        let values_of = |a: [[f64; 5]; 5]| -> Vec<f64> {
            (0..5)
                .flat_map(|j| (0..5).map(move |i| (i, j)))
                .filter(|&(i, j)| A[i][j] != 0.0)
                .map(|(i, j)| a[i][j])
                .collect()
        };
        let mut a = A;
        a[0][0] = 0.0;
        let err = lu.factorize(&values_of(a), 1e-13).unwrap_err();
        assert_eq!((err.row, err.col, err.relative_pivot), (Some(0), 0, 0.0));
        // The block {1, 2} singular (3·0.5 − (−1)(−1.5) = 0): reported inside the block.
        let mut a = A;
        a[2][1] = -1.5;
        let err = lu.factorize(&values_of(a), 1e-13).unwrap_err();
        assert!((1..3).contains(&err.col), "{err:?}");
        assert!(err.row.is_some_and(|r| (1..3).contains(&r)), "{err:?}");
        // The matrix itself factorises again.
        lu.factorize(&values_of(A), 1e-13).unwrap();
    }
}
