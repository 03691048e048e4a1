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
//! by more than `primal_tolerance`. Otherwise the caller re-adds the working set as before
//! (the work here is then lost, ≈ a third of the re-add). After an accepted solve J and R do not
//! belong to the working set (`factors_stale`); a later solve that reuses the factorisation
//! rebuilds them by re-adding.

use super::{ActiveSet, QpData, dot};

impl ActiveSet {
    /// Tries the range-space solve of the current working set (after a refactorisation). True:
    /// x and λ are the optimum (status `Solved`, residuals set). False: nothing of the working
    /// set or its multipliers changed; x is scratch.
    pub(super) fn try_range_space(&mut self, qp: &QpData<'_>) -> bool {
        let (n, q) = (self.n, self.q);
        if q == 0 || (0..q).any(|i| !self.bound_of(qp, self.active[i], self.side[i]).is_finite()) {
            return false;
        }
        for i in 0..q {
            self.bvec[i] = self.bound_of(qp, self.active[i], self.side[i]);
        }
        if !self.factor_normals(qp) {
            return false;
        }
        // u = L⁻¹g, then Q'u = [w; u₂] (Householder reflectors in order).
        let (l, hh) = (&self.l, &self.j);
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
            return false;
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
            return false;
        }
        self.lambda[..q].copy_from_slice(&self.corr_lam[..q]);
        self.primal_residual = violation.max(0.0);
        self.j_current = false;
        self.factors_stale = true;
        self.compute_dual_residual(qp);
        true
    }

    /// `B = L⁻¹N` of the working set into the columns of `j`, then its Householder QR in place:
    /// column k holds R[0..k][k] above the diagonal and the reflector `v_k` (not normalised) from
    /// row k on; `hh_diag[k] = R[k][k]`, `tau[k] = 2 / v_k'v_k`. False when a normal is
    /// (numerically) dependent on the ones before it.
    fn factor_normals(&mut self, qp: &QpData<'_>) -> bool {
        let (n, q) = (self.n, self.q);
        for i in 0..q {
            let (c, s) = (self.active[i], self.side[i]);
            let col = &mut self.j[i * n..(i + 1) * n];
            col.fill(0.0);
            let first = if c < n {
                col[c] = s;
                c
            } else {
                let row = c - n;
                let len = qp.row_len[row];
                for (v, a) in col[..len].iter_mut().zip(&qp.a[row * n..row * n + len]) {
                    *v = s * a;
                }
                0
            };
            forward_solve(&self.l, n, first, col);
            self.rv[i] = dot(col, col);
        }
        for k in 0..q {
            let (left, right) = self.j.split_at_mut((k + 1) * n);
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

/// `x ← (I − τvv')x`.
fn reflect(v: &[f64], tau: f64, x: &mut [f64]) {
    let s = tau * dot(v, x);
    for (xi, vi) in x.iter_mut().zip(v) {
        *xi -= s * vi;
    }
}

/// `x ← L⁻¹x` for the column-major lower-triangular L (n×n), given `x[..first] = 0`.
fn forward_solve(l: &[f64], n: usize, first: usize, x: &mut [f64]) {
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
fn back_solve_transposed(l: &[f64], n: usize, x: &mut [f64]) {
    for k in (0..n).rev() {
        let s = x[k] - dot(&l[k * n + k + 1..(k + 1) * n], &x[k + 1..]);
        x[k] = s / l[k * n + k];
    }
}
