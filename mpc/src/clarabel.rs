//! The reference QP path: the sparse MPC QP handed to clarabel (an interior-point method) at
//! tight tolerances. It is the robust yardstick the fast solvers are tested against, not a fast
//! solver: every `solve` assembles the QP afresh (clarabel has no warm start, and under SL-MPC
//! the matrices change every sample anyway).
//!
//! Variables, stage t = 0..T−1: `(ΔU_t, δX_{t+1}, δU_t)`. Equalities: the dynamics
//! `δX_{t+1} = Ad δX_t + Bd δU_t + e` and `δU_t = δU_{t−1} + ΔU_t`. Inequalities: one row per
//! finite bound on ΔU_t, δU_t and `Cd δX_{t+1}` (infinite bounds produce no row).
//! Cost: `½‖Cd δX_{t+1} − δr‖²_{Wy} + ½‖ΔU_t‖²_{WΔu}` (P upper triangle only, as clarabel wants).
//! Soft output bounds: one slack `s ≥ 0` per softened output per stage after all stage
//! variables, in both of that output's rows (`Cd δX − s ≤ y_max`, `−Cd δX − s ≤ −y_min`), with
//! cost `l1·s + ½·quadratic·s²`; a solution with a slack above `RELAXED_TOLERANCE` is `Relaxed`.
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
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, ZeroConeT,
};
use std::time::Instant;

/// Settings of the reference path.
#[derive(Clone, Copy, Debug)]
pub struct ClarabelSettings {
    /// Absolute and relative duality-gap tolerance and feasibility tolerance (default 1e-10).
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
    settings: ClarabelSettings,
    solution: Solution,
}

impl ClarabelMpc {
    /// An adapter for problems of `problem`'s dimensions.
    pub fn new(problem: &MpcProblem, settings: ClarabelSettings) -> Self {
        Self {
            settings,
            solution: Solution::zeros(problem.horizon, problem.nu()),
        }
    }
}

/// Column-wise triplets with a row counter.
struct Triplets {
    rows: Vec<usize>,
    cols: Vec<usize>,
    vals: Vec<f64>,
    b: Vec<f64>,
}

impl Triplets {
    fn push(&mut self, r: usize, c: usize, v: f64) {
        if v != 0.0 {
            self.rows.push(r);
            self.cols.push(c);
            self.vals.push(v);
        }
    }
}

/// The sparse QP (P upper, q, A, b, number of equality rows).
struct SparseQp {
    p: CscMatrix<f64>,
    q: Vec<f64>,
    a: CscMatrix<f64>,
    b: Vec<f64>,
    n_eq: usize,
    /// The triplets of P (upper) and A, kept for the polish.
    p_trip: (Vec<usize>, Vec<usize>, Vec<f64>),
    a_trip: (Vec<usize>, Vec<usize>, Vec<f64>),
}

/// The polish of the module doc: `Some(x)` when the active-set KKT solve gives a feasible
/// point with correctly signed multipliers.
fn polish(qp: &SparseQp, x: &[f64], z: &[f64], s: &[f64]) -> Option<Vec<f64>> {
    use faer::Col;
    use faer::prelude::Solve;
    use faer::sparse::{SparseColMat, Triplet};
    let n = qp.q.len();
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
    let (pi, pj, pv) = &qp.p_trip;
    for ((&i, &j), &v) in pi.iter().zip(pj).zip(pv) {
        trip.push(Triplet::new(i, j, v));
        if i != j {
            trip.push(Triplet::new(j, i, v));
        }
    }
    let (ai, aj, av) = &qp.a_trip;
    for ((&i, &j), &v) in ai.iter().zip(aj).zip(av) {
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
    for ((&i, &j), &v) in ai.iter().zip(aj).zip(av) {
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
        for ((&i, &j), &p) in pi.iter().zip(pj).zip(pv) {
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

#[allow(clippy::too_many_lines)] // one linear pass of data assembly, block by block
fn assemble(p: &MpcProblem) -> SparseQp {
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
    let (mut pi, mut pj, mut pv) = (Vec::new(), Vec::new(), Vec::new());
    let mut q = vec![0.0; n];
    for t in 0..t_h {
        for j in 0..nu {
            for i in 0..=j {
                if p.Wdu[(i, j)] != 0.0 {
                    pi.push(du_at(t) + i);
                    pj.push(du_at(t) + j);
                    pv.push(p.Wdu[(i, j)]);
                }
            }
        }
        for j in 0..nx {
            for i in 0..=j {
                if ctwc[j * nx + i] != 0.0 {
                    pi.push(x_at(t) + i);
                    pj.push(x_at(t) + j);
                    pv.push(ctwc[j * nx + i]);
                }
            }
            q[x_at(t) + j] = -ctw_r[j];
        }
        if let Some(w) = &p.soft {
            for &k in &soft {
                let c = slack_at(t, k).expect("a soft output");
                pi.push(c);
                pj.push(c);
                pv.push(w.quadratic[k]);
                q[c] = w.l1[k];
            }
        }
    }

    let mut a = Triplets {
        rows: Vec::new(),
        cols: Vec::new(),
        vals: Vec::new(),
        b: Vec::new(),
    };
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
            a.b.push(rhs);
            row += 1;
        }
        for j in 0..nu {
            a.push(row, u_at(t) + j, 1.0);
            a.push(row, du_at(t) + j, -1.0);
            if t == 0 {
                a.b.push(p.u_prev[j]);
            } else {
                a.push(row, u_at(t - 1) + j, -1.0);
                a.b.push(0.0);
            }
            row += 1;
        }
    }
    // Move blocking: ΔU_t = 0 for t ≥ control horizon (equalities; their Δu bounds are dropped).
    let free = p.free_moves();
    for t in free..t_h {
        for j in 0..nu {
            a.push(row, du_at(t) + j, 1.0);
            a.b.push(0.0);
            row += 1;
        }
    }
    let n_eq = row;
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
                    a.b.push(hi[j]);
                    row += 1;
                }
                if lo[j].is_finite() {
                    a.push(row, at + j, -1.0);
                    a.b.push(-lo[j]);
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
                    a.b.push(bound);
                    row += 1;
                }
            }
        }
        for &k in &soft {
            a.push(row, slack_at(t, k).expect("a soft output"), -1.0);
            a.b.push(0.0);
            row += 1;
        }
    }
    SparseQp {
        p: CscMatrix::new_from_triplets(n, n, pi.clone(), pj.clone(), pv.clone()),
        q,
        a: CscMatrix::new_from_triplets(row, n, a.rows.clone(), a.cols.clone(), a.vals.clone()),
        b: a.b,
        n_eq,
        p_trip: (pi, pj, pv),
        a_trip: (a.rows, a.cols, a.vals),
    }
}

impl MpcSolver for ClarabelMpc {
    fn solve(&mut self, problem: &MpcProblem) -> &Solution {
        let (nu, nx) = (problem.nu(), problem.nx());
        let stage = 2 * nu + nx;
        let qp = assemble(problem);
        let n_ineq = qp.b.len() - qp.n_eq;
        let cones = [ZeroConeT(qp.n_eq), NonnegativeConeT(n_ineq)];
        let tol = self.settings.tolerance;
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .max_iter(self.settings.max_iter)
            .tol_gap_abs(tol)
            .tol_gap_rel(tol)
            .tol_feas(tol)
            .build()
            .expect("the settings above are valid");
        let sol = &mut self.solution;
        let start = Instant::now();
        let mut solver = match DefaultSolver::new(&qp.p, &qp.q, &qp.a, &qp.b, &cones, settings) {
            Ok(s) => s,
            Err(_) => {
                sol.du.iter_mut().for_each(|v| *v = 0.0);
                sol.status = SolveStatus::NumericalError;
                sol.objective = problem.objective(&sol.du);
                sol.info = Default::default();
                return sol;
            }
        };
        solver.solve();
        let s = &solver.solution;
        let polished = if matches!(s.status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
            polish(&qp, &s.x, &s.z, &s.s)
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
