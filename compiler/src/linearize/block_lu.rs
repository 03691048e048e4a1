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
//! Pruned solves: the sensitivities `S = −J⁻¹ F_v` are needed only in the blocks that are both
//! downstream of a row where `F_v` has entries (elsewhere `S` is exactly zero) and upstream of an
//! unknown the model reads (the kept states' derivatives, the outputs): [`BlockLu::blocks_between`]
//! finds them and [`BlockLu::plan`] keeps only the couplings among them (on the flash: the
//! 112-unknown block and 31 scalar ones of 171). [`BlockLu::solve_positions`] then works in place
//! in BLT position order on the visited rows only — no permutation copies, no clearing of the
//! rows it never visits, which the caller reads as zero. Blocks whose right-hand side is exactly
//! zero after the off-diagonal updates are skipped in any solve (their solution is zero), so
//! parameter-only blocks whose residual vanishes cost nothing in a Newton step.

use super::lu::{FailedPivot, PreparedLu};
use crate::structure::{Incidence, Matching, VarIdx, block_triangular};

/// How a diagonal block is solved.
#[derive(Clone, Copy, Debug)]
enum Diagonal {
    /// A 1×1 block: the CSC index of its entry in `J`, and the range of CSC indices of its
    /// column (whose largest entry scales the pivot check).
    Scalar { entry: u32, column: (u32, u32) },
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
    /// BLT position → row (equation) and column (unknown) of `J`, and back.
    pos_row: Vec<u32>,
    pos_col: Vec<u32>,
    pos_of_row: Vec<u32>,
    pos_of_col: Vec<u32>,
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
                let c = pos_col[s] as usize;
                diagonal.push(Diagonal::Scalar {
                    entry: k as u32,
                    column: (col_ptr[c] as u32, col_ptr[c + 1] as u32),
                });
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
            pos_of_row,
            pos_of_col,
            block_start,
            block_of_pos,
            diagonal,
            lus,
            off_val: vec![0.0; off_pos.len()],
            off_ptr,
            off_pos,
            off_entry,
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

    /// Per non-scalar block in BLT order: unknowns, entries of `J` in the block, and entries of
    /// its `L` and `U` off the diagonal at the last factorisation.
    pub fn factor_sizes(&self) -> impl Iterator<Item = (usize, usize, usize)> + '_ {
        self.lus.iter().map(|f| f.lu.sizes())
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
        let (pos_of_row, pos_of_col) = (&self.pos_of_row, &self.pos_of_col);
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
                Diagonal::Scalar { entry, column } => {
                    let pivot = values[entry as usize];
                    self.pivot[s] = pivot;
                    let scale = values[column.0 as usize..column.1 as usize]
                        .iter()
                        .fold(0.0f64, |m, v| m.max(v.abs()));
                    // Twice the tolerance passes whatever the rounding of the quotient (and
                    // fails NaN, zero and infinite pivots): the exact test only otherwise.
                    if pivot.abs() > 2.0 * pivot_tolerance * scale {
                        continue;
                    }
                    let relative = if scale > 0.0 {
                        pivot.abs() / scale
                    } else {
                        0.0
                    };
                    if !relative.is_finite() || relative <= pivot_tolerance {
                        note(FailedPivot {
                            row: Some(self.pos_row[s] as usize),
                            col: self.pos_col[s] as usize,
                            relative_pivot: relative,
                        });
                    }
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

    /// Solves `J X = B` in place over all blocks: `rhs` holds `B` row-major (`n` rows of
    /// `nc ≤ max_rhs` entries, row `i` = equation `i`) and receives `X` the same way (row `j` =
    /// unknown `j`). Returns false, leaving `rhs` untouched, if there is no factorisation or the
    /// shape is wrong.
    pub fn solve(&mut self, rhs: &mut [f64], nc: usize) -> bool {
        if !self.factored || nc > self.max_rhs || rhs.len() != self.n * nc {
            return false;
        }
        // The work rows in position order; taken out of `self` (no allocation) so that the
        // block solves can borrow the factors.
        let mut y = std::mem::take(&mut self.work);
        for (p, &r) in self.pos_row.iter().enumerate() {
            copy_row(&mut y[p * nc..(p + 1) * nc], &rhs[r as usize * nc..][..nc]);
        }
        for b in 0..self.diagonal.len() {
            let (s, e) = self.block_positions(b);
            let mut nonzero = false;
            for p in s..e {
                let off = (self.off_ptr[p]..self.off_ptr[p + 1])
                    .map(|k| (self.off_pos[k] as usize, self.off_val[k]));
                nonzero |= substitute_row(&mut y, nc, p, off);
            }
            if nonzero {
                self.solve_diagonal(b, &mut y[s * nc..e * nc], nc);
            }
        }
        for (p, &c) in self.pos_col.iter().enumerate() {
            copy_row(&mut rhs[c as usize * nc..][..nc], &y[p * nc..(p + 1) * nc]);
        }
        self.work = y;
        true
    }

    /// The plan of a solve restricted to `blocks` (BLT order, as from
    /// [`BlockLu::blocks_between`]): the off-diagonal couplings among the visited positions.
    /// Couplings to unvisited positions are left out; for the blocks of `blocks_between` the
    /// solution is exactly zero there (an unvisited block upstream of a visited one is not
    /// downstream of any source row).
    pub fn plan(&self, blocks: Vec<u32>) -> PrunedSolve {
        let mut visited = vec![false; self.n];
        for &b in &blocks {
            let (s, e) = self.block_positions(b as usize);
            visited[s..e].fill(true);
        }
        let mut off_ptr = vec![0];
        let mut off = Vec::new();
        for &b in &blocks {
            let (s, e) = self.block_positions(b as usize);
            for p in s..e {
                off.extend(
                    (self.off_ptr[p]..self.off_ptr[p + 1])
                        .filter(|&k| visited[self.off_pos[k] as usize])
                        .map(|k| k as u32),
                );
                off_ptr.push(off.len());
            }
        }
        PrunedSolve {
            blocks,
            visited,
            off_ptr,
            off,
            columns: None,
        }
    }

    /// [`BlockLu::plan`] for right-hand sides of `nc` columns whose non-zero entries can only be
    /// at `sources` (row of `J`, column): each visited block also gets the columns that can be
    /// non-zero in it (those of its own source entries and of the blocks it is coupled to,
    /// closed forward in BLT order), and [`BlockLu::solve_positions`] solves its LU for those
    /// columns only, without scanning the others (on the flash: the two input columns of `S`
    /// never reach the 112-unknown block).
    pub fn plan_columns(
        &self,
        blocks: Vec<u32>,
        sources: impl IntoIterator<Item = (usize, usize)>,
        nc: usize,
    ) -> PrunedSolve {
        let mut plan = self.plan(blocks);
        // (position, column) may be non-zero.
        let mut reach = vec![false; self.n * nc];
        for (r, c) in sources {
            reach[self.pos_of_row[r] as usize * nc + c] = true;
        }
        let mut ptr = vec![0];
        let mut cols = Vec::new();
        let mut row = 0;
        let mut in_block = vec![false; nc];
        for &b in &plan.blocks {
            let (s, e) = self.block_positions(b as usize);
            in_block.fill(false);
            for p in s..e {
                for &k in &plan.off[plan.off_ptr[row]..plan.off_ptr[row + 1]] {
                    let q = self.off_pos[k as usize] as usize;
                    for c in 0..nc {
                        reach[p * nc + c] |= reach[q * nc + c];
                    }
                }
                row += 1;
                for (f, &r) in in_block.iter_mut().zip(&reach[p * nc..(p + 1) * nc]) {
                    *f |= r;
                }
            }
            // The block's own solve mixes its rows.
            for p in s..e {
                reach[p * nc..(p + 1) * nc].copy_from_slice(&in_block);
            }
            cols.extend((0..nc).filter(|&c| in_block[c]));
            ptr.push(cols.len());
        }
        plan.columns = Some(BlockColumns { nc, ptr, cols });
        plan
    }

    /// The BLT position of row (equation) `r` of `J`.
    pub fn position_of_row(&self, r: usize) -> usize {
        self.pos_of_row[r] as usize
    }

    /// The BLT position of column (unknown) `c` of `J`.
    pub fn position_of_col(&self, c: usize) -> usize {
        self.pos_of_col[c] as usize
    }

    /// Solves `J X = B` over the blocks of `plan` in BLT position order, in place: `y` holds
    /// `n` rows of `nc ≤ max_rhs` entries, row `p` = position `p`; the rows of the visited
    /// positions hold `B` (in the equations at those positions) on entry and `X` (in the
    /// unknowns at those positions) on exit. Other rows are neither read nor written: `B` must
    /// vanish there, and `X` is zero there for a plan from `blocks_between` with `B`'s rows among
    /// its sources. Returns false, leaving `y` untouched, if there is no factorisation or the
    /// shape is wrong.
    pub fn solve_positions(&mut self, plan: &PrunedSolve, y: &mut [f64], nc: usize) -> bool {
        if !self.factored || nc > self.max_rhs || y.len() != self.n * nc {
            return false;
        }
        let columns = plan.columns.as_ref().filter(|c| c.nc == nc);
        let mut row = 0;
        for (i, &b) in plan.blocks.iter().enumerate() {
            let (s, e) = self.block_positions(b as usize);
            let mut nonzero = false;
            for p in s..e {
                let off = plan.off[plan.off_ptr[row]..plan.off_ptr[row + 1]]
                    .iter()
                    .map(|&k| (self.off_pos[k as usize] as usize, self.off_val[k as usize]));
                nonzero |= substitute_row(y, nc, p, off);
                row += 1;
            }
            if !nonzero {
                continue;
            }
            let rows = &mut y[s * nc..e * nc];
            match (self.diagonal[b as usize], columns) {
                (Diagonal::Lu(f), Some(c)) => {
                    let cols = &c.cols[c.ptr[i]..c.ptr[i + 1]];
                    let solved = self.lus[f].lu.solve_rows_columns(rows, nc, cols);
                    debug_assert!(solved, "every block is factorised when J is");
                }
                _ => self.solve_diagonal(b as usize, rows, nc),
            }
        }
        true
    }

    /// Positions `s..e` of block `b`.
    pub fn block_positions(&self, b: usize) -> (usize, usize) {
        (
            self.block_start[b] as usize,
            self.block_start[b + 1] as usize,
        )
    }

    /// Solves diagonal block `b` in place on its rows `y` (`nc` entries each, position order).
    fn solve_diagonal(&mut self, b: usize, y: &mut [f64], nc: usize) {
        match self.diagonal[b] {
            Diagonal::Scalar { .. } => {
                let inv = 1.0 / self.pivot[self.block_start[b] as usize];
                for v in y {
                    *v *= inv;
                }
            }
            Diagonal::Lu(i) => {
                let solved = self.lus[i].lu.solve_rows(y, nc);
                debug_assert!(solved, "every block is factorised when J is");
            }
        }
    }
}

/// The blocks a pruned solve visits and their couplings (see [`BlockLu::plan`]).
#[derive(Debug, Clone)]
pub(crate) struct PrunedSolve {
    blocks: Vec<u32>,
    /// Whether each BLT position is in a visited block.
    visited: Vec<bool>,
    /// Per visited position in visiting order, its couplings to visited positions: indices into
    /// `BlockLu::off_pos` / `off_val`.
    off_ptr: Vec<usize>,
    off: Vec<u32>,
    /// The columns that can be non-zero in each visited block (see [`BlockLu::plan_columns`]);
    /// None: every block's LU finds its non-zero columns by scanning.
    columns: Option<BlockColumns>,
}

/// Per visited block of a [`PrunedSolve`] (in its order), the right-hand-side columns (of
/// `nc`) that can be non-zero there: `cols[ptr[i]..ptr[i + 1]]`, ascending.
#[derive(Debug, Clone)]
struct BlockColumns {
    nc: usize,
    ptr: Vec<usize>,
    cols: Vec<usize>,
}

impl PrunedSolve {
    /// Whether BLT position `p` is solved for.
    pub fn visits(&self, p: usize) -> bool {
        self.visited[p]
    }

    /// The visited blocks, in BLT order.
    pub fn blocks(&self) -> &[u32] {
        &self.blocks
    }
}

/// `y[p] -= Σ a · y[q]` over the couplings `(q, a)` of position `p` (rows of `nc` entries,
/// every `q < p`); returns whether row `p` is non-zero afterwards.
#[inline]
fn substitute_row(
    y: &mut [f64],
    nc: usize,
    p: usize,
    off: impl Iterator<Item = (usize, f64)>,
) -> bool {
    let (done, rest) = y.split_at_mut(p * nc);
    let yp = &mut rest[..nc];
    if nc == 1 {
        let mut v = yp[0];
        for (q, a) in off {
            v -= a * done[q];
        }
        yp[0] = v;
        return v != 0.0;
    }
    for (q, a) in off {
        for (v, &x) in yp.iter_mut().zip(&done[q * nc..(q + 1) * nc]) {
            *v -= a * x;
        }
    }
    yp.iter().any(|&v| v != 0.0)
}

/// `dst.copy_from_slice(src)`, with the one-entry rows of a Newton step as a plain move: the
/// rows are short (one entry per right-hand side), and a copy of unknown length — LLVM turns
/// an element loop into one too — is a `memcpy` call.
#[inline]
fn copy_row(dst: &mut [f64], src: &[f64]) {
    if let ([d], [s]) = (&mut *dst, src) {
        *d = *s;
    } else {
        dst.copy_from_slice(src);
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
        assert!(lu.solve(&mut b, 2));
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
        let mut full = [0.0, 0.0, 1.0, 0.0, 0.0];
        assert!(lu.solve(&mut full, 1));
        assert!(full[3] != 0.0);
        // The pruned solve in position order: the rows outside the plan hold garbage that
        // must be neither read nor overwritten.
        let plan = lu.plan(lu.blocks_between([2], [2]));
        let mut y = [7.0; 5];
        for (p, v) in y.iter_mut().enumerate() {
            if plan.visits(p) {
                *v = if p == lu.position_of_row(2) { 1.0 } else { 0.0 };
            }
        }
        assert!(lu.solve_positions(&plan, &mut y, 1));
        for c in 0..5 {
            let p = lu.position_of_col(c);
            if plan.visits(p) {
                assert!((y[p] - full[c]).abs() < 1e-15, "{c}: {y:?} vs {full:?}");
            } else {
                assert_eq!(y[p], 7.0, "outside the plan: untouched");
            }
        }
        assert_eq!((0..5).filter(|&p| plan.visits(p)).count(), 2);
    }

    #[test]
    fn pruned_multi_column_solve_matches_the_full_solve() {
        let (ptr, idx, val) = csc(&A);
        let mut lu = BlockLu::new(5, &ptr, &idx, 3).unwrap();
        lu.factorize(&val, 1e-13).unwrap();
        // Sources in rows 1 and 3, read at unknowns 2 and 4: blocks {1, 2} and {3, 4}.
        let plan = lu.plan(lu.blocks_between([1, 3], [2, 4]));
        assert_eq!(plan.blocks(), [1, 2]);
        let b = [
            [0.0; 3],
            [1.0, -2.0, 0.5],
            [0.0; 3],
            [0.25, 0.0, 3.0],
            [0.0; 3],
        ];
        let mut full: Vec<f64> = b.iter().flatten().copied().collect();
        assert!(lu.solve(&mut full, 3));
        let mut y = vec![f64::NAN; 15];
        for (r, row) in b.iter().enumerate() {
            let p = lu.position_of_row(r);
            if plan.visits(p) {
                y[p * 3..p * 3 + 3].copy_from_slice(row);
            }
        }
        assert!(lu.solve_positions(&plan, &mut y, 3));
        for c in 1..5 {
            let p = lu.position_of_col(c);
            for j in 0..3 {
                let (got, want) = (y[p * 3 + j], full[c * 3 + j]);
                assert!((got - want).abs() <= 1e-14 * want.abs().max(1.0), "{c},{j}");
            }
        }
        assert!(!plan.visits(lu.position_of_col(0)));
        assert_eq!(full[0], 0.0);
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

    #[test]
    fn planned_columns_follow_the_couplings_and_the_solve_matches_the_full_one() {
        let (ptr, idx, val) = csc(&A);
        let mut lu = BlockLu::new(5, &ptr, &idx, 3).unwrap();
        lu.factorize(&val, 1e-13).unwrap();
        // Column 0 enters at row 1 (block {1, 2}), column 2 at row 3 (block {3, 4}), column 1
        // nowhere: block {1, 2} sees column 0, block {3, 4} columns 0 (through the coupling
        // of row 3 to unknown 2) and 2.
        let sources = [(1, 0), (3, 2)];
        let plan = lu.plan_columns(lu.blocks_between([1, 3], [2, 4]), sources, 3);
        let c = plan.columns.as_ref().unwrap();
        assert_eq!(plan.blocks(), [1, 2]);
        assert_eq!(&c.cols[c.ptr[0]..c.ptr[1]], [0]);
        assert_eq!(&c.cols[c.ptr[1]..c.ptr[2]], [0, 2]);
        let mut b = [[0.0; 3]; 5];
        b[1][0] = 1.5;
        b[3][2] = -0.75;
        let mut full: Vec<f64> = b.iter().flatten().copied().collect();
        assert!(lu.solve(&mut full, 3));
        let mut y = vec![0.0; 15];
        for (r, row) in b.iter().enumerate() {
            let p = lu.position_of_row(r);
            if plan.visits(p) {
                y[p * 3..p * 3 + 3].copy_from_slice(row);
            }
        }
        assert!(lu.solve_positions(&plan, &mut y, 3));
        for col in 1..5 {
            let p = lu.position_of_col(col);
            for j in 0..3 {
                let (got, want) = (y[p * 3 + j], full[col * 3 + j]);
                assert!(
                    (got - want).abs() <= 1e-14 * want.abs().max(1.0),
                    "{col},{j}"
                );
            }
        }
    }
}
