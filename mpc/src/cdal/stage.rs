//! The stage form CDAL works on (`mpc.md` §2.2 "data per solve"), built from an
//! [`MpcProblem`] into preallocated buffers, and its diagonal preconditioner.
//!
//! State `s = [δX; δU_{t−1}]`, extended by `δY` when the output matrix does not simply select
//! states (§1 "sparse form"), so that every bound is a box on one coordinate and every
//! coordinate update stays closed-form:
//!
//! ```text
//! s_{k+1} = Ā s_k + B̄ v_k + ē,   v_k = ΔU_k,
//! Ā = [[Ad, Bd, 0], [0, I, 0], [Cd Ad, Cd Bd, 0]],  B̄ = [Bd; I; Cd Bd],  ē = [e; 0; Cd e]
//! J = Σ_{k=1..N} (½ s_kᵀ Q s_k + qᵀ s_k) + Σ_k ½ v_kᵀ R v_k  (+ const)
//! ```
//!
//! With a selecting Cd (every row one unit entry, distinct columns), Wy sits on the selected
//! states directly and the output bounds become bounds on them (no extension).
//!
//! Matrices are stored column-major and dense, with a per-column list of nonzero rows so that a
//! coordinate update touches only the nonzeros (the δU block is an identity, the δY columns of
//! Ā are zero, Q is zero outside the output block).

#![allow(non_snake_case)]

use crate::MpcProblem;

/// A dense column-major matrix with, per column, the rows holding nonzeros.
#[derive(Clone, Debug, Default)]
pub(crate) struct ColMatrix {
    pub nrows: usize,
    pub ncols: usize,
    /// `val[j * nrows + i]`.
    pub val: Vec<f64>,
    /// Nonzero rows of column j: `idx[ptr[j]..ptr[j + 1]]`, their values packed in `packed`.
    pub ptr: Vec<usize>,
    pub idx: Vec<usize>,
    pub packed: Vec<f64>,
}

impl ColMatrix {
    pub fn new(nrows: usize, ncols: usize) -> Self {
        Self {
            nrows,
            ncols,
            val: vec![0.0; nrows * ncols],
            ptr: vec![0; ncols + 1],
            idx: Vec::with_capacity(nrows * ncols),
            packed: Vec::with_capacity(nrows * ncols),
        }
    }
    #[inline]
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.val[j * self.nrows + i]
    }
    #[inline]
    pub fn set(&mut self, i: usize, j: usize, v: f64) {
        self.val[j * self.nrows + i] = v;
    }
    /// Recomputes the nonzero pattern from the values (no allocation: `idx` has full capacity).
    pub fn refresh_pattern(&mut self) {
        self.idx.clear();
        self.packed.clear();
        for j in 0..self.ncols {
            self.ptr[j] = self.idx.len();
            for i in 0..self.nrows {
                let v = self.val[j * self.nrows + i];
                if v != 0.0 {
                    self.idx.push(i);
                    self.packed.push(v);
                }
            }
        }
        self.ptr[self.ncols] = self.idx.len();
    }
    /// Column j's (row, value) nonzeros.
    #[inline]
    pub fn col(&self, j: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let range = self.ptr[j]..self.ptr[j + 1];
        self.idx[range.clone()]
            .iter()
            .copied()
            .zip(self.packed[range].iter().copied())
    }
}

/// How outputs enter the state.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum OutputMap {
    /// Output k is state `sel[k]`.
    Selection(Vec<usize>),
    /// The state is extended by the ny outputs.
    Extended,
    /// A [`StageProblem`] given directly (no MPC problem behind it).
    Generic,
}

impl OutputMap {
    /// Selection when every row of Cd has a single unit entry in distinct columns.
    pub fn detect(p: &MpcProblem) -> Self {
        let (nx, ny) = (p.nx(), p.ny());
        let mut sel = Vec::with_capacity(ny);
        for k in 0..ny {
            let nz: Vec<usize> = (0..nx).filter(|&i| p.Cd[(k, i)] != 0.0).collect();
            if nz.len() != 1 || p.Cd[(k, nz[0])] != 1.0 || sel.contains(&nz[0]) {
                return Self::Extended;
            }
            sel.push(nz[0]);
        }
        Self::Selection(sel)
    }

    /// Whether `p`'s output matrix has the structure this map was built for.
    pub fn fits(&self, p: &MpcProblem) -> bool {
        match self {
            Self::Extended => true,
            Self::Generic => false,
            // Allocation-free re-check of `detect` against the stored selection.
            Self::Selection(sel) => {
                sel.len() == p.ny()
                    && sel.iter().enumerate().all(|(k, &c)| {
                        (0..p.nx()).all(|i| p.Cd[(k, i)] == f64::from(u8::from(i == c)))
                    })
            }
        }
    }
}

/// The (scaled) stage data of one solve.
#[derive(Clone, Debug)]
pub(crate) struct StageData {
    pub ns: usize,
    pub nv: usize,
    pub horizon: usize,
    /// Move blocking: the inputs v_k with k ≥ `free_stages` are fixed at 0 (the control
    /// horizon; `horizon` when no move is blocked). The sweeps skip those coordinates.
    pub free_stages: usize,
    pub map: OutputMap,
    /// Scaled Ã = E Ā E⁻¹ (ns×ns), B̃ = E B̄ (ns×nv), Q̃ = E⁻¹ Q E⁻¹, R.
    pub A: ColMatrix,
    pub B: ColMatrix,
    pub Q: ColMatrix,
    pub R: ColMatrix,
    /// Scaled ẽ, q̃ (ns), s̃_0 (ns).
    pub e: Vec<f64>,
    pub q: Vec<f64>,
    pub s0: Vec<f64>,
    /// Scaled state bounds (ns) and input bounds (nv).
    pub s_lo: Vec<f64>,
    pub s_hi: Vec<f64>,
    pub v_lo: Vec<f64>,
    pub v_hi: Vec<f64>,
    /// Soft output bounds on state coordinate j: the scaled ℓ1 and quadratic weights of the
    /// distance to the box [s_lo, s_hi] (both 0 = a hard box). The slack of `mpc.md` §2.2 is
    /// eliminated: `min_{σ ≥ dist} l1·σ + ½q·σ²` is attained at σ = dist, so the coordinate
    /// stays one coordinate with a closed-form (piecewise quadratic) update.
    pub soft_l1: Vec<f64>,
    /// See `soft_l1`.
    pub soft_q: Vec<f64>,
    /// The preconditioner E (ns); s̃ = E s.
    pub scale: Vec<f64>,
    /// Squared column norms a_j of Ã and b_j of B̃.
    pub a_sq: Vec<f64>,
    /// The data's penalty scale √(λ_min·λ_max) of the coordinate curvature ratios (see
    /// [`StageData::penalty_scale`]); the automatic ρ is a fixed multiple of it.
    pub penalty_scale: f64,
    pub b_sq: Vec<f64>,
    /// Impulse responses Ã^m b̃_j (m = 0…N−1): `impulse[(m·nv + j)·ns + i]` (the state
    /// directions of the dynamics-consistent moves, `sweep.rs`).
    pub impulse: Vec<f64>,
    /// `impulse_curv[(len − 1)·nv + j] = R_jj + Σ_{m<len} φ_mᵀ Q̃ φ_m` with φ_m = Ã^m b̃_j: the
    /// curvature of J along the move of v_{k,j} with len = N − k (soft penalties excluded).
    pub impulse_curv: Vec<f64>,
    /// State coordinates with a nonzero Q̃ column or a soft box (the slope of a move).
    pub weighted_coords: Vec<usize>,
    /// State coordinates with a finite bound (the step limits of a move).
    pub bounded_coords: Vec<usize>,
}

impl StageData {
    pub fn new(p: &MpcProblem) -> Self {
        let map = OutputMap::detect(p);
        let (nx, nu, ny) = (p.nx(), p.nu(), p.ny());
        let ns = nx + nu + if map == OutputMap::Extended { ny } else { 0 };
        Self {
            ns,
            nv: nu,
            horizon: p.horizon,
            free_stages: p.horizon,
            map,
            A: ColMatrix::new(ns, ns),
            B: ColMatrix::new(ns, nu),
            Q: ColMatrix::new(ns, ns),
            R: ColMatrix::new(nu, nu),
            e: vec![0.0; ns],
            q: vec![0.0; ns],
            s0: vec![0.0; ns],
            s_lo: vec![0.0; ns],
            s_hi: vec![0.0; ns],
            v_lo: vec![0.0; nu],
            v_hi: vec![0.0; nu],
            soft_l1: vec![0.0; ns],
            soft_q: vec![0.0; ns],
            scale: vec![1.0; ns],
            a_sq: vec![0.0; ns],
            penalty_scale: 1.0,
            b_sq: vec![0.0; ns.max(nu)],
            impulse: vec![0.0; p.horizon * nu * ns],
            impulse_curv: vec![0.0; p.horizon * nu],
            weighted_coords: Vec::with_capacity(ns),
            bounded_coords: Vec::with_capacity(ns),
        }
    }

    /// Fills the data from `p` (same dimensions and output structure) and scales it; `precondition`
    /// = false keeps E = I (for the invariance check of §2.3), `cost_weight` is the β of
    /// [`StageData::precondition_and_pack`].
    #[allow(clippy::too_many_lines)] // one linear pass of data assembly, block by block
    pub fn load(&mut self, p: &MpcProblem, precondition: bool, cost_weight: f64) {
        let (nx, nu, ny) = (p.nx(), p.nu(), p.ny());
        let ns = self.ns;
        let ext = self.map == OutputMap::Extended;
        self.free_stages = p.free_moves();
        self.A.val.iter_mut().for_each(|v| *v = 0.0);
        self.B.val.iter_mut().for_each(|v| *v = 0.0);
        self.Q.val.iter_mut().for_each(|v| *v = 0.0);
        // Unscaled Ā, B̄, ē, s0.
        for j in 0..nx {
            for i in 0..nx {
                self.A.set(i, j, p.Ad[(i, j)]);
            }
        }
        for j in 0..nu {
            for i in 0..nx {
                self.A.set(i, nx + j, p.Bd[(i, j)]);
                self.B.set(i, j, p.Bd[(i, j)]);
            }
            self.A.set(nx + j, nx + j, 1.0);
            self.B.set(nx + j, j, 1.0);
        }
        for i in 0..nx {
            self.e[i] = p.e[i];
            self.s0[i] = p.x0[i];
        }
        for j in 0..nu {
            self.e[nx + j] = 0.0;
            self.s0[nx + j] = p.u_prev[j];
        }
        for i in 0..ns {
            self.s_lo[i] = f64::NEG_INFINITY;
            self.s_hi[i] = f64::INFINITY;
            self.q[i] = 0.0;
            self.soft_l1[i] = 0.0;
            self.soft_q[i] = 0.0;
        }
        for j in 0..nu {
            self.s_lo[nx + j] = p.u_min[j];
            self.s_hi[nx + j] = p.u_max[j];
            self.v_lo[j] = p.du_min[j];
            self.v_hi[j] = p.du_max[j];
            for i in 0..nu {
                self.R.set(i, j, p.Wdu[(i, j)]);
            }
        }
        // Output block: where output k lives in s.
        let out = |k: usize, map: &OutputMap| match map {
            OutputMap::Selection(sel) => sel[k],
            // `load` is only called on MPC workspaces (`fits` rejects the generic map).
            OutputMap::Extended | OutputMap::Generic => nx + nu + k,
        };
        if ext {
            let y0 = nx + nu;
            for k in 0..ny {
                // Rows of Cd Ā (first nx + nu columns) and Cd B̄, Cd e, Cd x0.
                for j in 0..nx + nu {
                    let v: f64 = (0..nx).map(|i| p.Cd[(k, i)] * self.A.get(i, j)).sum();
                    self.A.set(y0 + k, j, v);
                }
                for j in 0..nu {
                    let v: f64 = (0..nx).map(|i| p.Cd[(k, i)] * p.Bd[(i, j)]).sum();
                    self.B.set(y0 + k, j, v);
                }
                self.e[y0 + k] = (0..nx).map(|i| p.Cd[(k, i)] * p.e[i]).sum();
                self.s0[y0 + k] = (0..nx).map(|i| p.Cd[(k, i)] * p.x0[i]).sum();
            }
        }
        for k in 0..ny {
            let sk = out(k, &self.map);
            self.s_lo[sk] = self.s_lo[sk].max(p.y_min[k]);
            self.s_hi[sk] = self.s_hi[sk].min(p.y_max[k]);
            if let Some(soft) = p.soft.as_ref().filter(|s| s.is_soft(k)) {
                self.soft_l1[sk] = soft.l1[k];
                self.soft_q[sk] = soft.quadratic[k];
            }
            let mut wr = 0.0;
            for l in 0..ny {
                let sl = out(l, &self.map);
                self.Q.set(sk, sl, p.Wy[(k, l)]);
                wr += p.Wy[(k, l)] * p.dr[l];
            }
            self.q[sk] = -wr;
        }
        self.precondition_and_pack(precondition, cost_weight);
    }

    /// Scales the unscaled data in the buffers by the preconditioner
    /// E_j = √(‖Ā_{:,j}‖₂² + β·Q_jj) (1 for a zero value, or everywhere when `precondition` is
    /// false) and refreshes the patterns.
    ///
    /// Exact coordinate minimisation is invariant under a diagonal change of variables, so E
    /// acts only through the penalty: the AL term ρ‖E r‖² is a per-row penalty ρ·E_i² on the
    /// dynamics row of coordinate i. The column norm balances ρ against the row's coupling;
    /// the β·Q_jj part raises the penalty on the rows of weighted (output) coordinates, whose
    /// multipliers are the slow dual mode at a uniform penalty (AFTI-16: the pitch and
    /// attack-angle rows, ≈ 2 000 outer iterations from a set-point step with the inner problem
    /// solved to 1e-10; `Settings::cost_weight`).
    fn precondition_and_pack(&mut self, precondition: bool, cost_weight: f64) {
        let (ns, nu) = (self.ns, self.nv);
        for j in 0..ns {
            let n2: f64 = (0..ns)
                .map(|i| self.A.get(i, j).powi(2))
                .sum::<f64>()
                .sqrt();
            let n2 = (n2 * n2 + cost_weight * self.Q.get(j, j)).sqrt();
            self.scale[j] = if precondition && n2 > 1e-12 { n2 } else { 1.0 };
        }
        for j in 0..ns {
            for i in 0..ns {
                let (ei, ej) = (self.scale[i], self.scale[j]);
                let a = self.A.get(i, j);
                self.A.set(i, j, ei * a / ej);
                let q = self.Q.get(i, j);
                self.Q.set(i, j, q / (ei * ej));
            }
        }
        for j in 0..nu {
            for i in 0..ns {
                let b = self.B.get(i, j);
                self.B.set(i, j, self.scale[i] * b);
            }
        }
        for i in 0..ns {
            let ei = self.scale[i];
            self.e[i] *= ei;
            self.s0[i] *= ei;
            self.q[i] /= ei;
            self.s_lo[i] *= ei;
            self.s_hi[i] *= ei;
            // dist(s̃) = E·dist(s): l1·dist = (l1/E)·dist(s̃), ½q·dist² = ½(q/E²)·dist(s̃)².
            self.soft_l1[i] /= ei;
            self.soft_q[i] /= ei * ei;
        }
        for m in [&mut self.A, &mut self.B, &mut self.Q, &mut self.R] {
            m.refresh_pattern();
        }
        for j in 0..ns {
            self.a_sq[j] = self.A.col(j).map(|(_, v)| v * v).sum();
        }
        for j in 0..nu {
            self.b_sq[j] = self.B.col(j).map(|(_, v)| v * v).sum();
        }
        self.penalty_scale = self.penalty_scale();
        self.impulse_responses();
    }

    /// The penalty scale of the scaled data: for each coordinate the ratio of its cost
    /// curvature to its penalty curvature per unit ρ — Q̃_jj / (1 + a_j) for a weighted state
    /// (its rows r_{k−1} and r_k), R_jj / b_j for an input —, and of the positive ratios
    /// √(min · max), the geometric mean of the extremes (1 if no ratio is positive).
    ///
    /// Why: ρ well above every ratio makes the coordinate descent see mostly the penalty (the
    /// cost-carrying null-space direction of the dynamics then converges slowly, the stall of
    /// the CSTR's unstable samples at ρ = 1, where Q̃ of C_A is 0.011), ρ well below makes the
    /// multiplier iteration slow; the geometric mean is the classical balance of the two
    /// extremes (as √(λ_min·λ_max) for ADMM). It is invariant under scaling the cost
    /// together with ρ only approximately (E contains β·Q_jj), and continuous in the data, so
    /// the iterates stay smooth in the data.
    fn penalty_scale(&self) -> f64 {
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        let mut take = |x: f64| {
            if x > 0.0 && x.is_finite() {
                lo = lo.min(x);
                hi = hi.max(x);
            }
        };
        for j in 0..self.ns {
            take(self.Q.get(j, j) / (1.0 + self.a_sq[j]));
        }
        for j in 0..self.nv {
            if self.b_sq[j] > 0.0 {
                take(self.R.get(j, j) / self.b_sq[j]);
            }
        }
        if hi > 0.0 { (lo * hi).sqrt() } else { 1.0 }
    }

    /// Fills `impulse`, `impulse_curv`, `weighted_coords` and `bounded_coords` from the scaled
    /// data.
    fn impulse_responses(&mut self) {
        let (ns, nv, n) = (self.ns, self.nv, self.horizon);
        for j in 0..nv {
            let first = &mut self.impulse[j * ns..(j + 1) * ns];
            first.iter_mut().for_each(|x| *x = 0.0);
            for (i, b) in self.B.col(j) {
                first[i] = b;
            }
            for m in 1..n {
                let (head, tail) = self.impulse.split_at_mut((m * nv + j) * ns);
                let prev = &head[((m - 1) * nv + j) * ns..((m - 1) * nv + j + 1) * ns];
                let cur = &mut tail[..ns];
                cur.iter_mut().for_each(|x| *x = 0.0);
                for (c, &p) in prev.iter().enumerate() {
                    if p != 0.0 {
                        for (i, a) in self.A.col(c) {
                            cur[i] += a * p;
                        }
                    }
                }
            }
            let mut curv = self.R.get(j, j);
            for m in 0..n {
                let phi = &self.impulse[(m * nv + j) * ns..(m * nv + j + 1) * ns];
                for (c, &p) in phi.iter().enumerate() {
                    if p != 0.0 {
                        for (i, qv) in self.Q.col(c) {
                            curv += phi[i] * qv * p;
                        }
                    }
                }
                self.impulse_curv[m * nv + j] = curv;
            }
        }
        self.weighted_coords.clear();
        self.bounded_coords.clear();
        for i in 0..ns {
            if self.Q.ptr[i + 1] > self.Q.ptr[i] || self.is_soft(i) {
                self.weighted_coords.push(i);
            }
            if self.s_lo[i].is_finite() || self.s_hi[i].is_finite() {
                self.bounded_coords.push(i);
            }
        }
    }

    /// The impulse response Ã^m b̃_j (ns).
    #[inline]
    pub fn impulse_of(&self, m: usize, j: usize) -> &[f64] {
        let at = (m * self.nv + j) * self.ns;
        &self.impulse[at..at + self.ns]
    }
}

impl StageData {
    /// The box of input coordinate j of v_k: [0, 0] for a blocked move (k ≥ `free_stages`).
    #[inline]
    pub fn input_box(&self, k: usize, j: usize) -> (f64, f64) {
        if k < self.free_stages {
            (self.v_lo[j], self.v_hi[j])
        } else {
            (0.0, 0.0)
        }
    }

    /// Whether state coordinate j has a soft box.
    #[inline]
    pub fn is_soft(&self, j: usize) -> bool {
        self.soft_q[j] > 0.0
    }

    /// A value for state coordinate j inside its admissible set: clipped into a hard box, kept
    /// as it is for a soft one.
    #[inline]
    pub fn admissible(&self, j: usize, x: f64) -> f64 {
        if self.is_soft(j) {
            x
        } else {
            x.clamp(self.s_lo[j], self.s_hi[j])
        }
    }

    /// The exact minimiser over coordinate j of `½ curv (x − x_u)² + φ_j(x)`, φ_j the box's
    /// indicator (hard) or `l1·dist + ½q·dist²` (soft): on each side of the box the quadratic
    /// pieces have closed-form minimisers; at most one of them lies on its side (convexity),
    /// else the box's clip is optimal.
    #[inline]
    pub fn state_minimiser(&self, j: usize, x_u: f64, curv: f64) -> f64 {
        let (lo, hi) = (self.s_lo[j], self.s_hi[j]);
        if !self.is_soft(j) {
            return x_u.clamp(lo, hi);
        }
        let (l1, q) = (self.soft_l1[j], self.soft_q[j]);
        if hi.is_finite() {
            let above = (curv * x_u - l1 + q * hi) / (curv + q);
            if above > hi {
                return above;
            }
        }
        if lo.is_finite() {
            let below = (curv * x_u + l1 + q * lo) / (curv + q);
            if below < lo {
                return below;
            }
        }
        x_u.clamp(lo, hi)
    }

    /// The subdifferential `[left, right]` of the soft penalty of coordinate j at x (zero for a
    /// hard coordinate, whose box the KKT test handles by projection).
    #[inline]
    pub fn soft_subgradient(&self, j: usize, x: f64) -> (f64, f64) {
        let (lo, hi, l1, q) = (self.s_lo[j], self.s_hi[j], self.soft_l1[j], self.soft_q[j]);
        let side = |above: bool| {
            if above {
                l1 + q * (x - hi)
            } else {
                -l1 - q * (lo - x)
            }
        };
        let right = if x >= hi {
            side(true)
        } else if x < lo {
            side(false)
        } else {
            0.0
        };
        let left = if x > hi {
            side(true)
        } else if x <= lo {
            side(false)
        } else {
            0.0
        };
        (left, right)
    }

    /// The largest unscaled distance of a soft coordinate of s_1 … s_N to its box (the largest
    /// output-bound violation of the iterate).
    pub fn soft_violation(&self, s: &[f64]) -> f64 {
        let ns = self.ns;
        let mut worst = 0.0f64;
        for k in 1..=self.horizon {
            for j in (0..ns).filter(|&j| self.is_soft(j)) {
                let x = s[k * ns + j];
                let d = (x - self.s_hi[j]).max(self.s_lo[j] - x).max(0.0);
                worst = worst.max(d / self.scale[j]);
            }
        }
        worst
    }
}

/// A box-constrained linear MPC QP given directly in stage form (`mpc.md` §2.2 "data per
/// solve"), for problems that are not Δu-tracking problems, e.g. the benchmark harness's
/// generic LTI MPC:
///
/// ```text
/// min Σ_{k=1..N} (½ s_kᵀ Q s_k + qᵀ s_k) + Σ_{k=0..N−1} ½ v_kᵀ R v_k
/// s.t. s_{k+1} = A s_k + B v_k + e,  s_min ≤ s_k ≤ s_max (k ≥ 1),  v_min ≤ v_k ≤ v_max
/// ```
///
/// Q symmetric PSD, R symmetric positive definite, every bound possibly infinite.
#[derive(Clone, Debug)]
pub struct StageProblem {
    /// ns×ns.
    pub A: faer::Mat<f64>,
    /// ns×nv.
    pub B: faer::Mat<f64>,
    /// ns.
    pub e: Vec<f64>,
    /// ns×ns.
    pub Q: faer::Mat<f64>,
    /// ns.
    pub q: Vec<f64>,
    /// nv×nv.
    pub R: faer::Mat<f64>,
    /// The fixed initial state (ns).
    pub s0: Vec<f64>,
    /// N ≥ 1.
    pub horizon: usize,
    /// State bounds (ns each).
    pub s_min: Vec<f64>,
    /// See `s_min`.
    pub s_max: Vec<f64>,
    /// Input bounds (nv each).
    pub v_min: Vec<f64>,
    /// See `v_min`.
    pub v_max: Vec<f64>,
}

impl StageProblem {
    /// The cost of the input sequence `v` (stage-major), simulating the dynamics from s0.
    pub fn objective(&self, v: &[f64]) -> f64 {
        self.objective_in(v, &mut vec![0.0; 2 * self.A.nrows()])
    }

    /// [`StageProblem::objective`] in caller-provided scratch of ≥ 2·ns entries.
    pub fn objective_in(&self, v: &[f64], work: &mut [f64]) -> f64 {
        let (ns, nv) = (self.A.nrows(), self.B.ncols());
        let (s, next) = work.split_at_mut(ns);
        let next = &mut next[..ns];
        s.copy_from_slice(&self.s0);
        let mut j = 0.0;
        for k in 0..self.horizon {
            let vk = &v[k * nv..(k + 1) * nv];
            for (i, n) in next.iter_mut().enumerate() {
                *n = self.e[i]
                    + (0..ns).map(|c| self.A[(i, c)] * s[c]).sum::<f64>()
                    + (0..nv).map(|c| self.B[(i, c)] * vk[c]).sum::<f64>();
            }
            s.copy_from_slice(next);
            for a in 0..ns {
                j += self.q[a] * s[a];
                for b in 0..ns {
                    j += 0.5 * s[a] * self.Q[(a, b)] * s[b];
                }
            }
            for a in 0..nv {
                for b in 0..nv {
                    j += 0.5 * vk[a] * self.R[(a, b)] * vk[b];
                }
            }
        }
        j
    }
}

impl StageData {
    /// A workspace for stage problems of `p`'s dimensions.
    pub fn new_stage(p: &StageProblem) -> Self {
        let (ns, nv) = (p.A.nrows(), p.B.ncols());
        Self {
            ns,
            nv,
            horizon: p.horizon,
            free_stages: p.horizon,
            map: OutputMap::Generic,
            A: ColMatrix::new(ns, ns),
            B: ColMatrix::new(ns, nv),
            Q: ColMatrix::new(ns, ns),
            R: ColMatrix::new(nv, nv),
            e: vec![0.0; ns],
            q: vec![0.0; ns],
            s0: vec![0.0; ns],
            s_lo: vec![0.0; ns],
            s_hi: vec![0.0; ns],
            v_lo: vec![0.0; nv],
            v_hi: vec![0.0; nv],
            soft_l1: vec![0.0; ns],
            soft_q: vec![0.0; ns],
            scale: vec![1.0; ns],
            a_sq: vec![0.0; ns],
            penalty_scale: 1.0,
            b_sq: vec![0.0; ns.max(nv)],
            impulse: vec![0.0; p.horizon * nv * ns],
            impulse_curv: vec![0.0; p.horizon * nv],
            weighted_coords: Vec::with_capacity(ns),
            bounded_coords: Vec::with_capacity(ns),
        }
    }

    /// Whether `p` has the dimensions of this workspace.
    pub fn fits_stage(&self, p: &StageProblem) -> bool {
        self.map == OutputMap::Generic
            && p.horizon == self.horizon
            && p.A.nrows() == self.ns
            && p.A.ncols() == self.ns
            && p.B.nrows() == self.ns
            && p.B.ncols() == self.nv
            && p.Q.nrows() == self.ns
            && p.Q.ncols() == self.ns
            && p.R.nrows() == self.nv
            && p.R.ncols() == self.nv
            && [&p.e, &p.q, &p.s0, &p.s_min, &p.s_max]
                .iter()
                .all(|v| v.len() == self.ns)
            && p.v_min.len() == self.nv
            && p.v_max.len() == self.nv
    }

    /// Fills the data from a stage problem and scales it.
    pub fn load_stage(&mut self, p: &StageProblem, precondition: bool, cost_weight: f64) {
        let (ns, nv) = (self.ns, self.nv);
        for j in 0..ns {
            for i in 0..ns {
                self.A.set(i, j, p.A[(i, j)]);
                self.Q.set(i, j, p.Q[(i, j)]);
            }
        }
        for j in 0..nv {
            for i in 0..ns {
                self.B.set(i, j, p.B[(i, j)]);
            }
            for i in 0..nv {
                self.R.set(i, j, p.R[(i, j)]);
            }
        }
        self.e.copy_from_slice(&p.e);
        self.q.copy_from_slice(&p.q);
        self.s0.copy_from_slice(&p.s0);
        self.s_lo.copy_from_slice(&p.s_min);
        self.s_hi.copy_from_slice(&p.s_max);
        self.v_lo.copy_from_slice(&p.v_min);
        self.v_hi.copy_from_slice(&p.v_max);
        self.precondition_and_pack(precondition, cost_weight);
    }
}
