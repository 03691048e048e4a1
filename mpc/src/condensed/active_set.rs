//! A dense dual active-set QP solver (Goldfarb–Idnani) for
//! `min ½ z'Hz + g'z  s.t.  lb ≤ z ≤ ub,  lbA ≤ A z ≤ ubA`, with H positive definite.
//!
//! Why dual: every iterate is the minimiser of the Lagrangian for non-negative multipliers, so
//! the method starts from the unconstrained minimum (or from a previous working set) and adds the
//! most violated constraint until none is violated — few iterations on MPC QPs, where few
//! constraints switch between samples, and a certificate of infeasibility when a violated
//! constraint can be neither reached nor traded for an active one.
//!
//! Factorisation (Goldfarb & Idnani 1983, in the `J`/`R` form): `H = LL'`, and with the active
//! normals N (n×q), `L⁻¹N = Q[R; 0]`, `J = L⁻ᵀQ`, so `J'HJ = I` and `J₁'N = R`. Adding a constraint
//! is one Givens sweep on `J'n` (O(n(n−q))); dropping one restores R's triangle by Givens on
//! adjacent rows (O(n(q−l))). Bounds on z are handled as constraints whose normal is a unit
//! vector: `J'e_k` is a row of J (O(n) instead of O(n²)).
//!
//! Two forms of these factors ([`ActiveSetSettings::range_form_from`]): below 64 variables the
//! dense J above ([`dense_j`]); from 64 on the range-space form ([`range_q1`]), which keeps only
//! `Q₁` (n×q) with `L⁻¹N = Q₁R`: an addition is two triangular solves with L and a Gram–Schmidt
//! step against Q₁ (≈ n² + 2nq) instead of the sweep over all of J (≈ 8n(n − q)), which set the
//! p95 of the mass–spring chains at n ≥ 80. Same iterates in exact arithmetic; the choice is
//! fixed per workspace.
//!
//! Warm start: the final working set and its `J`, `R` stay in the workspace. When H and A have
//! not changed (linear MPC: only g and the bounds change), the next solve reuses them directly and
//! costs one equality-constrained solve (O(n²)) before the first check; when H changes (SL-MPC),
//! H is refactorised and the previous working set is first solved directly from a QR of `L⁻¹N`
//! ([`range_space`]; accepted when it is already the optimum, the common case), otherwise J and
//! R of that working set are formed from the same QR (re-added by Givens only when the QR
//! cannot take it: an infinite bound or a dependent normal). Constraints of the guessed working
//! set with negative multipliers are dropped one by one (most negative first) until the point
//! is dual feasible — only the multipliers are formed between drops (O(nq); x, which needs
//! H⁻¹g, once at the end) — after which the usual iteration runs.
//!
//! Cost of a solve after a refactorisation (n = 20 in the flash and AFTI-16 SL-MPC loops): the
//! Cholesky factor (left-looking, n³/6 by register-blocked [`gaxpy`]s), then either two triangular
//! solves and the constraint check (empty working set: J0 = L⁻ᵀ and the row norms are only
//! formed when a constraint is added), or the range-space solve (≈ 2nq² + n²q/2; `L⁻¹N` and
//! J0 by four-column forward substitution), plus J from its QR (≈ 4n²q) when the working set
//! changes.
//!
//! Degeneracy: a violated constraint linearly dependent on the active ones (in the H⁻¹ metric,
//! relative test `dependence_tolerance`) triggers a pure dual step that drops a blocking active
//! constraint; ties in the dual ratio test go to the largest step component (a lexicographic
//! rule), and an iteration budget caps any remaining cycling with status `MaxIterations`.
//!
//! Accuracy: on an ill-conditioned H (AFTI-16 condensed over T = 50: cond ≈ 1e15) the updated
//! factors satisfy the working set only approximately. When no inactive constraint is violated
//! but the working set is, up to `max_refinements` steps of iterative refinement are taken on the
//! equality-constrained subproblem; a point still violating by more than `accuracy_tolerance` is
//! reported as `NumericalError`, never as `Solved`.
//!
//! Nothing is allocated after [`ActiveSet::new`].

mod dense_j;
mod range_q1;
mod range_space;

/// Safety factor of [`ActiveSet::resolvable`] over the rounding of `J'n` (the accumulated
/// Givens rotations make J's own error grow with the iterations, which the first-order bound
/// `n · ε · ‖n_p‖ · ‖J‖_F` does not count).
pub(crate) const RESOLVABLE: f64 = 1e3;

use range_space::RangeSpace;

/// Settings of the dense active-set solver (defaults in [`Default`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ActiveSetSettings {
    /// Maximum number of working-set changes (constraint additions and removals) per solve.
    /// Default 2000.
    pub max_iterations: usize,
    /// A constraint counts as violated when its violation, divided by the Euclidean norm of its
    /// row, exceeds this. Default 1e-9.
    pub primal_tolerance: f64,
    /// A violated constraint is linearly dependent on the working set when the squared norm of
    /// its null-space component is at most this times the squared norm of `J'n`. Default 1e-12.
    pub dependence_tolerance: f64,
    /// Refactorise H from scratch (and re-add the working set) after this many warm solves that
    /// reused the factors, to bound the drift of the Givens updates; 0 = never. Default 100.
    pub refactor_period: usize,
    /// Compute the dual residual ‖Hz + g − Σλᵢnᵢ‖∞ at the end of each solve (one extra n×n
    /// product; a numerical certificate, zero in exact arithmetic). When off, the residual is
    /// reported as NaN. Default true.
    pub compute_dual_residual: bool,
    /// When no inactive constraint is violated but the working set itself is satisfied only to
    /// worse than `primal_tolerance` (ill-conditioned H: the factor updates lose accuracy),
    /// up to this many steps of iterative refinement on the equality-constrained subproblem are
    /// taken before the final check. Default 3.
    pub max_refinements: usize,
    /// A final iterate whose largest normalised violation (working set included) still exceeds
    /// this is reported as `NumericalError` instead of `Solved`. Default 1e-6.
    pub accuracy_tolerance: f64,
    /// From this many variables on, the working set is factored in the range-space form
    /// (`L⁻¹N = Q₁R`, n×q; an addition costs two triangular solves and O(nq)) instead of the
    /// dense Goldfarb–Idnani `J = L⁻ᵀQ` (n×n; a Givens sweep of O(n(n − q)) per addition).
    /// Both find the same iterates in exact arithmetic; 0 = always the range-space form,
    /// `usize::MAX` = never. Default 64. Which is faster depends on the working-set size q
    /// (the per-addition flops cross at q ≈ 0.6n; BENCHMARKS.md): the mass–spring chains
    /// (q ≈ 5–30 of n = 60–320) gain 20–30 % at p95 in the range-space form, AFTI-16 at
    /// T = 30–50 (q up to n) loses 7–38 %; below 64 both are close or the dense form wins.
    pub range_form_from: usize,
}

impl Default for ActiveSetSettings {
    fn default() -> Self {
        Self {
            max_iterations: 2000,
            primal_tolerance: 1e-9,
            dependence_tolerance: 1e-12,
            refactor_period: 100,
            compute_dual_residual: true,
            max_refinements: 3,
            accuracy_tolerance: 1e-6,
            range_form_from: 64,
        }
    }
}

/// How a QP solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QpStatus {
    /// No constraint is violated; the multipliers are non-negative (KKT point).
    Solved,
    /// The iteration budget ran out; the current (dual feasible, primal infeasible) iterate is kept.
    MaxIterations,
    /// A violated constraint that no step can reach: the constraints are inconsistent.
    Infeasible,
    /// H is not numerically positive definite.
    NumericalError,
}

/// The QP data, borrowed: H (n×n column-major), g, the bounds, A (m×n row-major) with the number
/// of leading possibly non-zero columns of each row.
#[derive(Clone, Copy, Debug)]
pub struct QpData<'a> {
    /// Hessian (n×n, column-major, symmetric positive definite).
    pub h: &'a [f64],
    /// Linear term (n).
    pub g: &'a [f64],
    /// Lower bounds on z (n; `-inf` where none).
    pub lb: &'a [f64],
    /// Upper bounds on z (n; `+inf` where none).
    pub ub: &'a [f64],
    /// General rows (m×n, row-major).
    pub a: &'a [f64],
    /// Lower bounds of the rows (m).
    pub lba: &'a [f64],
    /// Upper bounds of the rows (m).
    pub uba: &'a [f64],
    /// Leading non-zero length of each row (m; ≤ n).
    pub row_len: &'a [usize],
}

/// Workspace and state of the dual active-set solver.
#[derive(Clone, Debug)]
pub struct ActiveSet {
    n: usize,
    m: usize,
    settings: ActiveSetSettings,
    /// Cholesky factor L (column-major, lower).
    l: Vec<f64>,
    /// The working set is factored in the range-space form ([`range_q1`]), else the dense one
    /// ([`dense_j`]); fixed at construction from `range_form_from`.
    range_form: bool,
    /// The factor of the working set besides R (column-major, leading dimension n): the dense
    /// `J = L⁻ᵀQ` (all n columns), or, in the range-space form, Q₁ (the first q columns,
    /// orthonormal, `L⁻¹N = Q₁R`).
    basis: Vec<f64>,
    /// L⁻ᵀ (column-major), the J of an empty working set (dense form only; empty otherwise).
    j0: Vec<f64>,
    /// R (column-major, leading dimension n; the leading q×q upper triangle is used).
    r: Vec<f64>,
    /// Working set: constraint ids (0..n bounds, n..n+m rows), sides (+1 lower, −1 upper) and
    /// multipliers, q entries used.
    active: Vec<usize>,
    side: Vec<f64>,
    lambda: Vec<f64>,
    q: usize,
    /// Side on which each constraint is active (0 = inactive).
    state: Vec<i8>,
    row_norm: Vec<f64>,
    x: Vec<f64>,
    d: Vec<f64>,
    step: Vec<f64>,
    rv: Vec<f64>,
    w: Vec<f64>,
    y: Vec<f64>,
    /// Working-set right-hand sides (b, or the primal residual during refinement).
    bvec: Vec<f64>,
    /// Range-space form: `L⁻¹n_p` of the constraint `wp_of` (id, side) for the current factor
    /// (kept while the same constraint is retried after a blocking drop). Both forms: the
    /// squared norm `‖J'n_p‖²` of the last [`Self::compute_d`] in `wp_norm2`.
    wp: Vec<f64>,
    wp_norm2: f64,
    wp_of: Option<(usize, f64)>,
    /// The part of `wp` orthogonal to Q₁ (its squared norm `d2 = ‖J₂'n_p‖²`): the new column of
    /// Q₁ when p is added, and `L'z` for the primal step z.
    u: Vec<f64>,
    d2: f64,
    /// `L⁻¹g` (range-space form) or g (dense form) of the current QP and factor, set at the
    /// start of [`Self::make_dual_feasible`]: what the multipliers are formed from.
    gt: Vec<f64>,
    /// ‖L⁻¹‖_F = ‖J‖_F (NaN until needed after a factorisation; see `resolvable`).
    inv_frobenius: f64,
    scratch: Vec<f64>,
    /// Refinement corrections of x and λ.
    corr: Vec<f64>,
    corr_lam: Vec<f64>,
    factorised: bool,
    /// Dense form: `j0` holds L⁻ᵀ of the current factor.
    j0_ready: bool,
    /// Dense form: `basis` holds J = L⁻ᵀQ of the current factor and working set (always so
    /// when q > 0, unless `factors_stale`).
    j_current: bool,
    /// The working set was solved by [`range_space`] after the last factorisation: the factors do
    /// not belong to it and are rebuilt (re-added) before a solve that reuses the factorisation.
    factors_stale: bool,
    /// Householder QR of `L⁻¹N` from the range-space solve (n×n, column-major, see
    /// [`range_space`]), its `tau` and the diagonal of its R (n each). Valid for the working set
    /// and factor it was computed for until the next refactorisation or working-set change.
    hh: Vec<f64>,
    tau: Vec<f64>,
    hh_diag: Vec<f64>,
    /// The last solve was accepted by the range-space fast path.
    range_space_accepted: bool,
    warm_solves: usize,
    iterations: usize,
    primal_residual: f64,
    dual_residual: f64,
}

impl ActiveSet {
    /// A workspace for QPs with n variables and m general rows.
    pub fn new(n: usize, m: usize, settings: ActiveSetSettings) -> Self {
        let range_form = n >= settings.range_form_from;
        Self {
            n,
            m,
            settings,
            l: vec![0.0; n * n],
            range_form,
            basis: vec![0.0; n * n],
            j0: if range_form {
                Vec::new()
            } else {
                vec![0.0; n * n]
            },
            r: vec![0.0; n * n],
            active: vec![0; n],
            side: vec![0.0; n],
            lambda: vec![0.0; n],
            q: 0,
            state: vec![0; n + m],
            row_norm: vec![0.0; m],
            x: vec![0.0; n],
            d: vec![0.0; n],
            step: vec![0.0; n],
            rv: vec![0.0; n],
            w: vec![0.0; n],
            y: vec![0.0; n],
            bvec: vec![0.0; n],
            wp: vec![0.0; n],
            wp_norm2: 0.0,
            wp_of: None,
            u: vec![0.0; n],
            d2: 0.0,
            gt: vec![0.0; n],
            inv_frobenius: f64::NAN,
            scratch: vec![0.0; n],
            corr: vec![0.0; n],
            corr_lam: vec![0.0; n],
            factorised: false,
            j0_ready: false,
            j_current: false,
            factors_stale: false,
            hh: vec![0.0; n * n],
            tau: vec![0.0; n],
            hh_diag: vec![0.0; n],
            range_space_accepted: false,
            warm_solves: 0,
            iterations: 0,
            primal_residual: 0.0,
            dual_residual: 0.0,
        }
    }

    /// The primal iterate of the last solve.
    pub fn x(&self) -> &[f64] {
        &self.x
    }
    /// Working-set changes of the last solve (additions and removals, warm-start drops included).
    pub fn iterations(&self) -> usize {
        self.iterations
    }
    /// Largest normalised constraint violation at the last iterate.
    pub fn primal_residual(&self) -> f64 {
        self.primal_residual
    }
    /// ‖Hz + g − Σ λᵢnᵢ‖∞ at the last iterate.
    pub fn dual_residual(&self) -> f64 {
        self.dual_residual
    }
    /// Whether the last solve was the range-space fast path of a refactorisation: the previous
    /// working set, solved directly, was already optimal (no Givens re-add; see `range_space`).
    pub fn range_space_accepted(&self) -> bool {
        self.range_space_accepted
    }
    /// Size of the final working set.
    pub fn working_set_size(&self) -> usize {
        self.q
    }
    /// The working set: (constraint id, side, multiplier); ids 0..n are the bounds on z
    /// (side +1 lower, −1 upper), n.. the general rows.
    pub fn working_set(&self) -> impl Iterator<Item = (usize, f64, f64)> + '_ {
        (0..self.q).map(|i| (self.active[i], self.side[i], self.lambda[i]))
    }

    /// Forgets the working set (and, with it, the warm start).
    pub fn reset(&mut self) {
        for i in 0..self.q {
            self.state[self.active[i]] = 0;
        }
        self.q = 0;
        // Dense form: J of the empty working set is J0, restored lazily by `ensure_j`.
        self.j_current = false;
        self.factors_stale = false;
    }

    /// Solves the QP. `matrices_changed`: H or A differ from the previous call (forces a
    /// refactorisation). `warm`: start from the previous working set.
    pub fn solve(&mut self, qp: &QpData<'_>, matrices_changed: bool, warm: bool) -> QpStatus {
        self.iterations = 0;
        self.range_space_accepted = false;
        self.primal_residual = f64::INFINITY;
        self.dual_residual = f64::INFINITY;
        let refactor_due =
            self.settings.refactor_period > 0 && self.warm_solves >= self.settings.refactor_period;
        if matrices_changed || !self.factorised || (warm && refactor_due) {
            if !self.factorise(qp) {
                self.reset_state();
                self.x.fill(0.0);
                return QpStatus::NumericalError;
            }
            self.warm_solves = 0;
            if warm {
                // Fast path: the previous working set is still optimal (the common SL-MPC case).
                // Otherwise its QR, when it exists, gives J and R directly (no Givens re-add).
                match self.try_range_space(qp) {
                    RangeSpace::Optimal => {
                        self.range_space_accepted = true;
                        return QpStatus::Solved;
                    }
                    RangeSpace::Factored => self.factors_from_qr(),
                    RangeSpace::Unusable => self.readd_working_set(qp),
                }
            } else {
                self.reset_state();
            }
        } else if warm {
            if self.factors_stale {
                // The QR of the accepted range-space solve still describes this working set.
                self.factors_from_qr();
            }
            self.warm_solves += 1;
        } else {
            self.reset();
        }
        self.make_dual_feasible(qp);
        self.iterate(qp)
    }

    fn reset_state(&mut self) {
        for i in 0..self.q {
            self.state[self.active[i]] = 0;
        }
        self.q = 0;
        self.factors_stale = false;
    }

    /// H = LL' (lower triangle of `l`; the strict upper triangle is never read). J0 = L⁻ᵀ and
    /// the row norms follow lazily ([`Self::ensure_j`], [`Self::row_norm_of`]): a solve whose
    /// working set stays empty (no constraint active at the unconstrained minimum) needs neither.
    /// False if H is not positive definite.
    ///
    /// Left-looking, column by column: `L[k.., k] = (H[k.., k] − Σ_{p<k} L[k,p] L[k.., p]) / L[k,k]`,
    /// the sum as one [`gaxpy`] over the finished columns (contiguous, eight rows in registers).
    /// (Two columns per pass sharing the loads of the finished columns was tried: bit-identical
    /// but slower at n = 20.)
    fn factorise(&mut self, qp: &QpData<'_>) -> bool {
        let n = self.n;
        let l = &mut self.l;
        let coef = &mut self.w;
        for k in 0..n {
            let (done, rest) = l.split_at_mut(k * n);
            let col = &mut rest[k..n];
            col.copy_from_slice(&qp.h[k * n + k..(k + 1) * n]);
            for (p, c) in coef[..k].iter_mut().enumerate() {
                *c = -done[p * n + k];
            }
            gaxpy(col, &coef[..k], &done[k..], n);
            let dkk = col[0];
            if dkk <= 0.0 || !dkk.is_finite() {
                self.factorised = false;
                return false;
            }
            let lkk = dkk.sqrt();
            col[0] = lkk;
            let inv = 1.0 / lkk;
            for v in &mut col[1..] {
                *v *= inv;
            }
        }
        self.row_norm.fill(0.0);
        self.wp_of = None;
        self.inv_frobenius = f64::NAN;
        self.j0_ready = false;
        self.j_current = false;
        self.factorised = true;
        true
    }

    /// ‖a_row‖ (1 for a zero row), computed on first use after each factorisation.
    fn row_norm_of(&mut self, qp: &QpData<'_>, row: usize) -> f64 {
        let cached = self.row_norm[row];
        if cached > 0.0 {
            return cached;
        }
        let n = self.n;
        let a = &qp.a[row * n..row * n + qp.row_len[row]];
        let norm = dot(a, a).sqrt();
        let norm = if norm > 0.0 { norm } else { 1.0 };
        self.row_norm[row] = norm;
        norm
    }

    /// After a refactorisation: the previous working set added back in order (from J = J0 or
    /// an empty Q₁), skipping constraints that have become dependent or unbounded.
    fn readd_working_set(&mut self, qp: &QpData<'_>) {
        let old_q = self.q;
        self.q = 0;
        // J restarts from J0 (lazily); the re-added factors belong to the working set again.
        self.j_current = false;
        self.factors_stale = false;
        for i in 0..old_q {
            let (c, s, lam) = (self.active[i], self.side[i], self.lambda[i]);
            self.state[c] = 0;
            if !self.bound_of(qp, c, s).is_finite() {
                continue;
            }
            self.compute_d(qp, c, s);
            let (dn, d2) = if self.range_form {
                (self.wp_norm2, self.d2)
            } else {
                let dn: f64 = self.d.iter().map(|v| v * v).sum();
                (dn, self.d[self.q..].iter().map(|v| v * v).sum())
            };
            if d2 <= self.settings.dependence_tolerance * dn || dn == 0.0 {
                continue;
            }
            self.add_constraint(c, s, lam);
        }
    }

    /// Drops constraints whose bound became infinite, then the most negative multiplier until
    /// the equality-constrained minimiser on the working set is dual feasible. Only the
    /// multipliers are formed while dropping ([`eqp_multipliers`]: J₁'g and two triangular
    /// solves with R, O(nq)), x once at the end from the same intermediates ([`eqp_primal`]:
    /// O(n²)) — together the operations of [`eqp_solve`], so the multipliers, the drops and the
    /// point are bit for bit those of solving the whole subproblem after every drop (as the
    /// generated C does). `L⁻¹g` (range-space form) is formed once, first.
    fn make_dual_feasible(&mut self, qp: &QpData<'_>) {
        self.prepare_gt(qp.g);
        let mut i = 0;
        while i < self.q {
            if self.bound_of(qp, self.active[i], self.side[i]).is_finite() {
                i += 1;
            } else {
                self.drop_constraint(i);
                self.iterations += 1;
            }
        }
        loop {
            self.working_set_multipliers(qp);
            let mut worst = None;
            let mut most_negative = 0.0;
            for i in 0..self.q {
                if self.lambda[i] < most_negative {
                    most_negative = self.lambda[i];
                    worst = Some(i);
                }
            }
            match worst {
                Some(i) => {
                    self.drop_constraint(i);
                    self.iterations += 1;
                }
                None => break,
            }
        }
        self.working_set_primal();
    }

    /// The GI iteration from a dual feasible (x, λ).
    fn iterate(&mut self, qp: &QpData<'_>) -> QpStatus {
        let n = self.n;
        let mut refinements = 0;
        loop {
            let (worst, violation) = self.most_violated(qp);
            self.primal_residual = violation.max(0.0);
            let Some((p, sigma)) = worst else {
                if self.primal_residual > self.settings.primal_tolerance
                    && refinements < self.settings.max_refinements
                {
                    refinements += 1;
                    self.refine(qp);
                    continue;
                }
                self.compute_dual_residual(qp);
                // `violation.max(0.0)` reads a NaN violation as 0: a non-finite iterate is
                // never reported solved.
                let finite = self.x.iter().all(|v| v.is_finite());
                return if finite && self.primal_residual <= self.settings.accuracy_tolerance {
                    QpStatus::Solved
                } else {
                    QpStatus::NumericalError
                };
            };
            let mut u_plus = 0.0;
            loop {
                if self.iterations >= self.settings.max_iterations {
                    self.compute_dual_residual(qp);
                    return QpStatus::MaxIterations;
                }
                self.iterations += 1;
                self.compute_d(qp, p, sigma);
                let q = self.q;
                // Primal step direction z = J₂J₂'n_p and its curvature ‖J₂'n_p‖².
                if self.range_form {
                    self.step_range();
                } else {
                    self.step_dense();
                }
                let (d2, dn) = (self.d2, self.wp_norm2);
                // Dual step direction r = R⁻¹ d₁.
                for i in (0..q).rev() {
                    let mut s = self.d[i];
                    for k in i + 1..q {
                        s -= self.r[k * n + i] * self.rv[k];
                    }
                    self.rv[i] = s / self.r[i * n + i];
                }
                // Dual ratio test (ties: the largest r component).
                let mut t1 = f64::INFINITY;
                let mut blocking = None;
                let rv_floor = f64::EPSILON * dn.sqrt();
                for i in 0..q {
                    let ri = self.rv[i];
                    if ri > rv_floor {
                        let ratio = self.lambda[i] / ri;
                        let better = match blocking {
                            None => true,
                            Some(b) => ratio < t1 || (ratio == t1 && ri > self.rv[b]),
                        };
                        if better {
                            t1 = ratio;
                            blocking = Some(i);
                        }
                    }
                }
                // Dependent: no primal step, only the dual step that drops `blocking`. Without
                // a blocking constraint, a normal that is dependent only by the relative test
                // (not down to rounding) still gets its primal step — see `resolvable`.
                let dependent = d2 <= self.settings.dependence_tolerance * dn
                    && (blocking.is_some() || !self.resolvable(qp, p, d2));
                let t2 = if dependent {
                    f64::INFINITY
                } else {
                    (-self.slack(qp, p, sigma) / d2).max(0.0)
                };
                let t = t1.min(t2);
                if !t.is_finite() {
                    self.compute_dual_residual(qp);
                    return QpStatus::Infeasible;
                }
                for i in 0..q {
                    self.lambda[i] -= t * self.rv[i];
                }
                u_plus += t;
                if t2.is_finite() {
                    for (x, s) in self.x.iter_mut().zip(&self.step) {
                        *x += t * s;
                    }
                }
                if t2 <= t1 {
                    // Full step: p joins the working set (d is J'n_p from above).
                    self.add_constraint(p, sigma, u_plus);
                    break;
                }
                // t1 < t2 means t1 is finite, so a blocking constraint exists.
                let Some(b) = blocking else {
                    return QpStatus::NumericalError;
                };
                self.lambda[b] = 0.0;
                self.drop_constraint(b);
            }
        }
    }

    /// Whether the null-space part `d₂ = J₂'n_p` of a violated constraint that the relative test
    /// (`‖d₂‖² ≤ dependence_tolerance · ‖d‖²`) calls dependent is still above the rounding of
    /// its computation, `‖d₂‖ > RESOLVABLE · n · ε · ‖n_p‖ · ‖J‖_F` (each entry of `J'n_p` is a
    /// dot product of a column of J with n_p; `‖J‖_F² = trace H⁻¹`).
    ///
    /// Why: the relative test measures d₂ in the H⁻¹ metric, which shrinks it by the curvature
    /// along the null-space direction as well as by dependence. When the working set pins the
    /// moves of an open-loop unstable model (rate bounds active, move blocking), the one
    /// direction left in the null space drives the predicted runaway: its curvature is
    /// ρ^{2T} and ‖d₂‖²/‖d‖² of 1e-13 to 1e-14 is the geometry, not rounding (the CSTR at
    /// SAMPLE 0.1, `tests/condensed_ill_posed.rs`). Treated as dependent with no constraint to
    /// drop, such a constraint was a certificate of infeasibility — on soft-bounded QPs, which
    /// are feasible by construction. Only called when no blocking constraint exists (the dual
    /// step is taken otherwise, as before), so it costs O(n²) on that path alone.
    fn resolvable(&mut self, qp: &QpData<'_>, p: usize, d2: f64) -> bool {
        let n = self.n;
        let norm_p = if p < n {
            1.0
        } else {
            self.row_norm_of(qp, p - n)
        };
        let j_frob = if self.range_form {
            self.inverse_frobenius()
        } else {
            dot(&self.basis, &self.basis).sqrt()
        };
        let noise = RESOLVABLE * n as f64 * f64::EPSILON * norm_p * j_frob;
        d2 > 0.0 && d2.sqrt() > noise
    }

    /// The bound value b of constraint c on side s, in the form n'z ≥ b (n = s·a).
    fn bound_of(&self, qp: &QpData<'_>, c: usize, s: f64) -> f64 {
        let n = self.n;
        match (c < n, s > 0.0) {
            (true, true) => qp.lb[c],
            (true, false) => -qp.ub[c],
            (false, true) => qp.lba[c - n],
            (false, false) => -qp.uba[c - n],
        }
    }

    /// n'x − b for constraint c on side s (negative when violated).
    fn slack(&self, qp: &QpData<'_>, c: usize, s: f64) -> f64 {
        let n = self.n;
        let ax = if c < n {
            self.x[c]
        } else {
            let row = c - n;
            let len = qp.row_len[row];
            dot(&qp.a[row * n..row * n + len], &self.x[..len])
        };
        s * ax - self.bound_of(qp, c, s)
    }

    /// The Goldfarb–Idnani `d = J'n` for constraint c on side s (in the range-space form only
    /// `d₁ = J₁'n` and the remainder u), `d2 = ‖J₂'n‖²` and `wp_norm2 = ‖J'n‖²`.
    fn compute_d(&mut self, qp: &QpData<'_>, c: usize, s: f64) {
        if self.range_form {
            self.compute_d_range(qp, c, s);
        } else {
            self.compute_d_dense(qp, c, s);
        }
    }

    /// Adds c (side s, multiplier lam) using [`Self::compute_d`] of the same constraint and
    /// working set.
    fn add_constraint(&mut self, c: usize, s: f64, lam: f64) {
        if self.range_form {
            self.add_constraint_range(c, s);
        } else {
            self.add_constraint_dense();
        }
        let q = self.q;
        self.active[q] = c;
        self.side[q] = s;
        self.lambda[q] = lam;
        self.state[c] = if s > 0.0 { 1 } else { -1 };
        self.q = q + 1;
    }

    /// `gt` = L⁻¹g (range-space form) or g (dense form).
    fn prepare_gt(&mut self, g: &[f64]) {
        self.gt.copy_from_slice(g);
        if self.range_form {
            range_space::forward_solve(&self.l, self.n, 0, &mut self.gt);
        }
    }

    /// Removes working-set entry l: shift R's columns, restore the triangle by Givens on rows
    /// (k, k+1), applied to the columns of J (Q₁) as well.
    fn drop_constraint(&mut self, l: usize) {
        let n = self.n;
        let q = self.q;
        self.state[self.active[l]] = 0;
        for k in l..q - 1 {
            self.active[k] = self.active[k + 1];
            self.side[k] = self.side[k + 1];
            self.lambda[k] = self.lambda[k + 1];
            for i in 0..=k + 1 {
                self.r[k * n + i] = self.r[(k + 1) * n + i];
            }
        }
        for k in l..q - 1 {
            let (a, b) = (self.r[k * n + k], self.r[k * n + k + 1]);
            if b == 0.0 {
                continue;
            }
            let h = rotation_norm(a, b);
            let (cs, sn) = (a / h, b / h);
            self.r[k * n + k] = h;
            self.r[k * n + k + 1] = 0.0;
            for col in k + 1..q - 1 {
                let (u, v) = (self.r[col * n + k], self.r[col * n + k + 1]);
                self.r[col * n + k] = cs * u + sn * v;
                self.r[col * n + k + 1] = -sn * u + cs * v;
            }
            rotate_columns(&mut self.basis, n, k, k + 1, cs, sn);
        }
        self.q = q - 1;
    }

    /// The minimiser on the working set and its multipliers (the two parts of [`eqp_solve`]).
    #[cfg(test)]
    fn solve_working_set(&mut self, qp: &QpData<'_>) {
        self.prepare_gt(qp.g);
        self.working_set_multipliers(qp);
        self.working_set_primal();
    }

    /// The multipliers of the working set's equality-constrained minimiser, without x
    /// (see [`eqp_multipliers`]; from `gt`, [`Self::prepare_gt`] of this QP).
    fn working_set_multipliers(&mut self, qp: &QpData<'_>) {
        for i in 0..self.q {
            self.bvec[i] = self.bound_of(qp, self.active[i], self.side[i]);
        }
        let (factors, out, b, gt) = self.working_set_eqp();
        eqp_multipliers(&factors, gt, b, out);
    }

    /// x of the working set's equality-constrained minimiser, from the intermediates of the
    /// last [`Self::working_set_multipliers`] (same working set; see [`eqp_primal`]).
    fn working_set_primal(&mut self) {
        let (factors, out, _, gt) = self.working_set_eqp();
        eqp_primal(&factors, gt, out);
    }

    /// The factors, the working-set solve's outputs (x, λ and the intermediates w, y), the
    /// working set's bound values and `gt`, borrowed together.
    fn working_set_eqp(&mut self) -> (Factors<'_>, EqpOut<'_>, &[f64], &[f64]) {
        let factors = Factors {
            n: self.n,
            q: self.q,
            l: &self.l,
            basis: &self.basis,
            r: &self.r,
            range_form: self.range_form,
        };
        let out = EqpOut {
            x: &mut self.x,
            lam: &mut self.lambda,
            w: &mut self.w,
            y: &mut self.y,
        };
        (factors, out, &self.bvec[..self.q], &self.gt)
    }

    /// One step of iterative refinement on the working set: with the residuals
    /// `r_d = Hx + g − Nλ` and `r_p = b − N'x`, the correction solves the same
    /// equality-constrained problem with (g, b) = (r_d, r_p).
    fn refine(&mut self, qp: &QpData<'_>) {
        let n = self.n;
        let q = self.q;
        for i in 0..n {
            self.step[i] = qp.g[i] + dot(&qp.h[i * n..(i + 1) * n], &self.x);
        }
        for i in 0..q {
            let (c, s, lam) = (self.active[i], self.side[i], self.lambda[i]);
            if c < n {
                self.step[c] -= lam * s;
            } else {
                let row = c - n;
                let len = qp.row_len[row];
                for (w, a) in self.step[..len]
                    .iter_mut()
                    .zip(&qp.a[row * n..row * n + len])
                {
                    *w -= lam * s * a;
                }
            }
            let residual = -self.slack(qp, c, s);
            self.bvec[i] = residual;
        }
        if self.range_form {
            range_space::forward_solve(&self.l, n, 0, &mut self.step);
        }
        let factors = Factors {
            n,
            q,
            l: &self.l,
            basis: &self.basis,
            r: &self.r,
            range_form: self.range_form,
        };
        let out = EqpOut {
            x: &mut self.corr,
            lam: &mut self.corr_lam,
            w: &mut self.w,
            y: &mut self.y,
        };
        eqp_solve(&factors, &self.step, &self.bvec[..q], out);
        for (x, c) in self.x.iter_mut().zip(&self.corr) {
            *x += c;
        }
        for (l, c) in self.lambda[..q].iter_mut().zip(&self.corr_lam) {
            *l += c;
        }
    }

    /// The most violated inactive constraint (normalised by its row norm) and the largest
    /// normalised violation overall.
    fn most_violated(&mut self, qp: &QpData<'_>) -> (Option<(usize, f64)>, f64) {
        let n = self.n;
        let tol = self.settings.primal_tolerance;
        let mut best = None;
        let mut worst = f64::NEG_INFINITY;
        for k in 0..n {
            let x = self.x[k];
            let v_lo = qp.lb[k] - x;
            let v_hi = x - qp.ub[k];
            let (v, s) = if v_lo >= v_hi {
                (v_lo, 1.0)
            } else {
                (v_hi, -1.0)
            };
            if v > worst {
                worst = v;
                if self.state[k] == 0 && v > tol {
                    best = Some((k, s));
                }
            }
        }
        let mut best_row = None;
        let mut worst_row = f64::NEG_INFINITY;
        for row in 0..self.m {
            let (lo, hi) = (qp.lba[row], qp.uba[row]);
            if lo == f64::NEG_INFINITY && hi == f64::INFINITY {
                continue;
            }
            let len = qp.row_len[row];
            let ax = dot(&qp.a[row * n..row * n + len], &self.x[..len]);
            let inv = 1.0 / self.row_norm_of(qp, row);
            let v_lo = (lo - ax) * inv;
            let v_hi = (ax - hi) * inv;
            let (v, s) = if v_lo >= v_hi {
                (v_lo, 1.0)
            } else {
                (v_hi, -1.0)
            };
            if v > worst_row {
                worst_row = v;
                if self.state[n + row] == 0 && v > tol {
                    best_row = Some((n + row, s));
                }
            }
        }
        // The overall most violated among the candidates of both kinds.
        let pick = match (best, best_row) {
            (Some(b), Some(r)) => {
                let vb = self.violation_of(qp, b);
                let vr = self.violation_of(qp, r);
                Some(if vr > vb { r } else { b })
            }
            (b, r) => b.or(r),
        };
        (pick, worst.max(worst_row))
    }

    /// Normalised violation of a candidate from [`Self::most_violated`] (row norms computed).
    fn violation_of(&self, qp: &QpData<'_>, (c, s): (usize, f64)) -> f64 {
        let v = -self.slack(qp, c, s);
        if c < self.n {
            v
        } else {
            v / self.row_norm[c - self.n]
        }
    }

    /// ‖Hx + g − Σ λᵢ sᵢ aᵢ‖∞.
    fn compute_dual_residual(&mut self, qp: &QpData<'_>) {
        if !self.settings.compute_dual_residual {
            self.dual_residual = f64::NAN;
            return;
        }
        let n = self.n;
        // g + Hx by columns of H (one register-blocked gaxpy).
        self.w.copy_from_slice(qp.g);
        gaxpy(&mut self.w, &self.x, qp.h, n);
        for i in 0..self.q {
            let (c, s, lam) = (self.active[i], self.side[i], self.lambda[i]);
            if c < n {
                self.w[c] -= lam * s;
            } else {
                let row = c - n;
                let len = qp.row_len[row];
                for (w, a) in self.w[..len].iter_mut().zip(&qp.a[row * n..row * n + len]) {
                    *w -= lam * s * a;
                }
            }
        }
        self.dual_residual = self.w.iter().fold(0.0, |m, v| m.max(v.abs()));
    }
}

/// The factors of the current working set: L (H = LL'), R (q×q used) and the basis: the dense
/// `J = L⁻ᵀQ`, or Q₁ (n×q used) with `L⁻¹N = Q₁R` in the range-space form (`J₁ = L⁻ᵀQ₁`).
struct Factors<'a> {
    n: usize,
    q: usize,
    l: &'a [f64],
    basis: &'a [f64],
    r: &'a [f64],
    range_form: bool,
}

/// Outputs and scratch of [`eqp_solve`].
struct EqpOut<'a> {
    x: &'a mut [f64],
    lam: &'a mut [f64],
    w: &'a mut [f64],
    y: &'a mut [f64],
}

/// `min ½x'Hx + g'x  s.t.  N'x = b` on the working set, and its multipliers, given `gt` (g in
/// the dense form, `L⁻¹g` in the range-space form). With `v = R⁻ᵀb + J₁'g` (`J₁'g = Q₁'gt`):
/// `x = −H⁻¹g + J₁v`, `λ = R⁻¹v` (as `J₂J₂' = H⁻¹ − J₁J₁'`). The dense form pays H⁻¹g by two
/// triangular solves with L (n²) and J₁'g, J₁v 2nq, or `x = J₁R⁻ᵀb − J₂J₂'g` (2n²) for a large
/// working set; the range-space form `x = L⁻ᵀ(Q₁v − gt)` (n²/2 + 2nq, gt formed once per solve).
fn eqp_solve(f: &Factors<'_>, gt: &[f64], b: &[f64], out: EqpOut<'_>) {
    let EqpOut { x, lam, w, y } = out;
    eqp_multipliers(f, gt, b, EqpOut { x, lam, w, y });
    eqp_primal(f, gt, EqpOut { x, lam, w, y });
}

/// The multipliers of [`eqp_solve`]: `w₁ = J₁'g` (the first q basis columns times gt),
/// `y₁ = R⁻ᵀb` (both kept for [`eqp_primal`]) and `λ = R⁻¹(y₁ + w₁)`; x is not touched.
/// O(nq + q²).
fn eqp_multipliers(f: &Factors<'_>, gt: &[f64], b: &[f64], out: EqpOut<'_>) {
    let (n, q) = (f.n, f.q);
    let EqpOut { lam, w, y, .. } = out;
    for i in 0..q {
        w[i] = dot(&f.basis[i * n..(i + 1) * n], gt);
    }
    // y₁ = R⁻ᵀb (forward substitution; column i of R holds R[0..i, i]).
    for i in 0..q {
        let s = b[i] - dot(&f.r[i * n..i * n + i], &y[..i]);
        y[i] = s / f.r[i * n + i];
    }
    // R λ = v = y₁ + w₁ (back substitution).
    for i in (0..q).rev() {
        let mut s = y[i] + w[i];
        for k in i + 1..q {
            s -= f.r[k * n + i] * lam[k];
        }
        lam[i] = s / f.r[i * n + i];
    }
}

/// x of [`eqp_solve`] from `w₁`, `y₁` left by [`eqp_multipliers`] (same gt and factors).
fn eqp_primal(f: &Factors<'_>, gt: &[f64], out: EqpOut<'_>) {
    let EqpOut { x, w, y, .. } = out;
    if f.range_form {
        range_q1::eqp_primal_range(f, gt, x, w, y);
    } else {
        dense_j::eqp_primal_dense(f, gt, x, w, y);
    }
}

/// Dot product with eight independent partial sums (a fixed summation order the compiler can
/// keep in vector registers; a single running sum serialises on the add latency).
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let len = a.len().min(b.len());
    let (a, b) = (&a[..len], &b[..len]);
    let mut acc = [0.0; 8];
    let (ac, bc) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ar, br) = (ac.remainder(), bc.remainder());
    for (x, y) in ac.zip(bc) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut tail = 0.0;
    for (x, y) in ar.iter().zip(br) {
        tail += x * y;
    }
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7])) + tail
}

/// `y += Σ_l coef[l] · x_l` with `x_l = xs[l·stride..l·stride + y.len()]` (columns of a matrix
/// with leading dimension `stride`). Register-blocked: eight entries of y stay in registers
/// while all the columns are added (one load and one store of y per entry, and one bounds
/// check per column and block), which is what dominates at the small sizes of condensed MPC
/// (y of length 2–40, 2–40 columns; at n = 20 it took the flash SL-MPC sample from 4.2 to
/// 3.7 µs); the entries past the last full block go in blocks of 4, 2 and 1. Each entry
/// accumulates in the order l = 0, 1, … from its old value, so the result is bit-identical to
/// one axpy per column.
pub(crate) fn gaxpy(y: &mut [f64], coef: &[f64], xs: &[f64], stride: usize) {
    let len = y.len();
    if coef.is_empty() || len == 0 {
        return;
    }
    // Every column slice below ends at most here (checked once, so the blocks cannot fail).
    assert!(xs.len() >= (coef.len() - 1) * stride + len);
    let mut i0 = 0;
    while len - i0 >= 8 {
        gaxpy_block::<8>(&mut y[i0..i0 + 8], coef, xs, stride, i0);
        i0 += 8;
    }
    // The rest in blocks of 4, 2, 1 (vector registers as far as they go).
    if len - i0 >= 4 {
        gaxpy_block::<4>(&mut y[i0..i0 + 4], coef, xs, stride, i0);
        i0 += 4;
    }
    if len - i0 >= 2 {
        gaxpy_block::<2>(&mut y[i0..i0 + 2], coef, xs, stride, i0);
        i0 += 2;
    }
    if len > i0 {
        gaxpy_block::<1>(&mut y[i0..], coef, xs, stride, i0);
    }
}

/// Entries `i0..i0 + B` of [`gaxpy`] (`y` is that block), held in registers over all the
/// columns.
#[inline(always)]
fn gaxpy_block<const B: usize>(y: &mut [f64], coef: &[f64], xs: &[f64], stride: usize, i0: usize) {
    let mut acc = [0.0; B];
    acc.copy_from_slice(&y[..B]);
    for (l, &c) in coef.iter().enumerate() {
        let x = &xs[l * stride + i0..l * stride + i0 + B];
        for k in 0..B {
            acc[k] += c * x[k];
        }
    }
    y[..B].copy_from_slice(&acc);
}

/// Columns (i, k) of the column-major n×n matrix m ← (c·col_i + s·col_k, −s·col_i + c·col_k).
/// √(a² + b²) of a Givens rotation: the plain formula (several times faster than `hypot`), and
/// the scaled one when the sum of squares leaves the normal range. Entries of ~1e-165 occur
/// (rounding remnants of exact zeros): their squares flush to 0, and h = 0 would give 0/0
/// rotations and NaN moves reported as solved.
#[inline]
fn rotation_norm(a: f64, b: f64) -> f64 {
    let s = a * a + b * b;
    if (f64::MIN_POSITIVE..=f64::MAX).contains(&s) {
        s.sqrt()
    } else {
        let m = a.abs().max(b.abs());
        let (x, y) = (a / m, b / m);
        m * (x * x + y * y).sqrt()
    }
}

fn rotate_columns(m: &mut [f64], n: usize, i: usize, k: usize, c: f64, s: f64) {
    debug_assert!(i < k);
    let (left, right) = m.split_at_mut(k * n);
    let ci = &mut left[i * n..(i + 1) * n];
    let ck = &mut right[..n];
    for (u, v) in ci.iter_mut().zip(ck.iter_mut()) {
        let (a, b) = (*u, *v);
        *u = c * a + s * b;
        *v = -s * a + c * b;
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::{ActiveSet, ActiveSetSettings, QpData, gaxpy};

    /// Uniform in (−1, 1), a fixed LCG (tests must not depend on a crate's RNG stream).
    pub(super) struct Lcg(pub(super) u64);
    impl Lcg {
        pub(super) fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        }
    }

    /// A random SPD H = F'F + I (n×n, column-major).
    pub(super) fn spd(n: usize, rng: &mut Lcg) -> Vec<f64> {
        let f: Vec<f64> = (0..n * n).map(|_| rng.next()).collect();
        let mut h = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                h[j * n + i] = (0..n).map(|k| f[i * n + k] * f[j * n + k]).sum::<f64>();
            }
            h[i * n + i] += 1.0;
        }
        h
    }

    /// The factors after every addition and after drops, in both forms (range-space:
    /// `Q₁'Q₁ = I` and `L⁻¹N = Q₁R`; dense: `J'HJ = I` and `J'N = [R; 0]`), and the working-set
    /// minimiser from them (the split solve, multipliers then x) against a dense KKT solve, for
    /// bounds and general rows mixed, both sides, and a row that is a 1e-5 perturbation of an
    /// active one (most of `L⁻¹n` cancels: the repeated Gram–Schmidt pass must keep Q₁
    /// orthonormal; without it Q₁'Q₁ is off by 1e-11).
    #[test]
    fn factors_and_working_set_solve_match_a_dense_kkt_solve_in_both_forms() {
        for range_form_from in [0, usize::MAX] {
            factors_and_working_set_solve(range_form_from);
        }
    }

    fn factors_and_working_set_solve(range_form_from: usize) {
        let (n, m) = (9, 7);
        let mut rng = Lcg(17);
        // H = M'M + I (column-major), A dense; row 6 = row 0 + 1e-5 · noise.
        let h = spd(n, &mut rng);
        let g: Vec<f64> = (0..n).map(|_| rng.next()).collect();
        let mut a: Vec<f64> = (0..m * n).map(|_| rng.next()).collect();
        for k in 0..n {
            a[6 * n + k] = a[k] + 1e-5 * rng.next();
        }
        let row_len = vec![n; m];
        let (lb, ub) = (vec![-1.0; n], vec![1.0; n]);
        let (lba, uba) = (vec![-2.0; m], vec![2.0; m]);
        let qp = QpData {
            h: &h,
            g: &g,
            lb: &lb,
            ub: &ub,
            a: &a,
            lba: &lba,
            uba: &uba,
            row_len: &row_len,
        };
        let normal = |c: usize, side: f64| -> Vec<f64> {
            let mut v = vec![0.0; n];
            if c < n {
                v[c] = side;
            } else {
                for k in 0..n {
                    v[k] = side * a[(c - n) * n + k];
                }
            }
            v
        };
        let order = [
            (n, 1.0),
            (3, -1.0),
            (n + 2, -1.0),
            (0, 1.0),
            (n + 6, 1.0),
            (n + 5, 1.0),
            (7, 1.0),
        ];
        let settings = ActiveSetSettings {
            range_form_from,
            ..Default::default()
        };
        let mut s = ActiveSet::new(n, m, settings);
        assert_eq!(s.range_form, range_form_from == 0);
        assert!(s.factorise(&qp));
        let mut ws: Vec<(usize, f64)> = Vec::new();
        for &(c, side) in &order {
            s.compute_d(&qp, c, side);
            assert!(s.d2 > 1e-20 * s.wp_norm2, "{c}: dependent");
            s.add_constraint(c, side, 0.0);
            ws.push((c, side));
            let normals: Vec<Vec<f64>> = ws.iter().map(|&(c, sd)| normal(c, sd)).collect();
            assert_factors(&s, &h, &normals, 1e-11);
            // With rows 0 and 6 both active the KKT matrix has cond ≈ 1e10: forward errors of
            // 1e-6 in either solve, so only the residual is compared there.
            let conditioned = !(ws.contains(&(n, 1.0)) && ws.contains(&(n + 6, 1.0)));
            assert_kkt(&mut s, &qp, &h, &normals, 1e-9, conditioned);
        }
        // Drop the second entry, then the first (row 0, so that the conditioned forward check
        // applies again): Givens on R and the columns of Q₁.
        for (l, conditioned) in [(1, false), (0, true)] {
            s.drop_constraint(l);
            ws.remove(l);
            let normals: Vec<Vec<f64>> = ws.iter().map(|&(c, sd)| normal(c, sd)).collect();
            assert_factors(&s, &h, &normals, 1e-11);
            assert_kkt(&mut s, &qp, &h, &normals, 1e-9, conditioned);
        }
    }

    /// The factors of the working-set normals, to `tol` relative to the normals' size: in the
    /// range-space form `Q₁'Q₁ = I` and `L Q₁ R = N`, in the dense form `J'HJ = I` and
    /// `J'N = [R; 0]` (R upper triangular as stored).
    pub(super) fn assert_factors(s: &ActiveSet, h: &[f64], normals: &[Vec<f64>], tol: f64) {
        let (n, q) = (s.n, s.q);
        assert_eq!(q, normals.len());
        let col = |k: usize| &s.basis[k * n..(k + 1) * n];
        let cols = if s.range_form { q } else { n };
        let metric = |u: &[f64], v: &[f64]| -> f64 {
            if s.range_form {
                u.iter().zip(v).map(|(x, y)| x * y).sum()
            } else {
                (0..n)
                    .map(|i| u[i] * (0..n).map(|k| h[k * n + i] * v[k]).sum::<f64>())
                    .sum()
            }
        };
        for p in 0..cols {
            for r in 0..cols {
                let v = metric(col(p), col(r));
                let want = if p == r { 1.0 } else { 0.0 };
                assert!((v - want).abs() < tol, "basis'basis[{p}][{r}] = {v}");
            }
        }
        for (i, nv) in normals.iter().enumerate() {
            let scale = nv.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            if s.range_form {
                // Q₁ R[:, i], then L times it.
                let mut qr = vec![0.0; n];
                for p in 0..=i {
                    for k in 0..n {
                        qr[k] += col(p)[k] * s.r[i * n + p];
                    }
                }
                for row in 0..n {
                    let lq: f64 = (0..=row).map(|k| s.l[k * n + row] * qr[k]).sum();
                    let err = (lq - nv[row]).abs() / scale;
                    assert!(err < tol, "(LQR)[{row}][{i}] = {lq} vs {}", nv[row]);
                }
            } else {
                for p in 0..n {
                    let v: f64 = col(p).iter().zip(nv).map(|(x, y)| x * y).sum();
                    let want = if p <= i { s.r[i * n + p] } else { 0.0 };
                    let err = (v - want).abs() / scale;
                    assert!(err < tol, "(J'N)[{p}][{i}] = {v} vs {want}");
                }
            }
        }
    }

    /// The working-set minimiser and multipliers of `s` against Gaussian elimination on the
    /// KKT system `[H −N; N' 0] [x; λ] = [−g; b]`.
    fn assert_kkt(
        s: &mut ActiveSet,
        qp: &QpData<'_>,
        h: &[f64],
        normals: &[Vec<f64>],
        tol: f64,
        forward: bool,
    ) {
        let (n, q) = (s.n, s.q);
        s.solve_working_set(qp);
        let dim = n + q;
        let mut kkt = vec![vec![0.0; dim + 1]; dim];
        for i in 0..n {
            for k in 0..n {
                kkt[i][k] = h[k * n + i];
            }
            kkt[i][dim] = -qp.g[i];
        }
        for (j, nv) in normals.iter().enumerate() {
            for i in 0..n {
                kkt[i][n + j] = -nv[i];
                kkt[n + j][i] = nv[i];
            }
            kkt[n + j][dim] = s.bound_of(qp, s.active[j], s.side[j]);
        }
        let sol = gauss(kkt.clone());
        // Backward: the KKT residual of ours at rounding level (always); forward: x and λ
        // against the dense solve (only where the KKT system is well conditioned).
        let mut ours = s.x.clone();
        ours.extend_from_slice(&s.lambda[..q]);
        let entry = kkt.iter().flatten().fold(1.0f64, |m, v| m.max(v.abs()));
        let size = ours.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        for (r, row) in kkt.iter().enumerate() {
            let lhs: f64 = row[..dim].iter().zip(&ours).map(|(a, v)| a * v).sum();
            let res = (lhs - row[dim]).abs();
            assert!(
                res < 1e-13 * entry * size,
                "q = {q}: KKT residual {res:e} in row {r}"
            );
        }
        if !forward {
            return;
        }
        for i in 0..n {
            assert!(
                (s.x[i] - sol[i]).abs() < tol,
                "q = {q}: x[{i}] {} vs {}",
                s.x[i],
                sol[i]
            );
        }
        for j in 0..q {
            let (got, want) = (s.lambda[j], sol[n + j]);
            let err = (got - want).abs();
            assert!(
                err < tol * want.abs().max(1.0),
                "q = {q}: λ[{j}] {got} vs {want}"
            );
        }
    }

    /// Gaussian elimination with partial pivoting on an augmented matrix.
    pub(super) fn gauss(mut m: Vec<Vec<f64>>) -> Vec<f64> {
        let dim = m.len();
        for k in 0..dim {
            let p = (k..dim)
                .max_by(|&a, &b| m[a][k].abs().total_cmp(&m[b][k].abs()))
                .unwrap();
            m.swap(k, p);
            for r in k + 1..dim {
                let f = m[r][k] / m[k][k];
                for c in k..=dim {
                    m[r][c] -= f * m[k][c];
                }
            }
        }
        let mut x = vec![0.0; dim];
        for k in (0..dim).rev() {
            let s: f64 = (k + 1..dim).map(|c| m[k][c] * x[c]).sum();
            x[k] = (m[k][dim] - s) / m[k][k];
        }
        x
    }

    /// A reproducible pseudo-random value in (−1, 1) with varied exponents (so that rounding
    /// depends on the summation order).
    fn value(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let unit = (*seed >> 11) as f64 / (1u64 << 53) as f64;
        let scale = [1.0, 1e-3, 37.0, 1e5][(*seed >> 3) as usize % 4];
        (2.0 * unit - 1.0) * scale
    }

    /// The register-blocked gaxpy is bit-identical to one axpy per column, for every length
    /// (full blocks of 8 and each remainder 4/2/1), column count and a stride above the length.
    #[test]
    fn gaxpy_is_bit_identical_to_column_axpys() {
        let mut seed = 7;
        for len in 0..27 {
            for cols in 0..12 {
                let stride = len + 3;
                let xs: Vec<f64> = (0..cols * stride).map(|_| value(&mut seed)).collect();
                let coef: Vec<f64> = (0..cols).map(|_| value(&mut seed)).collect();
                let y0: Vec<f64> = (0..len).map(|_| value(&mut seed)).collect();
                let mut reference = y0.clone();
                for (l, c) in coef.iter().enumerate() {
                    for (i, r) in reference.iter_mut().enumerate() {
                        *r += c * xs[l * stride + i];
                    }
                }
                let mut y = y0.clone();
                gaxpy(&mut y, &coef, &xs, stride);
                let same = y
                    .iter()
                    .zip(&reference)
                    .all(|(a, b)| a.to_bits() == b.to_bits());
                assert!(same, "len {len}, {cols} columns: {y:?} vs {reference:?}");
            }
        }
    }

    /// The factorisation (register-blocked gaxpy) gives bit for bit the plain left-looking
    /// Cholesky factor of one multiply–add per entry and term, and reports an indefinite matrix.
    #[test]
    fn factorise_matches_column_by_column_cholesky() {
        let mut seed = 3;
        for n in [1, 2, 3, 7, 20, 21] {
            // H = M'M + I, column-major.
            let m: Vec<f64> = (0..n * n).map(|_| value(&mut seed)).collect();
            let mut h = vec![0.0; n * n];
            for i in 0..n {
                for j in 0..n {
                    let s: f64 = (0..n).map(|k| m[i * n + k] * m[j * n + k]).sum();
                    h[j * n + i] = s + if i == j { 1.0 } else { 0.0 };
                }
            }
            let mut reference = vec![0.0; n * n];
            for k in 0..n {
                for i in k..n {
                    let mut acc = h[k * n + i];
                    for p in 0..k {
                        acc += -reference[p * n + k] * reference[p * n + i];
                    }
                    reference[k * n + i] = acc;
                }
                let lkk = reference[k * n + k].sqrt();
                reference[k * n + k] = lkk;
                let inv = 1.0 / lkk;
                for i in k + 1..n {
                    reference[k * n + i] *= inv;
                }
            }
            let zeros = vec![0.0; n];
            let row_len: Vec<usize> = Vec::new();
            let qp = QpData {
                h: &h,
                g: &zeros,
                lb: &zeros,
                ub: &zeros,
                a: &[],
                lba: &[],
                uba: &[],
                row_len: &row_len,
            };
            let mut solver = ActiveSet::new(n, 0, ActiveSetSettings::default());
            assert!(solver.factorise(&qp), "n = {n}");
            for k in 0..n {
                for i in k..n {
                    assert_eq!(
                        solver.l[k * n + i].to_bits(),
                        reference[k * n + i].to_bits(),
                        "n = {n}: L[{i}][{k}]"
                    );
                }
            }
            let mut indefinite = h.clone();
            indefinite[(n - 1) * n + n - 1] = -1.0;
            let qp = QpData {
                h: &indefinite,
                ..qp
            };
            assert!(!solver.factorise(&qp), "n = {n}: indefinite");
        }
    }
}
