//! Pivot choice for the prepared LU of a small diagonal block (`lu.rs`): Markowitz's criterion
//! with threshold pivoting, right-looking on a dense working copy.
//!
//! Why not faer's COLAMD order with partial pivoting for these blocks: COLAMD fixes the column
//! order from the pattern alone and partial pivoting then takes the largest entry of each column,
//! whatever fill it makes. On the flash's 112-unknown drum block (492 entries) that gave 1 424
//! off-diagonal factor entries; choosing at each step the entry with the smallest Markowitz cost
//! `(r_i − 1)(c_j − 1)` among those at least [`MARKOWITZ_THRESHOLD`] times the largest of their
//! active column gives about half of that, and the static refactorisation and the solves of every
//! later linearisation scale with the factor's size (the refactorisation's multiply-adds fall
//! even faster). This runs only when pivots are chosen (the first factorisation and a re-pivot),
//! so its cost matters little; the dense working copy (`n²` values, structure flags and row and
//! column lists) keeps it allocation-free and simple, which limits it to blocks of at most
//! [`DENSE_PIVOTING_LIMIT`] unknowns (larger blocks keep faer's path).
//!
//! The pattern of the factors is structural: fill is kept even where its value cancels to zero
//! at this point, because the static refactorisation reuses the pattern at other points.

/// Largest block (unknowns) whose pivots are chosen here; larger ones use faer's partial pivoting.
pub const DENSE_PIVOTING_LIMIT: usize = 256;

/// A pivot candidate must be at least this fraction of the largest entry of its active column.
/// Stricter than the 0.1 the static refactorisation accepts, so that the values may drift
/// between linearisations before a kept pivot fails and the factorisation re-pivots; on the
/// flash block the fill is 733 entries at 0.5 against 692 at 0.1 and 752 at 0.9.
pub const MARKOWITZ_THRESHOLD: f64 = 0.5;

/// The dense working copy and the factors of one elimination, in the original row and column
/// numbers: step `k` pivots on `(pivot_row[k], pivot_col[k])` with value `diag[k]`; its column
/// of `L` (multipliers, unit diagonal implied) holds `l_row`/`l_val[l_ptr[k]..l_ptr[k + 1]]` and
/// its row of `U` (without the diagonal) `u_col`/`u_val[u_ptr[k]..u_ptr[k + 1]]`. Every row and
/// column named there is pivoted at a later step.
#[derive(Debug)]
pub struct Markowitz {
    n: usize,
    /// Active values, column-major (`a[j·n + i]`).
    a: Vec<f64>,
    /// Whether `(i, j)` is a structural entry (of the pattern or fill).
    on: Vec<bool>,
    /// Per column `j`, its structural rows `col_rows[j·n..j·n + col_len[j]]` (pivoted ones too).
    col_rows: Vec<u32>,
    col_len: Vec<u32>,
    /// Per row `i`, its structural columns `row_cols[i·n..i·n + row_len[i]]`.
    row_cols: Vec<u32>,
    row_len: Vec<u32>,
    /// Structural entries of each row and column in the active submatrix.
    row_count: Vec<u32>,
    col_count: Vec<u32>,
    row_alive: Vec<bool>,
    col_alive: Vec<bool>,
    pub pivot_row: Vec<u32>,
    pub pivot_col: Vec<u32>,
    pub diag: Vec<f64>,
    pub l_ptr: Vec<usize>,
    pub l_row: Vec<u32>,
    pub l_val: Vec<f64>,
    pub u_ptr: Vec<usize>,
    pub u_col: Vec<u32>,
    pub u_val: Vec<f64>,
}

impl Markowitz {
    /// The working space for `n × n` blocks (`n ≤ DENSE_PIVOTING_LIMIT`), sized once: the
    /// factors can hold a full triangle each, so no factorisation allocates.
    pub fn new(n: usize) -> Self {
        let triangle = n * n.saturating_sub(1) / 2;
        Markowitz {
            n,
            a: vec![0.0; n * n],
            on: vec![false; n * n],
            col_rows: vec![0; n * n],
            col_len: vec![0; n],
            row_cols: vec![0; n * n],
            row_len: vec![0; n],
            row_count: vec![0; n],
            col_count: vec![0; n],
            row_alive: vec![true; n],
            col_alive: vec![true; n],
            pivot_row: vec![0; n],
            pivot_col: vec![0; n],
            diag: vec![0.0; n],
            l_ptr: Vec::with_capacity(n + 1),
            l_row: Vec::with_capacity(triangle),
            l_val: Vec::with_capacity(triangle),
            u_ptr: Vec::with_capacity(n + 1),
            u_col: Vec::with_capacity(triangle),
            u_val: Vec::with_capacity(triangle),
        }
    }

    /// Factorises the CSC matrix (`col_ptr`, `row_idx`, `values`; `n × n`) choosing pivots by
    /// Markowitz cost among the entries at least `threshold` times the largest of their active
    /// column (ties: the relatively larger entry). When no entry is usable (a numerically
    /// singular or non-finite active submatrix) the structural entry of least cost is the pivot
    /// whatever its value, so that the caller's pivot check names the equation and unknown
    /// where the factorisation broke down. Fails, with an active column, only when the active
    /// submatrix has no structural entry left (a structurally singular pattern).
    pub fn factorize(
        &mut self,
        col_ptr: &[usize],
        row_idx: &[usize],
        values: &[f64],
        threshold: f64,
    ) -> Result<(), usize> {
        self.load(col_ptr, row_idx, values);
        for k in 0..self.n {
            let Some((p, q)) = self.choose(threshold) else {
                return Err(self.col_alive.iter().position(|&a| a).unwrap_or(0));
            };
            self.eliminate(k, p, q);
        }
        Ok(())
    }

    /// Clears the previous elimination (only the flags it set) and loads the matrix.
    fn load(&mut self, col_ptr: &[usize], row_idx: &[usize], values: &[f64]) {
        let n = self.n;
        for j in 0..n {
            for &i in &self.col_rows[j * n..j * n + self.col_len[j] as usize] {
                self.on[j * n + i as usize] = false;
            }
        }
        self.col_len.fill(0);
        self.row_len.fill(0);
        self.row_count.fill(0);
        self.col_count.fill(0);
        self.row_alive.fill(true);
        self.col_alive.fill(true);
        for (list, ptr) in [
            (&mut self.l_row, &mut self.l_ptr),
            (&mut self.u_col, &mut self.u_ptr),
        ] {
            list.clear();
            ptr.clear();
            ptr.push(0);
        }
        self.l_val.clear();
        self.u_val.clear();
        for j in 0..n {
            for p in col_ptr[j]..col_ptr[j + 1] {
                let i = row_idx[p];
                if self.on[j * n + i] {
                    self.a[j * n + i] += values[p];
                } else {
                    self.insert(i, j);
                    self.a[j * n + i] = values[p];
                }
            }
        }
    }

    /// Makes `(i, j)` a structural entry (its value is set by the caller).
    fn insert(&mut self, i: usize, j: usize) {
        let n = self.n;
        self.on[j * n + i] = true;
        self.col_rows[j * n + self.col_len[j] as usize] = i as u32;
        self.col_len[j] += 1;
        self.row_cols[i * n + self.row_len[i] as usize] = j as u32;
        self.row_len[i] += 1;
        self.row_count[i] += 1;
        self.col_count[j] += 1;
    }

    /// The active rows of column `j`.
    fn active_rows(&self, j: usize) -> impl Iterator<Item = usize> + '_ {
        let n = self.n;
        self.col_rows[j * n..j * n + self.col_len[j] as usize]
            .iter()
            .map(|&i| i as usize)
            .filter(|&i| self.row_alive[i])
    }

    /// The usable entry of least Markowitz cost; without one, the structural entry of least
    /// cost; None if the active submatrix has no structural entry.
    fn choose(&self, threshold: f64) -> Option<(usize, usize)> {
        let n = self.n;
        // (cost, relative size, row, column) of the best usable and the best structural entry.
        let mut best: Option<(u64, f64, usize, usize)> = None;
        let mut fallback: Option<(u64, usize, usize)> = None;
        for j in (0..n).filter(|&j| self.col_alive[j]) {
            let column = &self.a[j * n..(j + 1) * n];
            let largest = self
                .active_rows(j)
                .fold(0.0f64, |m, i| m.max(column[i].abs()));
            let c = u64::from(self.col_count[j].saturating_sub(1));
            for i in self.active_rows(j) {
                let cost = u64::from(self.row_count[i].saturating_sub(1)) * c;
                if fallback.is_none_or(|(fc, _, _)| cost < fc) {
                    fallback = Some((cost, i, j));
                }
                let v = column[i].abs();
                // Written so that NaN (and a zero or non-finite column) is never usable.
                if !(v > 0.0 && v >= threshold * largest && largest.is_finite()) {
                    continue;
                }
                let relative = v / largest;
                if best.is_none_or(|(bc, br, _, _)| cost < bc || (cost == bc && relative > br)) {
                    best = Some((cost, relative, i, j));
                }
            }
            if best.is_some_and(|(bc, br, _, _)| bc == 0 && br == 1.0) {
                break; // Nothing beats a no-fill pivot that is the largest of its column.
            }
        }
        best.map(|(_, _, i, j)| (i, j))
            .or(fallback.map(|(_, i, j)| (i, j)))
    }

    /// Step `k`: pivots on `(p, q)`, records the column of `L` and the row of `U`, and updates
    /// the active submatrix (with fill).
    fn eliminate(&mut self, k: usize, p: usize, q: usize) {
        let n = self.n;
        self.row_alive[p] = false;
        self.col_alive[q] = false;
        self.pivot_row[k] = p as u32;
        self.pivot_col[k] = q as u32;
        let pivot = self.a[q * n + p];
        self.diag[k] = pivot;
        let u_start = self.u_col.len();
        for &j in &self.row_cols[p * n..p * n + self.row_len[p] as usize] {
            if self.col_alive[j as usize] {
                self.u_col.push(j);
                self.u_val.push(self.a[j as usize * n + p]);
                self.col_count[j as usize] -= 1;
            }
        }
        self.u_ptr.push(self.u_col.len());
        let l_start = self.l_row.len();
        for &i in &self.col_rows[q * n..q * n + self.col_len[q] as usize] {
            if self.row_alive[i as usize] {
                self.l_row.push(i);
                self.l_val.push(self.a[q * n + i as usize] / pivot);
                self.row_count[i as usize] -= 1;
            }
        }
        self.l_ptr.push(self.l_row.len());
        for t in l_start..self.l_row.len() {
            let (i, l) = (self.l_row[t] as usize, self.l_val[t]);
            for s in u_start..self.u_col.len() {
                let (j, u) = (self.u_col[s] as usize, self.u_val[s]);
                if !self.on[j * n + i] {
                    self.insert(i, j);
                    self.a[j * n + i] = 0.0;
                }
                self.a[j * n + i] -= l * u;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Markowitz;

    /// CSC of a dense row-major matrix's non-zero entries.
    fn csc(a: &[Vec<f64>]) -> (Vec<usize>, Vec<usize>, Vec<f64>) {
        let n = a.len();
        let (mut ptr, mut idx, mut val) = (vec![0], Vec::new(), Vec::new());
        for j in 0..n {
            for (i, row) in a.iter().enumerate() {
                if row[j] != 0.0 {
                    idx.push(i);
                    val.push(row[j]);
                }
            }
            ptr.push(idx.len());
        }
        (ptr, idx, val)
    }

    /// `L U` rebuilt from the elimination, as `P A Q` in original numbers: entry (i, j) of
    /// the product for the original row i and column j.
    fn product(m: &Markowitz, n: usize) -> Vec<Vec<f64>> {
        let mut row_pos = vec![0; n];
        let mut col_pos = vec![0; n];
        for k in 0..n {
            row_pos[m.pivot_row[k] as usize] = k;
            col_pos[m.pivot_col[k] as usize] = k;
        }
        // Dense L (unit diagonal) and U over positions.
        let mut l = vec![vec![0.0; n]; n];
        let mut u = vec![vec![0.0; n]; n];
        for k in 0..n {
            l[k][k] = 1.0;
            u[k][k] = m.diag[k];
            for t in m.l_ptr[k]..m.l_ptr[k + 1] {
                let i = row_pos[m.l_row[t] as usize];
                assert!(i > k, "L below the diagonal");
                l[i][k] = m.l_val[t];
            }
            for t in m.u_ptr[k]..m.u_ptr[k + 1] {
                let j = col_pos[m.u_col[t] as usize];
                assert!(j > k, "U above the diagonal");
                u[k][j] = m.u_val[t];
            }
        }
        let mut out = vec![vec![0.0; n]; n];
        for (r, &pr) in m.pivot_row.iter().enumerate() {
            for (c, &pc) in m.pivot_col.iter().enumerate() {
                out[pr as usize][pc as usize] = (0..n).map(|k| l[r][k] * u[k][c]).sum();
            }
        }
        out
    }

    #[test]
    fn the_factors_reproduce_the_matrix_and_respect_the_threshold() {
        let n = 9;
        let a: Vec<Vec<f64>> = (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| {
                        let on = i == j || (i * 5 + j * 3) % 7 == 0 || j == (i + 2) % n;
                        if on {
                            ((i * 11 + j * 7) as f64 * 0.71).sin() + if i == j { 0.1 } else { 0.0 }
                        } else {
                            0.0
                        }
                    })
                    .collect()
            })
            .collect();
        let (ptr, idx, val) = csc(&a);
        let mut m = Markowitz::new(n);
        // Twice: the second run must clear the first one's state.
        for _ in 0..2 {
            m.factorize(&ptr, &idx, &val, 0.5).unwrap();
            let lu = product(&m, n);
            for i in 0..n {
                for j in 0..n {
                    assert!((lu[i][j] - a[i][j]).abs() <= 1e-13, "({i}, {j})");
                }
            }
            // Threshold: no multiplier above 1 / 0.5.
            assert!(
                m.l_val.iter().all(|l| l.abs() <= 2.0 + 1e-15),
                "{:?}",
                m.l_val
            );
        }
    }

    #[test]
    fn an_arrowhead_is_factorised_without_fill_in_any_order() {
        // Dense first row and column, diagonal otherwise: the natural order fills everything,
        // Markowitz pivots the diagonal first and the arrow's corner last.
        let n = 8;
        let a: Vec<Vec<f64>> = (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| match (i, j) {
                        _ if i == j => 4.0 + i as f64,
                        (0, _) | (_, 0) => 1.0,
                        _ => 0.0,
                    })
                    .collect()
            })
            .collect();
        let (ptr, idx, val) = csc(&a);
        let mut m = Markowitz::new(n);
        m.factorize(&ptr, &idx, &val, 0.1).unwrap();
        assert_eq!(m.l_row.len() + m.u_col.len(), idx.len() - n, "no fill");
        let corner = m.pivot_col.iter().position(|&c| c == 0).unwrap();
        assert!(
            corner >= n - 2,
            "the dense column among the last two: {corner}"
        );
    }

    #[test]
    fn a_singular_matrix_gets_a_zero_pivot_and_an_empty_pattern_fails() {
        // Columns 1 and 2 equal: after two steps the last active entry is exactly zero, and it
        // is still taken as the pivot (the caller's check reports it).
        let a = vec![
            vec![1.0, 2.0, 2.0],
            vec![0.0, 1.0, 1.0],
            vec![3.0, 0.5, 0.5],
        ];
        let (ptr, idx, val) = csc(&a);
        let mut m = Markowitz::new(3);
        m.factorize(&ptr, &idx, &val, 0.1).unwrap();
        assert_eq!(m.diag[2], 0.0, "{:?}", m.diag);
        let nan = vec![f64::NAN; val.len()];
        m.factorize(&ptr, &idx, &nan, 0.1).unwrap();
        assert!(m.diag.iter().all(|d| d.is_nan()));
        // Column 1 has no entry: nothing to pivot on at the last step.
        let empty = vec![vec![1.0, 0.0], vec![2.0, 0.0]];
        let (ptr, idx, val) = csc(&empty);
        let mut m = Markowitz::new(2);
        assert_eq!(m.factorize(&ptr, &idx, &val, 0.1), Err(1));
    }
}
