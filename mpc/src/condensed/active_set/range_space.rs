//! The warm start after a refactorisation, fast path: solve the previous working set's
//! equality-constrained QP directly from a QR factorisation of `L⁻¹N`, and accept it when it is
//! already the optimum.
//!
//! Why: under SL-MPC the Hessian changes every sample, so the Goldfarb–Idnani factors
//! (`J = L⁻ᵀQ`, R) of the previous working set are rebuilt from `J0 = L⁻ᵀ` by re-adding every
//! constraint: one Givens sweep over J per constraint, about `6n(n − i)` flops for the i-th, plus
//! forming J0 (n³/6). With the flash drum's ten saturated input rows at n = 20 that is most of
//! the QP solve — and usually the working set has not changed, so the sweep only reproduces what
//! is known. Here the same KKT point is computed from the same factorisation in exact arithmetic
//! (`L⁻¹N = Q₁R` by Householder, `J₁ = L⁻ᵀQ₁`), without ever forming J: `B = L⁻¹N` (q triangular
//! solves), its QR (≈ 2nq²), then with `u = L⁻¹g`, `[w; u₂] = Q'u`, `y = R⁻ᵀb`:
//! `λ = R⁻¹(y + w)` and `x = L⁻ᵀQ[y; −u₂]` — the formulas of `eqp_solve` with `J = L⁻ᵀQ`.
//!
//! It is accepted only when it is a KKT point to the solver's own tolerances: every bound of the
//! working set finite, no constraint (numerically) dependent (`dependence_tolerance`, as when
//! re-adding), all multipliers non-negative, and no constraint — working set included — violated
//! by more than `primal_tolerance`.
//!
//! When the QR exists but the point is not optimal (a multiplier turned negative or another
//! constraint is violated: the working set changes this sample), the QR is not wasted:
//! [`ActiveSet::factors_from_qr`] turns it into the Goldfarb–Idnani factors of the same working
//! set, `J = J0·H₀H₁⋯H_{q−1}` (q reflectors applied to the columns of J0 = L⁻ᵀ, ≈ 4n²q − 2nq²
//! flops) and R as computed, and the iteration goes on from there. This replaced the Givens
//! re-add on that path (≈ 6n²q − 3nq² plus a `J'n` per constraint, on top of the lost QR):
//! the AFTI-16 SL-MPC samples whose working set shrinks from q = n = 20 paid for both and set
//! the p95. Only a working set the QR cannot take (an infinite bound, a dependent normal) is
//! still re-added by Givens, which skips such constraints. After an accepted solve J and R do
//! not belong to the working set (`factors_stale`); a later solve that reuses the factorisation
//! builds them from the same QR.

use super::{ActiveSet, QpData, dot};

/// How the range-space attempt ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum RangeSpace {
    /// x and λ are the optimum (status `Solved`, residuals set).
    Optimal,
    /// The QR of the working set is in `hh`, but its solution is not optimal: J and R follow
    /// from it ([`ActiveSet::factors_from_qr`]). Working set and multipliers unchanged.
    Factored,
    /// No QR (empty working set, an infinite bound or a dependent normal): re-add by Givens.
    Unusable,
}

impl ActiveSet {
    /// Tries the range-space solve of the current working set (after a refactorisation). In
    /// every case but `Optimal`, nothing of the working set or its multipliers changed and x is
    /// scratch.
    pub(super) fn try_range_space(&mut self, qp: &QpData<'_>) -> RangeSpace {
        let (n, q) = (self.n, self.q);
        if q == 0 || (0..q).any(|i| !self.bound_of(qp, self.active[i], self.side[i]).is_finite()) {
            return RangeSpace::Unusable;
        }
        for i in 0..q {
            self.bvec[i] = self.bound_of(qp, self.active[i], self.side[i]);
        }
        if !self.factor_normals(qp) {
            return RangeSpace::Unusable;
        }
        // u = L⁻¹g, then Q'u = [w; u₂] (Householder reflectors in order).
        let (l, hh) = (&self.l, &self.hh);
        let u = &mut self.step;
        u.copy_from_slice(qp.g);
        forward_solve(l, n, 0, u);
        for k in 0..q {
            reflect(&hh[k * n + k..(k + 1) * n], self.tau[k], &mut u[k..]);
        }
        // y = R⁻ᵀb (forward substitution; R[k][j] = hh[j·n + k] for k < j, R[j][j] = diag).
        let y = &mut self.y;
        for j in 0..q {
            let s = self.bvec[j] - dot(&hh[j * n..j * n + j], &y[..j]);
            y[j] = s / self.hh_diag[j];
        }
        // λ = R⁻¹(y + w) (back substitution by columns), into scratch.
        let lam = &mut self.corr_lam;
        for i in 0..q {
            lam[i] = y[i] + u[i];
        }
        for j in (0..q).rev() {
            let lj = lam[j] / self.hh_diag[j];
            lam[j] = lj;
            for (lk, r) in lam[..j].iter_mut().zip(&hh[j * n..j * n + j]) {
                *lk -= lj * r;
            }
        }
        if lam[..q].iter().any(|&v| v.is_nan() || v < 0.0) {
            return RangeSpace::Factored;
        }
        // x = L⁻ᵀ Q [y; −u₂].
        let z = &mut self.x;
        z[..q].copy_from_slice(&y[..q]);
        for (zi, ui) in z[q..].iter_mut().zip(&u[q..]) {
            *zi = -ui;
        }
        for k in (0..q).rev() {
            reflect(&hh[k * n + k..(k + 1) * n], self.tau[k], &mut z[k..]);
        }
        back_solve_transposed(l, n, z);
        let (worst, violation) = self.most_violated(qp);
        if worst.is_some() || violation.is_nan() || violation > self.settings.primal_tolerance {
            return RangeSpace::Factored;
        }
        self.lambda[..q].copy_from_slice(&self.corr_lam[..q]);
        self.primal_residual = violation.max(0.0);
        self.j_current = false;
        self.factors_stale = true;
        self.compute_dual_residual(qp);
        RangeSpace::Optimal
    }

    /// The solver's factors of the working set from its QR in `hh` (valid for the current
    /// factor L and working set): the basis (dense `J = L⁻ᵀQ` or range-space Q₁, see
    /// [`ActiveSet::factors_from_qr_dense`] and [`ActiveSet::factors_from_qr_range`]) and R as
    /// computed, the same factors as re-adding the working set one constraint at a time.
    pub(super) fn factors_from_qr(&mut self) {
        let (n, q) = (self.n, self.q);
        if self.range_form {
            self.factors_from_qr_range();
        } else {
            self.factors_from_qr_dense();
        }
        for j in 0..q {
            self.r[j * n..j * n + j].copy_from_slice(&self.hh[j * n..j * n + j]);
            self.r[j * n + j] = self.hh_diag[j];
        }
        self.factors_stale = false;
    }

    /// `B = L⁻¹N` of the working set into the columns of `hh`, then its Householder QR in place:
    /// column k holds R[0..k][k] above the diagonal and the reflector `v_k` (not normalised) from
    /// row k on; `hh_diag[k] = R[k][k]`, `tau[k] = 2 / v_k'v_k`. False when a normal is
    /// (numerically) dependent on the ones before it.
    fn factor_normals(&mut self, qp: &QpData<'_>) -> bool {
        let (n, q) = (self.n, self.q);
        for i in 0..q {
            let (c, s) = (self.active[i], self.side[i]);
            let col = &mut self.hh[i * n..(i + 1) * n];
            col.fill(0.0);
            if c < n {
                col[c] = s;
            } else {
                let row = c - n;
                let len = qp.row_len[row];
                for (v, a) in col[..len].iter_mut().zip(&qp.a[row * n..row * n + len]) {
                    *v = s * a;
                }
            }
        }
        forward_solve_columns(&self.l, n, 0, &mut self.hh[..q * n]);
        for i in 0..q {
            let col = &self.hh[i * n..(i + 1) * n];
            self.rv[i] = dot(col, col);
        }
        for k in 0..q {
            let (left, right) = self.hh.split_at_mut((k + 1) * n);
            let v = &mut left[k * n + k..];
            let norm2 = dot(v, v);
            let norm = norm2.sqrt();
            let dn = self.rv[k];
            if dn == 0.0 || norm2 <= self.settings.dependence_tolerance * dn || !norm.is_finite() {
                return false;
            }
            let x0 = v[0];
            let alpha = if x0 > 0.0 { -norm } else { norm };
            // v = x − αe₁, v'v = 2(‖x‖² − αx₀).
            v[0] = x0 - alpha;
            let tau = 1.0 / (norm2 - alpha * x0);
            self.hh_diag[k] = alpha;
            self.tau[k] = tau;
            for j in k + 1..q {
                let col = &mut right[(j - k - 1) * n + k..(j - k) * n];
                reflect(v, tau, col);
            }
        }
        true
    }
}

/// `X ← L⁻¹X` for the columns of X (n each, contiguous; `x[..first] = 0` in every column),
/// four columns per pass: each column of L is loaded once per four right-hand sides, where
/// [`forward_solve`] per column is dominated by loads and loop overhead at n ≈ 20. Each entry
/// sees the same operations in the same order as in [`forward_solve`] (bit-identical results;
/// zero leading entries only subtract exact zeros).
pub(super) fn forward_solve_columns(l: &[f64], n: usize, first: usize, x: &mut [f64]) {
    let mut blocks = x.chunks_exact_mut(4 * n);
    for block in &mut blocks {
        let (x0, rest) = block.split_at_mut(n);
        let (x1, rest) = rest.split_at_mut(n);
        let (x2, x3) = rest.split_at_mut(n);
        for k in first..n {
            let d = l[k * n + k];
            let (a0, a1, a2, a3) = (x0[k] / d, x1[k] / d, x2[k] / d, x3[k] / d);
            (x0[k], x1[k], x2[k], x3[k]) = (a0, a1, a2, a3);
            let lk = &l[k * n + k + 1..(k + 1) * n];
            let rows = x0[k + 1..]
                .iter_mut()
                .zip(&mut x1[k + 1..])
                .zip(&mut x2[k + 1..])
                .zip(&mut x3[k + 1..]);
            for ((((y0, y1), y2), y3), li) in rows.zip(lk) {
                *y0 -= li * a0;
                *y1 -= li * a1;
                *y2 -= li * a2;
                *y3 -= li * a3;
            }
        }
    }
    for col in blocks.into_remainder().chunks_exact_mut(n) {
        forward_solve(l, n, first, col);
    }
}

/// `x ← (I − τvv')x`.
pub(super) fn reflect(v: &[f64], tau: f64, x: &mut [f64]) {
    let s = tau * dot(v, x);
    for (xi, vi) in x.iter_mut().zip(v) {
        *xi -= s * vi;
    }
}

/// `x ← L⁻¹x` for the column-major lower-triangular L (n×n), given `x[..first] = 0`.
pub(super) fn forward_solve(l: &[f64], n: usize, first: usize, x: &mut [f64]) {
    for k in first..n {
        let xk = x[k] / l[k * n + k];
        x[k] = xk;
        if xk != 0.0 {
            for (xi, li) in x[k + 1..].iter_mut().zip(&l[k * n + k + 1..(k + 1) * n]) {
                *xi -= li * xk;
            }
        }
    }
}

/// `x ← L⁻ᵀx` (back substitution with the columns of L as rows of L').
pub(super) fn back_solve_transposed(l: &[f64], n: usize, x: &mut [f64]) {
    for k in (0..n).rev() {
        let s = x[k] - dot(&l[k * n + k + 1..(k + 1) * n], &x[k + 1..]);
        x[k] = s / l[k * n + k];
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::{Lcg, gauss, spd};
    use super::super::{ActiveSet, ActiveSetSettings, QpData};
    use super::{forward_solve, forward_solve_columns};

    #[test]
    fn four_column_forward_solve_is_bit_identical_to_one_column_at_a_time() {
        let n = 11;
        let mut rng = Lcg(7);
        let mut l = vec![0.0; n * n];
        for c in 0..n {
            l[c * n + c] = 1.5 + rng.next();
            for r in c + 1..n {
                l[c * n + r] = rng.next();
            }
        }
        for first in [0, 3] {
            // 7 columns: one block of four and a remainder of three.
            let mut x: Vec<f64> = (0..7 * n).map(|_| rng.next()).collect();
            for col in x.chunks_exact_mut(n) {
                col[..first].fill(0.0);
            }
            let mut one = x.clone();
            for col in one.chunks_exact_mut(n) {
                forward_solve(&l, n, first, col);
            }
            forward_solve_columns(&l, n, first, &mut x);
            assert!(
                x.iter().zip(&one).all(|(a, b)| a.to_bits() == b.to_bits()),
                "first = {first}"
            );
        }
    }

    /// In both forms (dense J, range-space Q₁).
    #[test]
    fn factors_from_the_qr_are_the_factors_of_the_working_set() {
        for range_form_from in [0, usize::MAX] {
            factors_from_the_qr(range_form_from);
        }
    }

    fn factors_from_the_qr(range_form_from: usize) {
        let (n, m) = (9, 6);
        let mut rng = Lcg(42);
        let h = spd(n, &mut rng);
        let g: Vec<f64> = (0..n).map(|_| rng.next()).collect();
        let a: Vec<f64> = (0..m * n).map(|_| rng.next()).collect();
        let row_len: Vec<usize> = (0..m).map(|r| n - r).collect();
        let mut a_masked = a.clone();
        for r in 0..m {
            a_masked[r * n + row_len[r]..(r + 1) * n].fill(0.0);
        }
        let (lb, ub) = (vec![-0.1; n], vec![0.2; n]);
        let (lba, uba) = (vec![-0.3; m], vec![0.4; m]);
        let qp = QpData {
            h: &h,
            g: &g,
            lb: &lb,
            ub: &ub,
            a: &a_masked,
            lba: &lba,
            uba: &uba,
            row_len: &row_len,
        };
        // Working set: bounds 2 (lower) and 5 (upper), rows 0 (upper), 3 and 4 (lower).
        let ws = [(2, 1.0), (5, -1.0), (n, -1.0), (n + 3, 1.0), (n + 4, 1.0)];
        let q = ws.len();
        let settings = ActiveSetSettings {
            range_form_from,
            ..Default::default()
        };
        let mut s = ActiveSet::new(n, m, settings);
        assert!(s.factorise(&qp));
        for (i, &(c, side)) in ws.iter().enumerate() {
            s.active[i] = c;
            s.side[i] = side;
            s.state[c] = if side > 0.0 { 1 } else { -1 };
        }
        s.q = q;
        assert!(s.factor_normals(&qp));
        s.factors_from_qr();
        let normal = |c: usize, side: f64| -> Vec<f64> {
            let mut v = vec![0.0; n];
            if c < n {
                v[c] = side;
            } else {
                for k in 0..n {
                    v[k] = side * a_masked[(c - n) * n + k];
                }
            }
            v
        };
        let normals: Vec<Vec<f64>> = ws.iter().map(|&(c, side)| normal(c, side)).collect();
        super::super::tests::assert_factors(&s, &h, &normals, 1e-12);
        // The working-set minimiser from these factors against a dense KKT solve.
        s.solve_working_set(&qp);
        let dim = n + q;
        let mut kkt = vec![vec![0.0; dim + 1]; dim];
        for i in 0..n {
            for k in 0..n {
                kkt[i][k] = h[k * n + i];
            }
            kkt[i][dim] = -g[i];
        }
        for (j, &(c, side)) in ws.iter().enumerate() {
            let nv = normal(c, side);
            for i in 0..n {
                kkt[i][n + j] = -nv[i];
                kkt[n + j][i] = nv[i];
            }
            kkt[n + j][dim] = s.bound_of(&qp, c, side);
        }
        let sol = gauss(kkt);
        for i in 0..n {
            assert!((s.x[i] - sol[i]).abs() < 1e-10, "x[{i}]");
        }
        for j in 0..q {
            assert!((s.lambda[j] - sol[n + j]).abs() < 1e-10, "λ[{j}]");
        }
    }
}
