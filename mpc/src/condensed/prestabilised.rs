//! Pre-stabilised condensing: the condensed QP written in the moves' deviation from a
//! stabilising state feedback, `ΔU_t = K X̂_t + v_t`, for models whose open-loop condensing is
//! numerically hopeless (an unstable `Ad` over a long horizon).
//!
//! Why: the open-loop prediction matrix holds `Â^k B̂`, so an unstable pole ρ > 1 puts ρ^T into
//! Γ and ρ^{2T} into `Hc = Γ'W̄Γ + R̄` (AFTI-16 over T = 50: cond(Hc) ≈ 1e15, the active set
//! then fails or returns inaccurate moves). With `Â_K = Â + B̂K` stable, the predictions
//! `X̂_{t+1} = Â_K X̂_t + B̂ v_t + ê` only hold powers of `Â_K`, whose norms stay bounded. The map
//! `z ↔ v` is affine and invertible for a given `X̂_0` (block lower triangular with identity
//! diagonal blocks), so the QP in v is the same problem: same optimum, same active constraints.
//! K is the gain of the infinite-horizon LQR of the problem's own weights (`Q = Ĉ'WyĈ + εI`,
//! `R = WΔu`), from the Riccati recursion iterated to convergence; with it the Hessian in v is
//! nearly block diagonal (`R + B̂'PB̂` per stage, exactly so with the terminal cost P) and its
//! condition number is small whatever the horizon.
//!
//! What it costs: the ΔU box becomes general rows (`ΔU_t = ΔU^free_t + Σ_j D_{t−j} v_j`), so
//! the QP has T·(2nu + ny) rows instead of T·(nu + ny) rows and T·nu simple bounds. Everything
//! else keeps the block Toeplitz structure of [`super::condense`]: with the stage "outputs"
//! `[δY_{t+1}; ΔU_t]` weighted by `blkdiag(Wy, WΔu)`, the Markov blocks are
//! `Y_k = Ĉ Â_K^k B̂`, `D_0 = I`, `D_k = K Â_K^{k−1} B̂`, the cumulative inputs
//! `U_k = [0 I] Â_K^k B̂`, and the Hessian follows from the same backward block recursion.
//!
//! Row layout: the cumulative-input rows (T·nu), the output rows (T·ny) — both as in
//! [`super::CondensedQp`], so a working set on them keeps its meaning — then the move rows
//! (T·nu). The variables have no simple bounds. Move blocking (`p.control_horizon` = Tc < T)
//! makes the move rows of stages Tc.. equality rows `ΔU_t = K X̂_t + v_t = 0`; soft output
//! bounds extend v by slacks ([`super::SoftCondensedQp::over_stabilised`]). Nothing allocates after
//! [`StabilisedQp::new`].

use super::active_set::{QpData, dot};
use crate::MpcProblem;

/// Relative regularisation of the LQR state weight, `ε = EPS_REL · max(max diag Q, max diag R)`,
/// so that the Riccati recursion has a stabilising limit even for modes the outputs do not see.
const EPS_REL: f64 = 1e-6;
/// Riccati recursion: stop when successive gains differ by at most this (relative, max norm).
/// The gain, not P, is what matters: P converges at the rate of the slowest closed-loop mode
/// (weakly weighted marginal modes: thousands of iterations), K much sooner.
const RICCATI_RTOL: f64 = 1e-9;
/// Riccati recursion: at most this many iterations (any K gives an equivalent QP; a converged
/// one only gives the best conditioned one).
const RICCATI_MAX_ITER: usize = 500;

/// The pre-stabilised condensed QP `min ½ v'Hv + g'v + c  s.t.  lbA ≤ A v ≤ ubA` of one sample.
#[derive(Clone, Debug)]
pub struct StabilisedQp {
    /// Number of decision variables T·nu.
    pub n: usize,
    /// Number of general rows T·(2nu + ny).
    pub m: usize,
    /// Hessian (n×n, column-major, both triangles stored).
    pub h: Vec<f64>,
    /// Linear term (n).
    pub g: Vec<f64>,
    /// Constant term: `½ v'Hv + g'v + constant` is the MPC cost J.
    pub constant: f64,
    /// Simple bounds on v: all infinite (the ΔU box is in the move rows).
    pub lb: Vec<f64>,
    /// See `lb`.
    pub ub: Vec<f64>,
    /// General rows (m×n, row-major): cumulative inputs, outputs, moves.
    pub a: Vec<f64>,
    /// Lower bounds of the rows.
    pub lba: Vec<f64>,
    /// Upper bounds of the rows.
    pub uba: Vec<f64>,
    /// Leading non-zero length of each row.
    pub row_len: Vec<usize>,
    nx: usize,
    nu: usize,
    ny: usize,
    horizon: usize,
    /// Augmented state dimension nx + nu.
    ns: usize,
    /// Â (ns×ns), B̂ (ns×nu), Â_K (ns×ns), K (nu×ns), row-major.
    a_hat: Vec<f64>,
    b_hat: Vec<f64>,
    a_cl: Vec<f64>,
    gain: Vec<f64>,
    /// Riccati workspace: Q, P and its next iterate (ns×ns), P B̂ (ns×nu), B̂'PÂ (nu×ns),
    /// R + B̂'PB̂ and its Cholesky factor (nu×nu), Â'P (ns×ns), the previous gain (nu×ns).
    q: Vec<f64>,
    gain_prev: Vec<f64>,
    p: Vec<f64>,
    p_next: Vec<f64>,
    pb: Vec<f64>,
    f: Vec<f64>,
    s: Vec<f64>,
    at_p: Vec<f64>,
    /// Markov blocks per k (row-major, `(ny + 2nu)×nu`): rows Y_k, D_k, U_k.
    markov: Vec<f64>,
    /// The weighted cost part per k (`(ny + nu)×nu`): Wy Y_k, WΔu D_k.
    w_markov: Vec<f64>,
    s_cur: Vec<f64>,
    s_next: Vec<f64>,
    /// Free response per stage `[δY_{t+1} − δr; ΔU_t; δU_t]` (T·(ny + 2nu)).
    free: Vec<f64>,
    x_cur: Vec<f64>,
    x_next: Vec<f64>,
    riccati_iterations: usize,
}

impl StabilisedQp {
    /// The QP as the active-set solver takes it (borrowed).
    pub fn data(&self) -> QpData<'_> {
        QpData {
            h: &self.h,
            g: &self.g,
            lb: &self.lb,
            ub: &self.ub,
            a: &self.a,
            lba: &self.lba,
            uba: &self.uba,
            row_len: &self.row_len,
        }
    }

    /// A workspace for problems with the dimensions of `p` (nothing computed yet).
    pub fn new(p: &MpcProblem) -> Self {
        let (nx, nu, ny, t) = (p.nx(), p.nu(), p.ny(), p.horizon);
        let ns = nx + nu;
        let n = t * nu;
        let m = t * (2 * nu + ny);
        let rows = ny + 2 * nu;
        Self {
            n,
            m,
            h: vec![0.0; n * n],
            g: vec![0.0; n],
            constant: 0.0,
            lb: vec![f64::NEG_INFINITY; n],
            ub: vec![f64::INFINITY; n],
            a: vec![0.0; m * n],
            lba: vec![0.0; m],
            uba: vec![0.0; m],
            row_len: vec![0; m],
            nx,
            nu,
            ny,
            horizon: t,
            ns,
            a_hat: vec![0.0; ns * ns],
            b_hat: vec![0.0; ns * nu],
            a_cl: vec![0.0; ns * ns],
            gain: vec![0.0; nu * ns],
            q: vec![0.0; ns * ns],
            gain_prev: vec![0.0; nu * ns],
            p: vec![0.0; ns * ns],
            p_next: vec![0.0; ns * ns],
            pb: vec![0.0; ns * nu],
            f: vec![0.0; nu * ns],
            s: vec![0.0; nu * nu],
            at_p: vec![0.0; ns * ns],
            markov: vec![0.0; t * rows * nu],
            w_markov: vec![0.0; t * (ny + nu) * nu],
            s_cur: vec![0.0; ns * nu],
            s_next: vec![0.0; ns * nu],
            free: vec![0.0; t * rows],
            x_cur: vec![0.0; ns],
            x_next: vec![0.0; ns],
            riccati_iterations: 0,
        }
    }

    /// The stabilising gain K (nu×ns, row-major) of the last matrix build.
    pub fn gain(&self) -> &[f64] {
        &self.gain
    }

    /// Riccati iterations of the last matrix build.
    pub fn riccati_iterations(&self) -> usize {
        self.riccati_iterations
    }

    /// Spectral radius of `Â_K`, as `‖Â_K^k‖_F^{1/k}` at k = 2^24 (repeated squaring of a
    /// normalised copy; for tests and diagnostics, allocates).
    pub fn closed_loop_growth(&self) -> f64 {
        let ns = self.ns;
        let mut m = self.a_cl.clone();
        let mut log_scale = 0.0;
        for _ in 0..24 {
            let mut sq = vec![0.0; ns * ns];
            for i in 0..ns {
                for j in 0..ns {
                    sq[i * ns + j] = (0..ns).map(|l| m[i * ns + l] * m[l * ns + j]).sum();
                }
            }
            let norm = sq
                .iter()
                .map(|v| v * v)
                .sum::<f64>()
                .sqrt()
                .max(f64::MIN_POSITIVE);
            m = sq.iter().map(|v| v / norm).collect();
            log_scale = 2.0 * log_scale + norm.ln();
        }
        (log_scale / f64::from(1u32 << 24)).exp()
    }

    /// Rebuilds the gain and the matrices (when `matrices_changed`) and the vectors (always) for
    /// `p`, which must have this workspace's dimensions. False when no gain could be computed
    /// (non-finite data); the QP is then not usable.
    pub fn update(&mut self, p: &MpcProblem, matrices_changed: bool) -> bool {
        if matrices_changed && !self.build_matrices(p) {
            return false;
        }
        self.build_vectors(p);
        true
    }

    /// The moves ΔU (T·nu) of the decision v: `ΔU_t = ΔU^free_t + Σ_{j ≤ t} D_{t−j} v_j`.
    pub fn moves(&self, v: &[f64], du: &mut [f64]) {
        let (nu, ny, t) = (self.nu, self.ny, self.horizon);
        let rows = ny + 2 * nu;
        let blk = rows * nu;
        for s in 0..t {
            for c in 0..nu {
                let mut acc = self.free[s * rows + ny + c];
                for j in 0..=s {
                    let d = &self.markov
                        [(s - j) * blk + (ny + c) * nu..(s - j) * blk + (ny + c + 1) * nu];
                    acc += dot(d, &v[j * nu..(j + 1) * nu]);
                }
                du[s * nu + c] = acc;
            }
        }
    }

    /// The decision v of the moves ΔU (the inverse of [`moves`](Self::moves), forward
    /// substitution; D_0 = I).
    pub fn decision(&self, du: &[f64], v: &mut [f64]) {
        let (nu, ny, t) = (self.nu, self.ny, self.horizon);
        let rows = ny + 2 * nu;
        let blk = rows * nu;
        for s in 0..t {
            for c in 0..nu {
                let mut acc = du[s * nu + c] - self.free[s * rows + ny + c];
                for j in 0..s {
                    let d = &self.markov
                        [(s - j) * blk + (ny + c) * nu..(s - j) * blk + (ny + c + 1) * nu];
                    acc -= dot(d, &v[j * nu..(j + 1) * nu]);
                }
                v[s * nu + c] = acc;
            }
        }
    }

    fn build_matrices(&mut self, p: &MpcProblem) -> bool {
        let (nx, nu, ns) = (self.nx, self.nu, self.ns);
        // Â = [[Ad, Bd], [0, I]], B̂ = [Bd; I].
        self.a_hat.fill(0.0);
        self.b_hat.fill(0.0);
        for i in 0..nx {
            for j in 0..nx {
                self.a_hat[i * ns + j] = p.Ad[(i, j)];
            }
            for c in 0..nu {
                self.a_hat[i * ns + nx + c] = p.Bd[(i, c)];
                self.b_hat[i * nu + c] = p.Bd[(i, c)];
            }
        }
        for c in 0..nu {
            self.a_hat[(nx + c) * ns + nx + c] = 1.0;
            self.b_hat[(nx + c) * nu + c] = 1.0;
        }
        if !self.lqr_gain(p) {
            return false;
        }
        // Â_K = Â + B̂K.
        for i in 0..ns {
            for j in 0..ns {
                let mut s = self.a_hat[i * ns + j];
                for c in 0..nu {
                    s += self.b_hat[i * nu + c] * self.gain[c * ns + j];
                }
                self.a_cl[i * ns + j] = s;
            }
        }
        self.build_markov(p);
        self.build_hessian();
        self.build_rows();
        true
    }

    /// K = −(R + B̂'PB̂)⁻¹ B̂'PÂ with P from the Riccati recursion
    /// `P ← Q + Â'PÂ − Â'PB̂ (R + B̂'PB̂)⁻¹ B̂'PÂ`, started at P = Q.
    fn lqr_gain(&mut self, p: &MpcProblem) -> bool {
        let (nx, nu, ny, ns) = (self.nx, self.nu, self.ny, self.ns);
        // Q = Ĉ'WyĈ + εI (Ĉ = [Cd 0]).
        self.q.fill(0.0);
        for i in 0..nx {
            for j in 0..nx {
                let mut s = 0.0;
                for a in 0..ny {
                    for b in 0..ny {
                        s += p.Cd[(a, i)] * p.Wy[(a, b)] * p.Cd[(b, j)];
                    }
                }
                self.q[i * ns + j] = s;
            }
        }
        let mut scale: f64 = 0.0;
        for i in 0..ns {
            scale = scale.max(self.q[i * ns + i]);
        }
        for c in 0..nu {
            scale = scale.max(p.Wdu[(c, c)]);
        }
        let eps = EPS_REL * scale;
        for i in 0..ns {
            self.q[i * ns + i] += eps;
        }
        self.p.copy_from_slice(&self.q);
        self.riccati_iterations = 0;
        if !self.gain_of_p(p) {
            return false;
        }
        loop {
            self.riccati_iterations += 1;
            // P_next = Q + Â'PÂ + F'K (F = B̂'PÂ, K = −S⁻¹F).
            for i in 0..ns {
                for j in 0..ns {
                    let mut s = 0.0;
                    for l in 0..ns {
                        s += self.a_hat[l * ns + i] * self.p[l * ns + j];
                    }
                    self.at_p[i * ns + j] = s;
                }
            }
            let mut size: f64 = 0.0;
            for i in 0..ns {
                for j in 0..=i {
                    let mut s = self.q[i * ns + j];
                    for l in 0..ns {
                        s += self.at_p[i * ns + l] * self.a_hat[l * ns + j];
                    }
                    for c in 0..nu {
                        s += self.f[c * ns + i] * self.gain[c * ns + j];
                    }
                    self.p_next[i * ns + j] = s;
                    self.p_next[j * ns + i] = s;
                    size = size.max(s.abs());
                }
            }
            if !size.is_finite() {
                return false;
            }
            std::mem::swap(&mut self.p, &mut self.p_next);
            self.gain_prev.copy_from_slice(&self.gain);
            if !self.gain_of_p(p) {
                return false;
            }
            let (mut diff, mut scale): (f64, f64) = (0.0, 0.0);
            for (k, k_prev) in self.gain.iter().zip(&self.gain_prev) {
                diff = diff.max((k - k_prev).abs());
                scale = scale.max(k.abs());
            }
            if diff <= RICCATI_RTOL * scale || self.riccati_iterations >= RICCATI_MAX_ITER {
                return true;
            }
        }
    }

    /// F = B̂'PÂ, S = R + B̂'PB̂ = LL', K = −S⁻¹F for the current P. False if S is not
    /// numerically positive definite.
    fn gain_of_p(&mut self, p: &MpcProblem) -> bool {
        let (nu, ns) = (self.nu, self.ns);
        for i in 0..ns {
            for c in 0..nu {
                let mut s = 0.0;
                for l in 0..ns {
                    s += self.p[i * ns + l] * self.b_hat[l * nu + c];
                }
                self.pb[i * nu + c] = s;
            }
        }
        for c in 0..nu {
            for j in 0..ns {
                let mut s = 0.0;
                for l in 0..ns {
                    s += self.pb[l * nu + c] * self.a_hat[l * ns + j];
                }
                self.f[c * ns + j] = s;
            }
            for d in 0..nu {
                let mut s = p.Wdu[(c, d)];
                for l in 0..ns {
                    s += self.b_hat[l * nu + c] * self.pb[l * nu + d];
                }
                self.s[c * nu + d] = s;
            }
        }
        if !cholesky_in_place(&mut self.s, nu) {
            return false;
        }
        for j in 0..ns {
            // Solve L L' k = −F[:, j] into column j of K.
            for c in 0..nu {
                let mut s = -self.f[c * ns + j];
                for d in 0..c {
                    s -= self.s[c * nu + d] * self.gain[d * ns + j];
                }
                self.gain[c * ns + j] = s / self.s[c * nu + c];
            }
            for c in (0..nu).rev() {
                let mut s = self.gain[c * ns + j];
                for d in c + 1..nu {
                    s -= self.s[d * nu + c] * self.gain[d * ns + j];
                }
                self.gain[c * ns + j] = s / self.s[c * nu + c];
            }
        }
        true
    }

    /// S_0 = B̂, S_k = Â_K S_{k−1}; Y_k = Ĉ S_k, D_0 = I, D_k = K S_{k−1}, U_k = [0 I] S_k.
    fn build_markov(&mut self, p: &MpcProblem) {
        let (nx, nu, ny, ns, t) = (self.nx, self.nu, self.ny, self.ns, self.horizon);
        let rows = ny + 2 * nu;
        let blk = rows * nu;
        let wblk = (ny + nu) * nu;
        self.s_cur.copy_from_slice(&self.b_hat);
        for k in 0..t {
            let mk = &mut self.markov[k * blk..(k + 1) * blk];
            // D_k from S_{k−1} (still in s_cur), before the step.
            for c in 0..nu {
                for b in 0..nu {
                    mk[(ny + c) * nu + b] = if k == 0 {
                        f64::from(u8::from(c == b))
                    } else {
                        (0..ns)
                            .map(|l| self.gain[c * ns + l] * self.s_cur[l * nu + b])
                            .sum()
                    };
                }
            }
            if k > 0 {
                for i in 0..ns {
                    for b in 0..nu {
                        let mut s = 0.0;
                        for l in 0..ns {
                            s += self.a_cl[i * ns + l] * self.s_cur[l * nu + b];
                        }
                        self.s_next[i * nu + b] = s;
                    }
                }
                std::mem::swap(&mut self.s_cur, &mut self.s_next);
            }
            for r in 0..ny {
                for b in 0..nu {
                    mk[r * nu + b] = (0..nx).map(|l| p.Cd[(r, l)] * self.s_cur[l * nu + b]).sum();
                }
            }
            for c in 0..nu {
                for b in 0..nu {
                    mk[(ny + nu + c) * nu + b] = self.s_cur[(nx + c) * nu + b];
                }
            }
            let wk = &mut self.w_markov[k * wblk..(k + 1) * wblk];
            for r in 0..ny {
                for b in 0..nu {
                    wk[r * nu + b] = (0..ny).map(|l| p.Wy[(r, l)] * mk[l * nu + b]).sum();
                }
            }
            for c in 0..nu {
                for b in 0..nu {
                    wk[(ny + c) * nu + b] =
                        (0..nu).map(|d| p.Wdu[(c, d)] * mk[(ny + d) * nu + b]).sum();
                }
            }
        }
    }

    /// Block (i, j), i ≥ j: `H(i,j) = H(i+1,j+1) + G_{T−1−i}' W G_{T−1−j}` with G = [Y; D].
    fn build_hessian(&mut self) {
        let (nu, ny, t, n) = (self.nu, self.ny, self.horizon, self.n);
        let rows = ny + 2 * nu;
        let (blk, wblk, nr) = (rows * nu, (ny + nu) * nu, ny + nu);
        for i in (0..t).rev() {
            for j in 0..=i {
                let ga = &self.markov[(t - 1 - i) * blk..(t - 1 - i) * blk + nr * nu];
                let wgb = &self.w_markov[(t - 1 - j) * wblk..(t - j) * wblk];
                for a in 0..nu {
                    for b in 0..nu {
                        let mut s = 0.0;
                        for r in 0..nr {
                            s += ga[r * nu + a] * wgb[r * nu + b];
                        }
                        if i + 1 < t {
                            s += self.h[((j + 1) * nu + b) * n + (i + 1) * nu + a];
                        }
                        self.h[(j * nu + b) * n + i * nu + a] = s;
                    }
                }
            }
        }
        for col in 0..n {
            for row in 0..col {
                self.h[col * n + row] = self.h[row * n + col];
            }
        }
    }

    /// Rows: cumulative inputs (U), outputs (Y), moves (D); all block lower triangular Toeplitz.
    fn build_rows(&mut self) {
        let (nu, ny, t, n) = (self.nu, self.ny, self.horizon, self.n);
        let rows = ny + 2 * nu;
        let blk = rows * nu;
        self.a.fill(0.0);
        // (first row of the group, offset of its block inside a Markov block, its height)
        let groups = [(0, ny + nu, nu), (t * nu, 0, ny), (t * (nu + ny), ny, nu)];
        for (base, offset, height) in groups {
            for s in 0..t {
                for r in 0..height {
                    let row = base + s * height + r;
                    for j in 0..=s {
                        let mk = &self.markov[(s - j) * blk..(s - j + 1) * blk];
                        for c in 0..nu {
                            self.a[row * n + j * nu + c] = mk[(offset + r) * nu + c];
                        }
                    }
                    self.row_len[row] = (s + 1) * nu;
                }
            }
        }
    }

    /// Free response of the closed loop (v = 0), linear term, constant, row bounds.
    fn build_vectors(&mut self, p: &MpcProblem) {
        let (nx, nu, ny, ns, t) = (self.nx, self.nu, self.ny, self.ns, self.horizon);
        let rows = ny + 2 * nu;
        let wblk = (ny + nu) * nu;
        self.x_cur[..nx].copy_from_slice(&p.x0);
        self.x_cur[nx..].copy_from_slice(&p.u_prev);
        let mut constant = 0.0;
        for s in 0..t {
            let fr = &mut self.free[s * rows..(s + 1) * rows];
            for c in 0..nu {
                fr[ny + c] = dot(&self.gain[c * ns..(c + 1) * ns], &self.x_cur);
            }
            for i in 0..ns {
                let drive = if i < nx { p.e[i] } else { 0.0 };
                self.x_next[i] = drive + dot(&self.a_cl[i * ns..(i + 1) * ns], &self.x_cur);
            }
            std::mem::swap(&mut self.x_cur, &mut self.x_next);
            for r in 0..ny {
                let y: f64 = (0..nx).map(|l| p.Cd[(r, l)] * self.x_cur[l]).sum();
                fr[r] = y - p.dr[r];
            }
            for c in 0..nu {
                fr[ny + nu + c] = self.x_cur[nx + c];
            }
            for r in 0..ny {
                let wr: f64 = (0..ny).map(|l| p.Wy[(r, l)] * fr[l]).sum();
                constant += 0.5 * fr[r] * wr;
            }
            for c in 0..nu {
                let wc: f64 = (0..nu).map(|d| p.Wdu[(c, d)] * fr[ny + d]).sum();
                constant += 0.5 * fr[ny + c] * wc;
            }
        }
        self.constant = constant;
        let free_moves = p.free_moves();
        // g_j = Σ_{s ≥ j} (W G_{s−j})' err_s, err_s = [δY^free − δr; ΔU^free].
        self.g.fill(0.0);
        for j in 0..t {
            let gj = &mut self.g[j * nu..(j + 1) * nu];
            for s in j..t {
                let wg = &self.w_markov[(s - j) * wblk..(s - j + 1) * wblk];
                let err = &self.free[s * rows..s * rows + ny + nu];
                for (r, e) in err.iter().enumerate() {
                    for (gc, w) in gj.iter_mut().zip(&wg[r * nu..(r + 1) * nu]) {
                        *gc += w * e;
                    }
                }
            }
        }
        for s in 0..t {
            let fr = &self.free[s * rows..(s + 1) * rows];
            for c in 0..nu {
                let k = s * nu + c;
                self.lba[k] = p.u_min[c] - fr[ny + nu + c];
                self.uba[k] = p.u_max[c] - fr[ny + nu + c];
                // A blocked move (s ≥ Tc) is the equality row ΔU_s = 0.
                let (lo, hi) = if s < free_moves {
                    (p.du_min[c], p.du_max[c])
                } else {
                    (0.0, 0.0)
                };
                let k = t * (nu + ny) + s * nu + c;
                self.lba[k] = lo - fr[ny + c];
                self.uba[k] = hi - fr[ny + c];
            }
            for r in 0..ny {
                let k = t * nu + s * ny + r;
                let y = fr[r] + p.dr[r];
                self.lba[k] = p.y_min[r] - y;
                self.uba[k] = p.y_max[r] - y;
            }
        }
    }
}

/// In-place Cholesky of the n×n row-major SPD matrix `m` (lower triangle L, upper cleared).
/// False if a pivot is not positive and finite.
pub(crate) fn cholesky_in_place(m: &mut [f64], n: usize) -> bool {
    for k in 0..n {
        let mut d = m[k * n + k];
        for l in 0..k {
            d -= m[k * n + l] * m[k * n + l];
        }
        if d <= 0.0 || !d.is_finite() {
            return false;
        }
        let lkk = d.sqrt();
        m[k * n + k] = lkk;
        for i in k + 1..n {
            let mut s = m[i * n + k];
            for l in 0..k {
                s -= m[i * n + l] * m[k * n + l];
            }
            m[i * n + k] = s / lkk;
        }
        for j in k + 1..n {
            m[k * n + j] = 0.0;
        }
    }
    true
}
