//! Greedy distance-2 column colouring (Curtis–Powell–Reid grouping).
//!
//! Two columns conflict when some row has entries in both; columns of one colour are pairwise
//! structurally orthogonal, so one seeded direction per colour recovers every entry exactly.
//! Columns are coloured in natural order, each with the smallest colour not used by a column it
//! conflicts with. For banded patterns (1-D distributed models, trays) natural order gives the
//! bandwidth as the colour count, which is optimal. Cost: Σ over rows of (row length)².

use super::SparsityPattern;

/// A colour for every column of a pattern.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Coloring {
    colors: Vec<u32>,
    n_colors: usize,
    /// Columns grouped by colour: `columns[color_ptr[c]..color_ptr[c + 1]]`.
    color_ptr: Vec<usize>,
    columns: Vec<u32>,
}

impl Coloring {
    /// Number of colours used.
    pub fn n_colors(&self) -> usize {
        self.n_colors
    }

    /// The colour of each column.
    pub fn colors(&self) -> &[u32] {
        &self.colors
    }

    /// The columns of colour `c`.
    pub fn columns_of(&self, c: usize) -> &[u32] {
        &self.columns[self.color_ptr[c]..self.color_ptr[c + 1]]
    }

    /// True when no two columns of one colour share a row of `pattern`.
    pub fn is_valid_for(&self, pattern: &SparsityPattern) -> bool {
        if self.colors.len() != pattern.n_cols() {
            return false;
        }
        let mut seen_in_row = vec![u32::MAX; self.n_colors];
        for i in 0..pattern.n_rows() {
            for &j in pattern.row(i) {
                let c = self.colors[j as usize] as usize;
                if seen_in_row[c] == i as u32 {
                    return false;
                }
                seen_in_row[c] = i as u32;
            }
        }
        true
    }
}

/// Colours the columns of `pattern` greedily (distance-2 in the column intersection graph).
pub fn color_columns(pattern: &SparsityPattern) -> Coloring {
    let n = pattern.n_cols();
    let mut colors = vec![u32::MAX; n];
    // forbidden[c] == j marks colour c as taken by a neighbour of column j.
    let mut forbidden: Vec<usize> = Vec::new();
    let mut n_colors = 0usize;
    for j in 0..n {
        for &i in pattern.column(j) {
            for &k in pattern.row(i as usize) {
                let ck = colors[k as usize];
                if ck != u32::MAX {
                    forbidden[ck as usize] = j;
                }
            }
        }
        let c = (0..n_colors)
            .find(|&c| forbidden[c] != j)
            .unwrap_or(n_colors);
        if c == n_colors {
            n_colors += 1;
            forbidden.push(usize::MAX);
        }
        colors[j] = c as u32;
    }
    let mut color_ptr = vec![0usize; n_colors + 1];
    for &c in &colors {
        color_ptr[c as usize + 1] += 1;
    }
    for c in 0..n_colors {
        color_ptr[c + 1] += color_ptr[c];
    }
    let mut next = color_ptr.clone();
    let mut columns = vec![0u32; n];
    for (j, &c) in colors.iter().enumerate() {
        columns[next[c as usize]] = j as u32;
        next[c as usize] += 1;
    }
    Coloring {
        colors,
        n_colors,
        color_ptr,
        columns,
    }
}
