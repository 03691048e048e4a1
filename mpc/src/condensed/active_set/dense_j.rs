//! The dense form of the working-set factors (Goldfarb & Idnani 1983): all of `J = L⁻ᵀQ`
//! (n×n) with `J'HJ = I` and `J₁'N = R`, the form of the solver before the range-space form
//! ([`super::range_q1`]) and of the generated C.
//!
//! Why it stays: below [`super::ActiveSetSettings::range_form_from`] variables it is the
//! cheaper one. `d = J'n` is n dots of the row's leading length, a bound's `J'e_k` a row of J,
//! the Givens sweep that zeroes `d[q+1..]` and the step `J₂d₂` are contiguous loops over
//! columns of length n, and on AFTI-16 (n = 20–40) the working set grows to q ≈ n, where the
//! sweep over the n − q null-space columns is short; the range-space form pays two triangular
//! solves per addition whatever q is.

use super::range_space::forward_solve_columns;
use super::{ActiveSet, Factors, QpData, dot, gaxpy, rotate_columns, rotation_norm};

impl ActiveSet {
    /// Makes J the factor of the (empty) working set, J = J0 = L⁻ᵀ, unless it is current.
    /// J is current whenever the working set is not empty, so this only acts when q = 0.
    fn ensure_j(&mut self) {
        if self.j_current {
            return;
        }
        debug_assert_eq!(self.q, 0);
        self.ensure_j0();
        self.basis.copy_from_slice(&self.j0);
        self.j_current = true;
    }

    /// J0 = L⁻ᵀ of the current factor, unless already formed.
    fn ensure_j0(&mut self) {
        if !self.j0_ready {
            // J0 = L⁻ᵀ: the columns of L⁻¹ by forward substitution (L y = e_c, contiguous axpys
            // down the columns of L, y[..c] = 0), then transposed in place (upper triangular
            // J0; the strict lower triangle ends zero). n³/6 multiply–adds in long loops, where
            // back substitution per entry is n²/2 short dot products.
            let (n, l, j0) = (self.n, &self.l, &mut self.j0);
            j0.fill(0.0);
            for c in 0..n {
                j0[c * n + c] = 1.0;
            }
            // Four columns at a time from the first of them (the others' leading zeros stay).
            for (b, block) in j0.chunks_mut(4 * n).enumerate() {
                forward_solve_columns(l, n, 4 * b, block);
            }
            for c in 0..n {
                for r in c + 1..n {
                    j0.swap(c * n + r, r * n + c);
                }
            }
            self.j0_ready = true;
        }
    }

    /// d = J'n for constraint c on side s, with `d2 = ‖J₂'n‖²` and `‖J'n‖²` (into `wp_norm2`).
    pub(super) fn compute_d_dense(&mut self, qp: &QpData<'_>, c: usize, s: f64) {
        self.ensure_j();
        let (n, q) = (self.n, self.q);
        let j = &self.basis;
        if c < n {
            for i in 0..n {
                self.d[i] = s * j[i * n + c];
            }
        } else {
            let row = c - n;
            let len = qp.row_len[row];
            let a = &qp.a[row * n..row * n + len];
            for i in 0..n {
                self.d[i] = s * dot(&j[i * n..i * n + len], a);
            }
        }
        let mut d2 = 0.0;
        for &di in &self.d[q..n] {
            if di != 0.0 {
                d2 += di * di;
            }
        }
        self.d2 = d2;
        self.wp_norm2 = d2 + self.d[..q].iter().map(|v| v * v).sum::<f64>();
    }

    /// The primal step direction `z = J₂d₂` into `step` (d from [`Self::compute_d_dense`]).
    pub(super) fn step_dense(&mut self) {
        let (n, q) = (self.n, self.q);
        self.step.fill(0.0);
        for i in q..n {
            let di = self.d[i];
            if di != 0.0 {
                let col = &self.basis[i * n..(i + 1) * n];
                for (s, jv) in self.step.iter_mut().zip(col) {
                    *s += di * jv;
                }
            }
        }
    }

    /// Adds a constraint using d = J'n_c: Givens rotations zero d[q+1..], applied to the
    /// columns of J; R gains the column d[0..=q].
    pub(super) fn add_constraint_dense(&mut self) {
        let (n, q) = (self.n, self.q);
        for i in (q + 1..n).rev() {
            let (a, b) = (self.d[i - 1], self.d[i]);
            if b == 0.0 {
                continue;
            }
            let h = rotation_norm(a, b);
            let (cs, sn) = (a / h, b / h);
            self.d[i - 1] = h;
            self.d[i] = 0.0;
            rotate_columns(&mut self.basis, n, i - 1, i, cs, sn);
        }
        self.r[q * n..q * n + q + 1].copy_from_slice(&self.d[..=q]);
    }

    /// `J = L⁻ᵀQ` of the working set from its QR in `hh`, with `Q = H₀H₁⋯H_{q−1}` applied to
    /// the columns of J0 reflector by reflector (`J[:, k..] −= τ (J[:, k..]v)v'`, a [`gaxpy`]
    /// for the product and one axpy per column). R is set by the caller.
    pub(super) fn factors_from_qr_dense(&mut self) {
        let (n, q) = (self.n, self.q);
        self.ensure_j0();
        self.basis.copy_from_slice(&self.j0);
        let w = &mut self.w;
        for k in 0..q {
            let v = &self.hh[k * n + k..(k + 1) * n];
            w.fill(0.0);
            gaxpy(w, v, &self.basis[k * n..], n);
            let tau = self.tau[k];
            for (c, &vc) in v.iter().enumerate() {
                let s = tau * vc;
                if s != 0.0 {
                    let col = &mut self.basis[(k + c) * n..(k + c + 1) * n];
                    for (jv, wv) in col.iter_mut().zip(w.iter()) {
                        *jv -= s * wv;
                    }
                }
            }
        }
        self.j_current = true;
    }
}

/// x of the equality-constrained solve from `w₁ = J₁'g`, `y₁ = R⁻ᵀb` left by
/// `eqp_multipliers`: `x = −H⁻¹g + J₁v` with `v = y₁ + w₁` (H⁻¹g by two triangular solves with
/// L, n²; J₁v 2nq), or, for a large working set (2q > n), the equivalent `x = J₁y₁ − J₂J₂'g`
/// (2n²).
pub(super) fn eqp_primal_dense(
    f: &Factors<'_>,
    g: &[f64],
    x: &mut [f64],
    w: &mut [f64],
    y: &mut [f64],
) {
    let (n, q) = (f.n, f.q);
    let j = f.basis;
    if 2 * q <= n {
        // x = −H⁻¹g: L u = g (column axpys), then L' x = u (column dots).
        x.copy_from_slice(g);
        for k in 0..n {
            let uk = x[k] / f.l[k * n + k];
            x[k] = uk;
            let col = &f.l[k * n + k + 1..(k + 1) * n];
            for (xi, li) in x[k + 1..].iter_mut().zip(col) {
                *xi -= li * uk;
            }
        }
        for k in (0..n).rev() {
            let col = &f.l[k * n + k + 1..(k + 1) * n];
            let s = x[k] - dot(col, &x[k + 1..]);
            x[k] = s / f.l[k * n + k];
        }
        for xi in x.iter_mut() {
            *xi = -*xi;
        }
        // x += J₁v.
        for i in 0..q {
            let vi = y[i] + w[i];
            let col = &j[i * n..(i + 1) * n];
            for (xk, jv) in x.iter_mut().zip(col) {
                *xk += vi * jv;
            }
        }
    } else {
        for i in q..n {
            w[i] = dot(&j[i * n..(i + 1) * n], g);
            y[i] = -w[i];
        }
        x.fill(0.0);
        for i in 0..n {
            let yi = y[i];
            if yi != 0.0 {
                let col = &j[i * n..(i + 1) * n];
                for (xk, jv) in x.iter_mut().zip(col) {
                    *xk += yi * jv;
                }
            }
        }
    }
}
