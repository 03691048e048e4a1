//! The range-space form of the working-set factors, for large QPs: only `Q₁` (n×q) and R with
//! `L⁻¹N = Q₁R` are kept (the Goldfarb–Idnani `J₁ = L⁻ᵀQ₁`; J₂ is never formed).
//!
//! Why: the dense form ([`super::dense_j`]) keeps all of `J = L⁻ᵀQ` (n×n), and adding a
//! constraint costs `J'n` (n·len) plus a Givens sweep over the n − q null-space columns of J
//! (≈ 6n(n − q) flops) plus the step `J₂d₂` (2n(n − q)). On the mass–spring chains (n = 80–320,
//! q ≈ 5–30) that sweep was the per-addition cost that set the p95 (BENCHMARKS.md, "condensed
//! path"). Here an addition is `w = L⁻¹n` (one triangular solve), `d₁ = Q₁'w`,
//! `u = w − Q₁d₁` (classical Gram–Schmidt, repeated once when more than half of ‖w‖ cancels:
//! "twice is enough", Daniel, Gragg, Kaufman & Stewart 1976, so that Q₁ stays orthonormal to
//! rounding), the step `z = L⁻ᵀu` (a second triangular solve), and the new column `u/‖u‖`:
//! ≈ n² + 2nq (4nq repeated). `‖u‖² = ‖J₂'n‖²` and `‖w‖² = ‖J'n‖²`, so the dependence test, the
//! step length and the dual step are those of the dense form in exact arithmetic. Removals are
//! the same Givens on R's subdiagonal, applied to the q columns of Q₁. The equality-constrained
//! solve uses `gt = L⁻¹g` (formed once per solve): `w₁ = Q₁'gt`, `x = L⁻ᵀ(Q₁v − gt)`.
//!
//! Below [`super::ActiveSetSettings::range_form_from`] variables the dense form is used: at
//! n = 20–40 its sweeps are short contiguous loops, while the two triangular solves per
//! addition are short dot products and axpys dominated by loop overhead, and the working sets
//! of AFTI-16 (q up to n) make `n − q` small (callgrind in BENCHMARKS.md). The flop counts per
//! addition cross at q ≈ 0.6n, so the size threshold is a compromise: AFTI-16 at T = 40–50
//! (n = 80–100) is slower at p95 in this form, the mass–spring chains from n = 60 faster.

use super::range_space::{back_solve_transposed, forward_solve, reflect};
use super::{ActiveSet, Factors, QpData, dot, gaxpy};

impl ActiveSet {
    /// `d₁ = J₁'n = Q₁'w` into `d[..q]` for constraint c on side s, with `w = L⁻¹n` (cached in
    /// `wp` while c is retried after blocking drops; its squared norm is `‖J'n‖²`), and the
    /// remainder `u = w − Q₁d₁` with `d2 = ‖u‖² = ‖J₂'n‖²`.
    pub(super) fn compute_d_range(&mut self, qp: &QpData<'_>, c: usize, s: f64) {
        let (n, q) = (self.n, self.q);
        if self.wp_of != Some((c, s)) {
            let w = &mut self.wp;
            w.fill(0.0);
            let first = if c < n {
                w[c] = s;
                c
            } else {
                let row = c - n;
                let len = qp.row_len[row];
                for (wv, a) in w[..len].iter_mut().zip(&qp.a[row * n..row * n + len]) {
                    *wv = s * a;
                }
                0
            };
            forward_solve(&self.l, n, first, w);
            self.wp_norm2 = dot(w, w);
            self.wp_of = Some((c, s));
        }
        self.u.copy_from_slice(&self.wp);
        self.d[..q].fill(0.0);
        let mut norm2 = self.wp_norm2;
        for pass in 0..2 {
            let coef = &mut self.rv;
            for i in 0..q {
                let e = dot(&self.basis[i * n..(i + 1) * n], &self.u);
                self.d[i] += e;
                coef[i] = -e;
            }
            gaxpy(&mut self.u, &coef[..q], &self.basis, n);
            let before = norm2;
            norm2 = dot(&self.u, &self.u);
            // DGKS criterion: a second pass when ‖u‖ < ‖w‖/√2.
            if q == 0 || pass == 1 || norm2 > 0.5 * before {
                break;
            }
        }
        self.d2 = norm2;
    }

    /// Adds c (side s) from [`Self::compute_d_range`] of the same constraint and working set:
    /// Q₁ gains the column `u/‖u‖`, R the column `[d₁; ‖u‖]`.
    pub(super) fn add_constraint_range(&mut self, c: usize, s: f64) {
        let (n, q) = (self.n, self.q);
        debug_assert_eq!(self.wp_of, Some((c, s)));
        let h = self.d2.sqrt();
        let inv = 1.0 / h;
        for (qv, uv) in self.basis[q * n..(q + 1) * n].iter_mut().zip(&self.u) {
            *qv = uv * inv;
        }
        self.r[q * n..q * n + q].copy_from_slice(&self.d[..q]);
        self.r[q * n + q] = h;
    }

    /// The primal step direction `z = J₂J₂'n = L⁻ᵀu` into `step`.
    pub(super) fn step_range(&mut self) {
        self.step.copy_from_slice(&self.u);
        back_solve_transposed(&self.l, self.n, &mut self.step);
    }

    /// Q₁ of the working set from its QR in `hh` (valid for the current factor L and working
    /// set): `Q₁ = H₀H₁⋯H_{q−1}[I_q; 0]`, accumulated backwards (reflector k only touches rows
    /// k.. of columns k..q: ≈ 4nq² flops, where the dense form's `J = J0·H₀⋯H_{q−1}` costs
    /// ≈ 4n²q and needs J0 = L⁻ᵀ). R is set by the caller.
    pub(super) fn factors_from_qr_range(&mut self) {
        let (n, q) = (self.n, self.q);
        let qf = &mut self.basis[..q * n];
        qf.fill(0.0);
        for j in 0..q {
            qf[j * n + j] = 1.0;
        }
        for k in (0..q).rev() {
            let v = &self.hh[k * n + k..(k + 1) * n];
            for j in k..q {
                reflect(v, self.tau[k], &mut qf[j * n + k..(j + 1) * n]);
            }
        }
    }

    /// ‖L⁻¹‖_F (= ‖J‖_F for any working set), formed on first use after each factorisation
    /// from the columns of L⁻¹ (n³/6; only the rare [`Self::resolvable`] test needs it).
    pub(super) fn inverse_frobenius(&mut self) -> f64 {
        if self.inv_frobenius.is_nan() {
            let n = self.n;
            let mut sum = 0.0;
            for c in 0..n {
                let col = &mut self.scratch;
                col.fill(0.0);
                col[c] = 1.0;
                forward_solve(&self.l, n, c, col);
                sum += dot(&col[c..], &col[c..]);
            }
            self.inv_frobenius = sum.sqrt();
        }
        self.inv_frobenius
    }
}

/// x of the equality-constrained solve from `w₁ = Q₁'gt`, `y₁ = R⁻ᵀb` (left by
/// `eqp_multipliers`; `gt = L⁻¹g`): `x = L⁻ᵀ(Q₁v − gt)` with `v = y₁ + w₁` (left in w), one
/// [`gaxpy`] and a back substitution (n²/2 + nq).
pub(super) fn eqp_primal_range(
    f: &Factors<'_>,
    gt: &[f64],
    x: &mut [f64],
    w: &mut [f64],
    y: &[f64],
) {
    let (n, q) = (f.n, f.q);
    for (wi, yi) in w[..q].iter_mut().zip(&y[..q]) {
        *wi += yi;
    }
    for (xi, gi) in x.iter_mut().zip(gt) {
        *xi = -gi;
    }
    gaxpy(x, &w[..q], f.basis, n);
    back_solve_transposed(f.l, n, x);
}
