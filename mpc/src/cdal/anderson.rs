//! Safeguarded type-II Anderson acceleration of the CDAL outer map, the technique SCS 3 uses
//! on its ADMM fixed point (Zhang, O'Donoghue & Boyd 2020; Walker & Ni 2011).
//!
//! Why: the multiplier iteration is CDAL's bottleneck (thousands of outer iterations on
//! AFTI-16, `mod.rs`), a slowly contracting fixed-point map x ↦ T(x) on x = (s̃_{1..N}, v, λ̃),
//! one coordinate sweep plus one multiplier step. Anderson extrapolation over the last m
//! residual differences acts like GMRES on its slow modes without touching the problem data,
//! so CDAL stays construction-free: the workspace is m pairs of vectors of the iterate's length.
//!
//! With g = T(x) − x and the m most recent differences ΔF (of g) and ΔG (of T(x)), the next
//! iterate is `T(x) − ΔG γ`, `γ = argmin ‖g − ΔF γ‖₂`, from the m×m normal equations (Gram
//! matrix kept up to date one column at a time, a small Tikhonov term, Cholesky). The
//! safeguard: an extrapolated iterate is kept only if its own residual ‖T(x_aa) − x_aa‖ is no
//! larger than `safeguard` times the residual it was extrapolated from; else the plain step
//! T(x) of that point is restored and the memory cleared (restart). Everything is preallocated.

use std::cmp::Ordering;

/// What [`Anderson::step`] did with the iterate it was given.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Action {
    /// `out` is the plain step T(x) (no history yet, or a singular least-squares problem).
    Plain,
    /// `out` is an extrapolated iterate.
    Extrapolated,
    /// The previous extrapolation raised the residual: `out` is the plain step T(x) of the point
    /// it was extrapolated from, and the memory is cleared.
    Rejected,
}

/// The Anderson workspace for iterates of length `n` and memory `m`.
pub(super) struct Anderson {
    n: usize,
    m: usize,
    safeguard: f64,
    /// Circular column storage, column c at `[c·n .. (c+1)·n]`.
    df: Vec<f64>,
    dg: Vec<f64>,
    /// Gram matrix ΔFᵀΔF over the stored columns (m×m, row-major, slot indices).
    gram: Vec<f64>,
    /// Cholesky factor (m×m), ΔFᵀg (m, slot indices), coefficients γ (m).
    chol: Vec<f64>,
    rhs: Vec<f64>,
    gamma: Vec<f64>,
    /// Residual g and image T(x) of the previous accepted step.
    g_prev: Vec<f64>,
    f_prev: Vec<f64>,
    has_prev: bool,
    /// Stored columns and the slot the next one goes into.
    cols: usize,
    head: usize,
    /// The plain step kept for a rejection, and the residual norm it came with.
    fallback: Vec<f64>,
    ref_norm: f64,
    pending: bool,
    /// Scratch for the residual g of the current step.
    g: Vec<f64>,
    /// Counters since the last [`Anderson::reset`].
    pub extrapolated: usize,
    pub rejected: usize,
}

impl Anderson {
    /// A workspace for iterates of length `n`, memory `m` ≥ 1, accepting an extrapolation when
    /// the residual grows at most by the factor `safeguard`.
    pub fn new(n: usize, m: usize, safeguard: f64) -> Self {
        let m = m.max(1);
        Self {
            n,
            m,
            safeguard,
            df: vec![0.0; n * m],
            dg: vec![0.0; n * m],
            gram: vec![0.0; m * m],
            chol: vec![0.0; m * m],
            rhs: vec![0.0; m],
            gamma: vec![0.0; m],
            g_prev: vec![0.0; n],
            f_prev: vec![0.0; n],
            has_prev: false,
            cols: 0,
            head: 0,
            fallback: vec![0.0; n],
            ref_norm: 0.0,
            pending: false,
            g: vec![0.0; n],
            extrapolated: 0,
            rejected: 0,
        }
    }

    /// Clears the memory (new solve, changed penalty).
    pub fn reset(&mut self) {
        self.clear();
        self.extrapolated = 0;
        self.rejected = 0;
    }

    fn clear(&mut self) {
        self.has_prev = false;
        self.pending = false;
        self.cols = 0;
        self.head = 0;
    }

    /// One accelerated step: `x` is the point the map was evaluated at, `f` = T(x); writes the
    /// next iterate into `out` (length n each).
    pub fn step(&mut self, x: &[f64], f: &[f64], out: &mut [f64]) -> Action {
        let n = self.n;
        debug_assert!(x.len() == n && f.len() == n && out.len() == n);
        let mut norm_sq = 0.0;
        for ((g, a), b) in self.g.iter_mut().zip(f).zip(x) {
            *g = a - b;
            norm_sq += *g * *g;
        }
        let norm = norm_sq.sqrt();
        let within = matches!(
            norm.partial_cmp(&(self.safeguard * self.ref_norm)),
            Some(Ordering::Less | Ordering::Equal)
        );
        if self.pending && !within {
            // The extrapolation did not pay: back to the plain step it replaced.
            self.rejected += 1;
            self.clear();
            out.copy_from_slice(&self.fallback);
            return Action::Rejected;
        }
        self.pending = false;
        if self.has_prev {
            self.push_column(f);
        }
        self.g_prev.copy_from_slice(&self.g);
        self.f_prev.copy_from_slice(f);
        self.has_prev = true;
        out.copy_from_slice(f);
        if self.cols == 0 || norm == 0.0 || !self.solve() {
            return Action::Plain;
        }
        for (col, &gam) in self.dg.chunks_exact(n).zip(&self.gamma[..self.cols]) {
            for (o, d) in out.iter_mut().zip(col) {
                *o -= gam * d;
            }
        }
        if out.iter().any(|v| !v.is_finite()) {
            self.clear();
            out.copy_from_slice(f);
            return Action::Plain;
        }
        self.fallback.copy_from_slice(f);
        self.ref_norm = norm;
        self.pending = true;
        self.extrapolated += 1;
        Action::Extrapolated
    }

    /// Stores ΔF = g − g_prev, ΔG = f − f_prev in the oldest slot and updates the Gram matrix.
    fn push_column(&mut self, f: &[f64]) {
        let (n, m, h) = (self.n, self.m, self.head);
        let col_f = &mut self.df[h * n..(h + 1) * n];
        for ((d, g), gp) in col_f.iter_mut().zip(&self.g).zip(&self.g_prev) {
            *d = g - gp;
        }
        let col_g = &mut self.dg[h * n..(h + 1) * n];
        for ((d, a), b) in col_g.iter_mut().zip(f).zip(&self.f_prev) {
            *d = a - b;
        }
        self.cols = (self.cols + 1).min(m);
        self.head = (h + 1) % m;
        let new = &self.df[h * n..(h + 1) * n];
        for c in 0..self.cols {
            let other = &self.df[c * n..(c + 1) * n];
            let dot = dot(new, other);
            self.gram[h * m + c] = dot;
            self.gram[c * m + h] = dot;
        }
        // ΔFᵀg: g = g_prev + ΔF_h, so the kept columns update by their Gram entry with the
        // new one; only the new column needs a product with g.
        for c in 0..self.cols {
            if c != h {
                self.rhs[c] += self.gram[c * m + h];
            }
        }
        self.rhs[h] = dot(new, &self.g);
    }

    /// γ from (ΔFᵀΔF + δI) γ = ΔFᵀ g (kept up to date by `push_column`) by Cholesky; false if the system is not positive definite.
    fn solve(&mut self) -> bool {
        let (m, k) = (self.m, self.cols);
        let trace: f64 = (0..k).map(|c| self.gram[c * m + c]).sum();
        if !(trace.is_finite() && trace > 0.0) {
            return false;
        }
        let reg = 1e-10 * trace / k as f64;
        for i in 0..k {
            for j in 0..=i {
                let mut sum = self.gram[i * m + j] + if i == j { reg } else { 0.0 };
                for p in 0..j {
                    sum -= self.chol[i * m + p] * self.chol[j * m + p];
                }
                if i == j {
                    if sum.is_nan() || sum <= 0.0 {
                        return false;
                    }
                    self.chol[i * m + i] = sum.sqrt();
                } else {
                    self.chol[i * m + j] = sum / self.chol[j * m + j];
                }
            }
        }
        for i in 0..k {
            let mut sum = self.rhs[i];
            for p in 0..i {
                sum -= self.chol[i * m + p] * self.gamma[p];
            }
            self.gamma[i] = sum / self.chol[i * m + i];
        }
        for i in (0..k).rev() {
            let mut sum = self.gamma[i];
            for p in i + 1..k {
                sum -= self.chol[p * m + i] * self.gamma[p];
            }
            self.gamma[i] = sum / self.chol[i * m + i];
        }
        self.gamma[..k].iter().all(|g| g.is_finite())
    }
}

/// aᵀb with four partial sums (vectorisable; the sums' order is fixed, so it is deterministic).
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    let mut acc = [0.0f64; 4];
    for (x, y) in ca.zip(cb) {
        for l in 0..4 {
            acc[l] += x[l] * y[l];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Iterates x ↦ M x + b with the workspace; returns the iterations to ‖g‖ ≤ 1e-10.
    fn run(m: usize, steps: usize, mat: &[[f64; 3]; 3], b: &[f64; 3], aa: bool) -> usize {
        let mut acc = Anderson::new(3, m, 1.0);
        let mut x = [0.0; 3];
        let (mut f, mut out) = ([0.0; 3], [0.0; 3]);
        for it in 0..steps {
            for i in 0..3 {
                f[i] = b[i] + (0..3).map(|j| mat[i][j] * x[j]).sum::<f64>();
            }
            let res = (0..3).map(|i| (f[i] - x[i]).abs()).fold(0.0, f64::max);
            if res <= 1e-10 {
                return it;
            }
            if aa {
                acc.step(&x, &f, &mut out);
                x = out;
            } else {
                x = f;
            }
        }
        steps
    }

    #[test]
    fn linear_map_converges_in_dimension_plus_one_steps() {
        // A slowly contracting linear map (spectral radius 0.99): plain iteration needs
        // thousands of steps, full-memory Anderson (= GMRES) at most n + 1 plus round-off.
        let mat = [[0.99, 0.0, 0.0], [0.1, 0.5, 0.0], [0.0, 0.2, 0.9]];
        let b = [1.0, -2.0, 0.5];
        let plain = run(3, 100_000, &mat, &b, false);
        let accelerated = run(3, 100_000, &mat, &b, true);
        assert!(plain > 2000, "plain {plain}");
        assert!(accelerated <= 8, "accelerated {accelerated}");
    }

    #[test]
    fn an_extrapolation_that_raises_the_residual_is_rejected() {
        let mut acc = Anderson::new(1, 2, 1.0);
        let mut out = [0.0];
        // Two plain-looking steps of the map x ↦ 0.5x + 1 (fixed point 2): the second
        // extrapolates exactly to the fixed point 2.
        assert_eq!(acc.step(&[0.0], &[1.0], &mut out), Action::Plain);
        assert_eq!(out, [1.0]);
        assert_eq!(acc.step(&[1.0], &[1.5], &mut out), Action::Extrapolated);
        assert!((out[0] - 2.0).abs() < 1e-9);
        // Pretend the map changed and the extrapolated point has a larger residual (|g| = 3
        // against 0.5): rejected, back to the plain step 1.5, memory cleared.
        assert_eq!(acc.step(&[2.0], &[5.0], &mut out), Action::Rejected);
        assert_eq!(out, [1.5]);
        assert_eq!(acc.rejected, 1);
        // After the restart the next step is plain again.
        assert_eq!(acc.step(&[1.5], &[1.75], &mut out), Action::Plain);
        assert_eq!(out, [1.75]);
    }

    #[test]
    fn an_extrapolation_that_lowers_the_residual_is_kept() {
        let mut acc = Anderson::new(1, 2, 1.0);
        let mut out = [0.0];
        acc.step(&[0.0], &[1.0], &mut out);
        acc.step(&[1.0], &[1.5], &mut out);
        // At the fixed point the residual is 0 ≤ 0.5: accepted, and no extrapolation from a
        // zero residual.
        assert_eq!(acc.step(&[2.0], &[2.0], &mut out), Action::Plain);
        assert_eq!(out, [2.0]);
        assert_eq!((acc.extrapolated, acc.rejected), (1, 0));
    }
}
