//! The reference QP path: the sparse MPC QP handed to clarabel (an interior-point method) at
//! tight tolerances. It is the robust yardstick the fast solvers are tested against, and users
//! can pick it for the closed loop; it is not a fast solver (no warm start: clarabel has none).
//!
//! Variables, stage t = 0..T−1: `(ΔU_t, δX_{t+1}, δU_t)`. Equalities: the dynamics
//! `δX_{t+1} = Ad δX_t + Bd δU_t + e` and `δU_t = δU_{t−1} + ΔU_t`. Inequalities: one row per
//! finite bound on ΔU_t, δU_t and `Cd δX_{t+1}` (infinite bounds produce no row).
//! Cost: `½‖Cd δX_{t+1} − δr‖²_{Wy} + ½‖ΔU_t‖²_{WΔu}` (P upper triangle only, as clarabel wants).
//! Soft output bounds: one slack `s ≥ 0` per softened output per stage after all stage
//! variables, in both of that output's rows (`Cd δX − s ≤ y_max`, `−Cd δX − s ≤ −y_min`), with
//! cost `l1·s + ½·quadratic·s²`; a solution with a slack above `RELAXED_TOLERANCE` is `Relaxed`.
//!
//! **Resident solver.** Setting clarabel up (CSC assembly from triplets, the KKT pattern, its
//! fill-reducing ordering and symbolic factorisation, all allocated) is paid once per sparsity
//! pattern, not per QP: the assembly writes into reused triplet buffers, and when the pattern
//! (dimensions, cones and every triplet's position; exact zeros are dropped, so a value that
//! becomes zero changes it) equals the resident solver's, the new values are written into its
//! data in place. clarabel's own `update_P`/`update_A` keep the equilibration computed at
//! setup, which would make the answer depend on the first QP of the loop; here the data are
//! re-equilibrated instead, exactly as a fresh setup does (scalings reset to one, clarabel's
//! Ruiz pass on the raw data), and the scaled matrices are then handed to the KKT system through
//! `update_P`/`update_A` with unit scalings. A reused solve therefore works on bit-identical
//! data and gives the fresh setup's iterates (`mpc/tests/clarabel_reuse.rs`). A new pattern, a
//! row clarabel's presolve would drop (bound ≥ its infinity), or a refused update sets up anew.
//!
//! **Polish.** An interior-point solution at gap tolerance ε is accurate only to about √ε in
//! directions of small curvature (on a double integrator with a long active output bound,
//! ~2e-6 in Δu at ε = 1e-12), too coarse to referee a 1e-6 agreement. So after clarabel
//! succeeds, the inequality rows whose dual exceeds their slack are taken as active and the
//! equality-constrained KKT system `[[P, Aᵀ_act], [A_act, 0]]` is solved by a sparse LU; the
//! polished point replaces clarabel's if it is feasible (rows within 1e-9) and its active
//! multipliers have the right sign (≥ −1e-9), as the benchmark harness's reference does.

use crate::problem::soft::RELAXED_TOLERANCE;
use crate::{MpcProblem, MpcSolver, Solution, SolveStatus};
use clarabel::algebra::CscMatrix;
use clarabel::solver::traits::ProblemData;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT,
    SolverStatus, ZeroConeT,
};
use std::time::Instant;

/// Settings of the reference path.
#[derive(Clone, Copy, Debug)]
pub struct ClarabelSettings {
    /// Absolute and relative duality-gap tolerance and feasibility tolerance (default 1e-12).
    pub tolerance: f64,
    /// Interior-point iteration limit (default 200).
    pub max_iter: u32,
}

impl Default for ClarabelSettings {
    fn default() -> Self {
        Self {
            tolerance: 1e-12,
            max_iter: 200,
        }
    }
}

/// The clarabel adapter (see the module doc).
pub struct ClarabelMpc {
    solver_settings: DefaultSettings<f64>,
    solution: Solution,
    /// Assembly buffers, refilled for every QP (capacity kept).
    qp: SparseQp,
    /// The solver of the last sparsity pattern.
    resident: Option<Resident>,
    setups: usize,
}

impl ClarabelMpc {
    /// An adapter for problems of `problem`'s dimensions.
    pub fn new(problem: &MpcProblem, settings: ClarabelSettings) -> Self {
        let tol = settings.tolerance;
        let solver_settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .max_iter(settings.max_iter)
            .tol_gap_abs(tol)
            .tol_gap_rel(tol)
            .tol_feas(tol)
            .build()
            .expect("the settings above are valid");
        Self {
            solver_settings,
            solution: Solution::zeros(problem.horizon, problem.nu()),
            qp: SparseQp::default(),
            resident: None,
            setups: 0,
        }
    }

    /// How many times a clarabel solver was set up from scratch (the first QP and every change
    /// of sparsity pattern); the other solves refreshed the resident solver's data in place.
    pub fn setups(&self) -> usize {
        self.setups
    }

    /// Makes the resident solver hold the data of `self.qp`: refreshed in place when the
    /// pattern is unchanged, else set up anew. False (and no resident solver) when clarabel
    /// refuses the data.
    fn prepare(&mut self) -> bool {
        let qp = &self.qp;
        let refreshed = match &mut self.resident {
            Some(r) if r.matches(qp) && !has_presolvable_row(qp) => {
                r.refresh(qp, &self.solver_settings)
            }
            _ => false,
        };
        if !refreshed {
            self.resident = None;
            self.resident = Resident::new(qp, &self.solver_settings);
            self.setups += 1;
        }
        self.resident.is_some()
    }
}

/// Coordinate-form entries (exact zeros are not stored).
#[derive(Default)]
struct Triplets {
    rows: Vec<usize>,
    cols: Vec<usize>,
    vals: Vec<f64>,
}

impl Triplets {
    fn push(&mut self, r: usize, c: usize, v: f64) {
        if v != 0.0 {
            self.rows.push(r);
            self.cols.push(c);
            self.vals.push(v);
        }
    }

    fn clear(&mut self) {
        self.rows.clear();
        self.cols.clear();
        self.vals.clear();
    }

    fn iter(&self) -> impl Iterator<Item = (usize, usize, f64)> + '_ {
        self.rows
            .iter()
            .zip(&self.cols)
            .zip(&self.vals)
            .map(|((&i, &j), &v)| (i, j, v))
    }

    fn same_pattern(&self, rows: &[usize], cols: &[usize]) -> bool {
        self.rows == rows && self.cols == cols
    }

    fn to_csc(&self, m: usize, n: usize) -> CscMatrix<f64> {
        CscMatrix::new_from_triplets(
            m,
            n,
            self.rows.clone(),
            self.cols.clone(),
            self.vals.clone(),
        )
    }
}

/// The sparse QP: P (upper triangle), q, A, b, the number of leading equality rows.
#[derive(Default)]
struct SparseQp {
    n: usize,
    p: Triplets,
    q: Vec<f64>,
    a: Triplets,
    b: Vec<f64>,
    n_eq: usize,
}

/// A row clarabel's presolve would remove (bound at or above its infinity): a fresh setup
/// would solve a reduced problem, so the resident solver is not refreshed for it.
fn has_presolvable_row(qp: &SparseQp) -> bool {
    let inf = (1.0 - 10.0 * f64::EPSILON) * clarabel::get_infinity();
    qp.b[qp.n_eq..].iter().any(|&v| v > inf)
}

/// A set-up clarabel solver and what is needed to refresh its data in place.
struct Resident {
    solver: DefaultSolver<f64>,
    /// The pattern it was set up with: triplet positions of P and A, equality rows.
    p_rows: Vec<usize>,
    p_cols: Vec<usize>,
    a_rows: Vec<usize>,
    a_cols: Vec<usize>,
    n_eq: usize,
    /// Index of each triplet in the solver's CSC value arrays of P and A (empty and
    /// `reusable` false when clarabel's presolve reduced the problem: its data are not ours).
    reusable: bool,
    p_slot: Vec<usize>,
    a_slot: Vec<usize>,
    /// Scratch: the equilibrated values, and unit scalings for handing them over.
    p_scaled: Vec<f64>,
    a_scaled: Vec<f64>,
    ones_n: Vec<f64>,
    ones_m: Vec<f64>,
}

impl Resident {
    fn new(qp: &SparseQp, settings: &DefaultSettings<f64>) -> Option<Self> {
        let (n, m) = (qp.n, qp.b.len());
        let p = qp.p.to_csc(n, n);
        let a = qp.a.to_csc(m, n);
        let cones = [ZeroConeT(qp.n_eq), NonnegativeConeT(m - qp.n_eq)];
        let solver = DefaultSolver::new(&p, &qp.q, &a, &qp.b, &cones, settings.clone()).ok()?;
        let found = if solver.is_data_update_allowed() {
            slots(&solver.data.P, &qp.p).zip(slots(&solver.data.A, &qp.a))
        } else {
            None
        };
        let reusable = found.is_some();
        let (p_slot, a_slot) = found.unwrap_or_default();
        Some(Self {
            p_scaled: vec![0.0; solver.data.P.nzval.len()],
            a_scaled: vec![0.0; solver.data.A.nzval.len()],
            ones_n: vec![1.0; n],
            ones_m: vec![1.0; m],
            solver,
            p_rows: qp.p.rows.clone(),
            p_cols: qp.p.cols.clone(),
            a_rows: qp.a.rows.clone(),
            a_cols: qp.a.cols.clone(),
            n_eq: qp.n_eq,
            reusable,
            p_slot,
            a_slot,
        })
    }

    /// Reusable, and the same dimensions, cones and triplet pattern as at setup.
    fn matches(&self, qp: &SparseQp) -> bool {
        self.reusable
            && qp.n == self.solver.data.n
            && qp.b.len() == self.solver.data.m
            && qp.n_eq == self.n_eq
            && qp.p.same_pattern(&self.p_rows, &self.p_cols)
            && qp.a.same_pattern(&self.a_rows, &self.a_cols)
    }

    /// Writes the raw data of `qp` into the solver, re-equilibrates it as a fresh setup does
    /// and hands the scaled matrices to the KKT system (module doc). False when clarabel refuses
    /// an update (the solver is then unusable and set up anew).
    fn refresh(&mut self, qp: &SparseQp, settings: &DefaultSettings<f64>) -> bool {
        let s = &mut self.solver;
        if !s.is_data_update_allowed() {
            return false;
        }
        let data = &mut s.data;
        data.P.nzval.fill(0.0);
        for (&slot, &v) in self.p_slot.iter().zip(&qp.p.vals) {
            data.P.nzval[slot] += v;
        }
        data.A.nzval.fill(0.0);
        for (&slot, &v) in self.a_slot.iter().zip(&qp.a.vals) {
            data.A.nzval[slot] += v;
        }
        data.q.copy_from_slice(&qp.q);
        data.b.copy_from_slice(&qp.b);
        let eq = &mut data.equilibration;
        for v in [&mut eq.d, &mut eq.dinv, &mut eq.e, &mut eq.einv] {
            v.fill(1.0);
        }
        eq.c = 1.0;
        data.equilibrate(&s.cones, settings);
        self.p_scaled.copy_from_slice(&s.data.P.nzval);
        self.a_scaled.copy_from_slice(&s.data.A.nzval);
        // update_P/update_A scale their input by the stored equilibration: with unit scalings
        // swapped in they take the scaled values as they are (×1 is exact).
        let eq = &mut s.data.equilibration;
        std::mem::swap(&mut eq.d, &mut self.ones_n);
        std::mem::swap(&mut eq.e, &mut self.ones_m);
        let c = std::mem::replace(&mut eq.c, 1.0);
        let pushed = s.update_P(&self.p_scaled).is_ok() && s.update_A(&self.a_scaled).is_ok();
        let eq = &mut s.data.equilibration;
        std::mem::swap(&mut eq.d, &mut self.ones_n);
        std::mem::swap(&mut eq.e, &mut self.ones_m);
        eq.c = c;
        // Empty updates of q and b change nothing but drop clarabel's cached norms of them.
        pushed && s.update_q(&[]).is_ok() && s.update_b(&[]).is_ok()
    }
}

/// Index of every triplet in the value array of `m` (None if one is not stored there).
fn slots(m: &CscMatrix<f64>, t: &Triplets) -> Option<Vec<usize>> {
    t.rows
        .iter()
        .zip(&t.cols)
        .map(|(&r, &c)| {
            let (first, last) = (m.colptr[c], m.colptr[c + 1]);
            let k = m.rowval[first..last].binary_search(&r).ok()?;
            Some(first + k)
        })
        .collect()
}

/// The polish of the module doc: `Some(x)` when the active-set KKT solve gives a feasible
/// point with correctly signed multipliers.
fn polish(qp: &SparseQp, x: &[f64], z: &[f64], s: &[f64]) -> Option<Vec<f64>> {
    use faer::Col;
    use faer::prelude::Solve;
    use faer::sparse::{SparseColMat, Triplet};
    let n = qp.n;
    let m = qp.b.len();
    let active: Vec<bool> = (0..m).map(|i| i < qp.n_eq || z[i] > s[i]).collect();
    let mut pos = vec![usize::MAX; m];
    let mut k = 0;
    for i in 0..m {
        if active[i] {
            pos[i] = n + k;
            k += 1;
        }
    }
    let dim = n + k;
    let mut trip = Vec::new();
    for (i, j, v) in qp.p.iter() {
        trip.push(Triplet::new(i, j, v));
        if i != j {
            trip.push(Triplet::new(j, i, v));
        }
    }
    for (i, j, v) in qp.a.iter() {
        if active[i] {
            trip.push(Triplet::new(pos[i], j, v));
            trip.push(Triplet::new(j, pos[i], v));
        }
    }
    // A tiny negative (2,2) diagonal keeps the LU well-posed for dependent active rows.
    for i in n..dim {
        trip.push(Triplet::new(i, i, -1e-14));
    }
    let kkt = SparseColMat::<usize, f64>::try_new_from_triplets(dim, dim, &trip).ok()?;
    let lu = kkt.sp_lu().ok()?;
    let mut rhs = Col::<f64>::zeros(dim);
    for i in 0..n {
        rhs[i] = -qp.q[i];
    }
    for i in 0..m {
        if active[i] {
            rhs[pos[i]] = qp.b[i];
        }
    }
    let sol = lu.solve(&rhs);
    let xp: Vec<f64> = (0..n).map(|i| sol[i]).collect();
    if xp.iter().any(|v| !v.is_finite()) {
        return None;
    }
    // Feasibility of every row, sign of the active inequality multipliers.
    let mut ax = vec![0.0; m];
    for (i, j, v) in qp.a.iter() {
        ax[i] += v * xp[j];
    }
    let scale = 1.0 + x.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let mut signs_ok = true;
    for i in 0..m {
        let viol = ax[i] - qp.b[i];
        if (i < qp.n_eq && viol.abs() > 1e-9 * scale) || (i >= qp.n_eq && viol > 1e-9 * scale) {
            return None;
        }
        if i >= qp.n_eq && active[i] && sol[pos[i]] < -1e-9 {
            signs_ok = false;
        }
    }
    // Dependent active rows (e.g. a u bound and a Δu bound active together) leave the
    // multipliers non-unique, so a wrong sign is not proof of a wrong active set: then the
    // polished point is kept only if it is no worse than clarabel's (feasible, lower cost).
    let cost = |v: &[f64]| {
        let mut c: f64 = qp.q.iter().zip(v).map(|(a, b)| a * b).sum();
        for (i, j, p) in qp.p.iter() {
            c += if i == j {
                0.5 * p * v[i] * v[i]
            } else {
                p * v[i] * v[j]
            };
        }
        c
    };
    if signs_ok || cost(&xp) <= cost(x) + 1e-12 * (1.0 + cost(x).abs()) {
        Some(xp)
    } else {
        None
    }
}

/// Fills `qp` (buffers cleared, capacity kept) with the sparse QP of `p`.
#[allow(clippy::too_many_lines)] // one linear pass of data assembly, block by block
fn assemble(p: &MpcProblem, qp: &mut SparseQp) {
    let (nx, nu, ny, t_h) = (p.nx(), p.nu(), p.ny(), p.horizon);
    let stage = 2 * nu + nx;
    let soft: Vec<usize> = p.soft.iter().flat_map(|s| s.soft_outputs()).collect();
    let ns = soft.len();
    let n_states = t_h * stage;
    let n = n_states + t_h * ns;
    // Slack of output k at stage t (k soft), after all stage variables.
    let slack_at = |t: usize, k: usize| {
        soft.iter()
            .position(|&i| i == k)
            .map(|j| n_states + t * ns + j)
    };
    let du_at = |t: usize| t * stage;
    let x_at = |t: usize| t * stage + nu; // δX_{t+1}
    let u_at = |t: usize| t * stage + nu + nx;

    // Cost: CᵀWyC on δX_{t+1}, WΔu on ΔU_t, q = −CᵀWy δr.
    let mut ctwc = vec![0.0; nx * nx];
    let mut ctw_r = vec![0.0; nx];
    for i in 0..nx {
        for k in 0..ny {
            let mut wc_k = 0.0; // (Wy C)_{k,i}
            for l in 0..ny {
                wc_k += p.Wy[(k, l)] * p.Cd[(l, i)];
            }
            ctw_r[i] += wc_k * p.dr[k];
            for j in 0..nx {
                ctwc[j * nx + i] += p.Cd[(k, j)] * wc_k;
            }
        }
    }
    qp.n = n;
    qp.p.clear();
    qp.a.clear();
    qp.b.clear();
    qp.q.clear();
    qp.q.resize(n, 0.0);
    let (pt, q) = (&mut qp.p, &mut qp.q);
    for t in 0..t_h {
        for j in 0..nu {
            for i in 0..=j {
                pt.push(du_at(t) + i, du_at(t) + j, p.Wdu[(i, j)]);
            }
        }
        for j in 0..nx {
            for i in 0..=j {
                pt.push(x_at(t) + i, x_at(t) + j, ctwc[j * nx + i]);
            }
            q[x_at(t) + j] = -ctw_r[j];
        }
        if let Some(w) = &p.soft {
            for &k in &soft {
                let c = slack_at(t, k).expect("a soft output");
                // The slack's diagonal is kept even when zero (a pure L1 slack).
                pt.rows.push(c);
                pt.cols.push(c);
                pt.vals.push(w.quadratic[k]);
                q[c] = w.l1[k];
            }
        }
    }

    let (a, b) = (&mut qp.a, &mut qp.b);
    let mut row = 0;
    for t in 0..t_h {
        for i in 0..nx {
            a.push(row, x_at(t) + i, 1.0);
            let mut rhs = p.e[i];
            for k in 0..nx {
                if t == 0 {
                    rhs += p.Ad[(i, k)] * p.x0[k];
                } else {
                    a.push(row, x_at(t - 1) + k, -p.Ad[(i, k)]);
                }
            }
            for k in 0..nu {
                a.push(row, u_at(t) + k, -p.Bd[(i, k)]);
            }
            b.push(rhs);
            row += 1;
        }
        for j in 0..nu {
            a.push(row, u_at(t) + j, 1.0);
            a.push(row, du_at(t) + j, -1.0);
            if t == 0 {
                b.push(p.u_prev[j]);
            } else {
                a.push(row, u_at(t - 1) + j, -1.0);
                b.push(0.0);
            }
            row += 1;
        }
    }
    // Move blocking: ΔU_t = 0 for t ≥ control horizon (equalities; their Δu bounds are dropped).
    let free = p.free_moves();
    for t in free..t_h {
        for j in 0..nu {
            a.push(row, du_at(t) + j, 1.0);
            b.push(0.0);
            row += 1;
        }
    }
    qp.n_eq = row;
    for t in 0..t_h {
        for (lo, hi, at) in [
            (&p.du_min, &p.du_max, du_at(t)),
            (&p.u_min, &p.u_max, u_at(t)),
        ] {
            if at == du_at(t) && t >= free {
                continue;
            }
            for j in 0..lo.len() {
                if hi[j].is_finite() {
                    a.push(row, at + j, 1.0);
                    b.push(hi[j]);
                    row += 1;
                }
                if lo[j].is_finite() {
                    a.push(row, at + j, -1.0);
                    b.push(-lo[j]);
                    row += 1;
                }
            }
        }
        for k in 0..ny {
            for (bound, sign) in [(p.y_max[k], 1.0), (-p.y_min[k], -1.0)] {
                if bound.is_finite() {
                    for i in 0..nx {
                        a.push(row, x_at(t) + i, sign * p.Cd[(k, i)]);
                    }
                    if let Some(c) = slack_at(t, k) {
                        a.push(row, c, -1.0);
                    }
                    b.push(bound);
                    row += 1;
                }
            }
        }
        for &k in &soft {
            a.push(row, slack_at(t, k).expect("a soft output"), -1.0);
            b.push(0.0);
            row += 1;
        }
    }
    debug_assert_eq!(row, b.len());
}

impl MpcSolver for ClarabelMpc {
    fn solve(&mut self, problem: &MpcProblem) -> &Solution {
        let (nu, nx) = (problem.nu(), problem.nx());
        let stage = 2 * nu + nx;
        assemble(problem, &mut self.qp);
        let start = Instant::now();
        let prepared = self.prepare();
        let sol = &mut self.solution;
        let resident = match self.resident.as_mut() {
            Some(r) if prepared => r,
            _ => {
                sol.du.iter_mut().for_each(|v| *v = 0.0);
                sol.status = SolveStatus::NumericalError;
                sol.objective = problem.objective(&sol.du);
                sol.info = Default::default();
                return sol;
            }
        };
        resident.solver.solve();
        let s = &resident.solver.solution;
        let polished = if matches!(s.status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
            polish(&self.qp, &s.x, &s.z, &s.s)
        } else {
            None
        };
        let elapsed = start.elapsed().as_secs_f64();
        let x = polished.as_deref().unwrap_or(&s.x);
        sol.status = match s.status {
            // AlmostSolved = met clarabel's reduced-accuracy tolerances.
            SolverStatus::Solved | SolverStatus::AlmostSolved => SolveStatus::Solved,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                SolveStatus::Infeasible
            }
            SolverStatus::MaxIterations | SolverStatus::MaxTime => SolveStatus::MaxIterations,
            _ => SolveStatus::NumericalError,
        };
        for t in 0..problem.horizon {
            for j in 0..nu {
                let v = x[t * stage + j];
                sol.du[t * nu + j] = if sol.status == SolveStatus::Infeasible || !v.is_finite() {
                    0.0
                } else {
                    v
                };
            }
        }
        let n_states = problem.horizon * stage;
        sol.info.output_violation = if sol.status == SolveStatus::Solved {
            x[n_states..].iter().fold(0.0, |m: f64, &v| m.max(v))
        } else {
            0.0
        };
        if sol.status == SolveStatus::Solved && sol.info.output_violation > RELAXED_TOLERANCE {
            sol.status = SolveStatus::Relaxed;
        }
        sol.objective = problem.objective(&sol.du);
        sol.info.iterations = s.iterations as usize;
        sol.info.inner_iterations = 0;
        sol.info.solve_time_s = elapsed;
        sol.info.primal_residual = s.r_prim;
        sol.info.dual_residual = s.r_dual;
        sol
    }

    fn reset_warm_start(&mut self) {}
}
