//! [`CondensedSolver`]: the condensed path behind [`MpcSolver`] — condense, solve the dense QP by
//! the dual active-set method warm-started from the previous working set, report.
//!
//! Status mapping: a KKT point is `Solved`; an exhausted budget is `MaxIterations`; inconsistent
//! constraints are `Infeasible`; a Hessian that is not numerically positive definite, or a
//! problem whose dimensions differ from the workspace's, is `NumericalError`. Whenever the status
//! is not `Solved`, the returned moves are the last iterate projected into the input bounds
//! (ΔU box, then the cumulative-input box stage by stage; blocked moves at zero), so they can be
//! applied — except after `NumericalError`, where that iterate means nothing (a QP whose
//! prediction of an open-loop runaway is beyond double precision, cost 1e20 and more; a
//! non-definite Hessian: no iterate at all). Then the plan of the last solve that succeeded,
//! shifted by one stage per sample since (`ΔU_t ← ΔU_{t+1}`, zero at the end), is projected
//! the same way: the controller keeps doing what it last decided (a CSTR igniting under a
//! controller that was cooling at the rate limit keeps cooling, where holding the coolant
//! temperature lets it run away). Without such a plan (the first solve, after a sample that
//! ended `Infeasible` or `MaxIterations`, whose projected iterate was applied instead, or after
//! [`MpcSolver::reset_warm_start`]) the projected iterate is returned. The generated C does the
//! same. Move blocking (`problem.control_horizon`) fixes each blocked move by equal bounds
//! `0 ≤ ΔU_t ≤ 0` in the condensed QP, and by the equality rows `K X̂_t + v_t = 0` in the
//! pre-stabilised basis below.
//!
//! Soft output bounds (`problem.soft`): the QP solved is the slack-extended
//! [`SoftCondensedQp`]; a KKT point with a slack above [`RELAXED_TOLERANCE`] is `Relaxed`, and
//! `info.output_violation` is the largest slack.
//!
//! Conditioning: whenever the matrices change, the cheap bound
//! `cond(Hc) ≤ trace(Hc) · trace(WΔu⁻¹)` (as `Hc ⪰ I ⊗ WΔu`) is evaluated; above
//! [`Settings::stabilise_above`] the QP is solved in the pre-stabilised basis
//! ([`StabilisedQp`], `ΔU = K X̂ + v` with the LQR gain K), which is the same QP with a
//! horizon-independent condition number. Each basis has its own active-set workspace (and warm
//! start). A stabilised solve that does not end `Solved` (a QP ill-posed in any basis) falls
//! back to the open-loop basis, whose answer and status are returned. Soft-bounded problems
//! extend either basis by the same slacks ([`SoftCondensedQp`] over the base QP).

use std::time::Instant;

use super::active_set::{ActiveSet, ActiveSetSettings, QpStatus};
use super::condense::CondensedQp;
use super::prestabilised::{StabilisedQp, cholesky_in_place};
use super::soft::SoftCondensedQp;
use crate::problem::soft::RELAXED_TOLERANCE;
use crate::{MpcError, MpcProblem, MpcSolver, Solution, SolveStatus};

/// Settings of the condensed solver (defaults in [`Default`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    /// The QP solver's settings (see [`ActiveSetSettings`] for their defaults).
    pub active_set: ActiveSetSettings,
    /// Do not warm start from the previous working set (default false: warm start on).
    pub cold_start: bool,
    /// Solve in the pre-stabilised basis when the bound `trace(Hc) · trace(WΔu⁻¹)` on
    /// cond(Hc) exceeds this; `f64::INFINITY` = never, 0 = always.
    /// Default [`STABILISE_ABOVE`].
    pub stabilise_above: f64,
}

/// Default [`Settings::stabilise_above`]: below where the open-loop active set loses accuracy
/// (moves off by 1e-7 to 1e-2 from bounds of 1e11–1e16 up, `tests/condensed_unstable.rs`) and
/// above the bound of ordinary problems (AFTI-16: 2.4e4 at T = 10, 9.9e6 at T = 20; 2.5e9 at
/// T = 30 and 1.3e14 at T = 50 are stabilised).
pub const STABILISE_ABOVE: f64 = 1e8;

impl Default for Settings {
    fn default() -> Self {
        Self {
            active_set: ActiveSetSettings::default(),
            cold_start: false,
            stabilise_above: STABILISE_ABOVE,
        }
    }
}

/// The pre-stabilised QP and its own active-set workspace.
#[derive(Clone, Debug)]
struct Stabiliser {
    qp: StabilisedQp,
    /// The slack extension of `qp` when the problem has soft output bounds.
    soft: Option<SoftCondensedQp>,
    solver: ActiveSet,
    /// Whether the last solve used this basis.
    in_use: bool,
    /// Scratch for the conditioning bound (nu×nu, nu).
    w_chol: Vec<f64>,
    w_col: Vec<f64>,
}

/// Condensing plus dense dual active set, with a workspace for one problem size.
#[derive(Clone, Debug)]
pub struct CondensedSolver {
    settings: Settings,
    qp: CondensedQp,
    qp_solver: ActiveSet,
    /// The slack-extended QP when the problem has soft output bounds.
    soft: Option<SoftCondensedQp>,
    /// The pre-stabilised basis.
    stabiliser: Stabiliser,
    solution: Solution,
    nu: usize,
    /// The conditioning bound of the last matrix build.
    condition_bound: f64,
    /// The moves of the last solve that succeeded (Solved or Relaxed), shifted by one stage at
    /// each `NumericalError` since; valid when `plan_valid` (see the module doc).
    plan: Vec<f64>,
    plan_valid: bool,
}

impl CondensedSolver {
    /// A solver for problems with the dimensions of `problem` (validated here).
    pub fn new(problem: &MpcProblem, settings: Settings) -> Result<Self, MpcError> {
        problem.validate()?;
        let qp = CondensedQp::new(problem);
        let soft = problem
            .soft
            .as_ref()
            .map(|w| SoftCondensedQp::new(&qp, problem, w));
        let (n, m) = soft.as_ref().map_or((qp.n, qp.m), |s| (s.n, s.m));
        let qp_solver = ActiveSet::new(n, m, settings.active_set);
        let stabiliser = {
            let sqp = StabilisedQp::new(problem);
            let nu = problem.nu();
            let soft = problem
                .soft
                .as_ref()
                .map(|w| SoftCondensedQp::over_stabilised(&sqp, problem, w));
            let (n, m) = soft.as_ref().map_or((sqp.n, sqp.m), |s| (s.n, s.m));
            Stabiliser {
                solver: ActiveSet::new(n, m, settings.active_set),
                soft,
                qp: sqp,
                in_use: false,
                w_chol: vec![0.0; nu * nu],
                w_col: vec![0.0; nu],
            }
        };
        Ok(Self {
            settings,
            qp_solver,
            soft,
            qp,
            stabiliser,
            solution: Solution::zeros(problem.horizon, problem.nu()),
            nu: problem.nu(),
            condition_bound: f64::NAN,
            plan: vec![0.0; problem.horizon * problem.nu()],
            plan_valid: false,
        })
    }

    /// Whether the last solve used the pre-stabilised basis.
    pub fn stabilised(&self) -> bool {
        self.stabiliser.in_use
    }

    /// The pre-stabilised QP of the last solve that used it.
    pub fn stabilised_qp(&self) -> &StabilisedQp {
        &self.stabiliser.qp
    }

    /// The bound `trace(Hc) · trace(WΔu⁻¹)` on cond(Hc) at the last matrix build.
    pub fn condition_bound(&self) -> f64 {
        self.condition_bound
    }

    /// The condensed QP of the last solve (for inspection and tests).
    pub fn qp(&self) -> &CondensedQp {
        &self.qp
    }

    /// The QP solver's state after the last solve (working set, residuals), of the basis the
    /// last solve used.
    pub fn active_set(&self) -> &ActiveSet {
        if self.stabiliser.in_use {
            &self.stabiliser.solver
        } else {
            &self.qp_solver
        }
    }

    /// The settings in use.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// The solve in the open-loop basis (the condensed QP, or its soft extension); returns the
    /// status and the largest slack.
    fn solve_open_loop(
        &mut self,
        problem: &MpcProblem,
        matrices_changed: bool,
        warm: bool,
    ) -> (QpStatus, f64) {
        let entering = std::mem::replace(&mut self.stabiliser.in_use, false);
        let refactor = matrices_changed || entering;
        let qp = &self.qp;
        let hard_data = qp.data();
        let data = match (&mut self.soft, &problem.soft) {
            (Some(soft), Some(weights)) => {
                soft.update(&hard_data, problem, weights, matrices_changed);
                soft.data()
            }
            // `fits` above: a soft workspace always gets a softened problem.
            _ => hard_data,
        };
        let status = self.qp_solver.solve(&data, refactor, warm);
        let x = self.qp_solver.x();
        let n_moves = self.solution.du.len();
        self.solution.du.copy_from_slice(&x[..n_moves]);
        let violation = self.soft.as_ref().map_or(0.0, |s| s.max_slack(x));
        (status, violation)
    }

    /// The solve in the pre-stabilised basis: rebuild its matrices when the model changed or
    /// when entering the basis (its factors are stale then), solve, map v back to the moves
    /// (blocked moves, equality rows solved to the QP tolerance, set to exactly zero); returns
    /// the status and the largest slack.
    fn solve_stabilised(
        &mut self,
        problem: &MpcProblem,
        matrices_changed: bool,
        warm: bool,
    ) -> (QpStatus, f64) {
        let st = &mut self.stabiliser;
        let rebuild = matrices_changed || !st.in_use;
        st.in_use = true;
        if !st.qp.update(problem, rebuild) {
            self.solution.du.fill(0.0);
            return (QpStatus::NumericalError, 0.0);
        }
        let sqp = &st.qp;
        let hard_data = sqp.data();
        let data = match (&mut st.soft, &problem.soft) {
            (Some(soft), Some(weights)) => {
                soft.update(&hard_data, problem, weights, rebuild);
                soft.data()
            }
            _ => hard_data,
        };
        let status = st.solver.solve(&data, rebuild, warm);
        let x = st.solver.x();
        st.qp.moves(&x[..st.qp.n], &mut self.solution.du);
        let free = problem.free_moves() * self.nu;
        self.solution.du[free..].fill(0.0);
        let violation = st.soft.as_ref().map_or(0.0, |s| s.max_slack(x));
        (status, violation)
    }

    /// The moves of the stored plan one stage on: `ΔU_t = plan_{t+1}`, the last stage zero.
    fn follow_shifted_plan(&mut self) {
        let nu = self.nu;
        let du = &mut self.solution.du;
        let len = du.len();
        du[..len - nu].copy_from_slice(&self.plan[nu..]);
        du[len - nu..].fill(0.0);
    }

    /// Clips the moves into the ΔU box and, stage by stage, into the cumulative-input box
    /// (where both can hold), so that a non-converged answer is still applicable.
    fn project_into_input_bounds(&mut self, p: &MpcProblem) {
        let nu = self.nu;
        let free = p.free_moves();
        for c in 0..nu {
            let mut u = p.u_prev[c];
            for t in 0..p.horizon {
                if t >= free {
                    self.solution.du[t * nu + c] = 0.0;
                    continue;
                }
                let lo = p.du_min[c].max(p.u_min[c] - u);
                let hi = p.du_max[c].min(p.u_max[c] - u);
                let du = &mut self.solution.du[t * nu + c];
                if lo <= hi {
                    *du = du.clamp(lo, hi);
                } else {
                    *du = du.clamp(p.du_min[c], p.du_max[c]);
                }
                u += *du;
            }
        }
    }
}

impl MpcSolver for CondensedSolver {
    fn solve(&mut self, problem: &MpcProblem) -> &Solution {
        let start = Instant::now();
        let soft_fits = match &self.soft {
            Some(s) => s.fits(problem),
            None => problem.soft.is_none(),
        };
        if !self.qp.fits(problem) || !soft_fits {
            self.solution.du.fill(0.0);
            self.solution.objective = f64::NAN;
            self.solution.status = SolveStatus::NumericalError;
            self.solution.info = Default::default();
            return &self.solution;
        }
        let matrices_changed = self.qp.update(problem);
        if matrices_changed {
            self.condition_bound = conditioning_bound(&self.qp, problem, &mut self.stabiliser);
        }
        let want_stabilised = self.condition_bound > self.settings.stabilise_above;
        let warm = !self.settings.cold_start;
        let stabilised = if want_stabilised {
            self.solve_stabilised(problem, matrices_changed, warm)
        } else {
            (QpStatus::NumericalError, 0.0)
        };
        // A stabilised solve that fails (a QP ill-posed in any basis, e.g. a predicted runaway
        // the bounds cannot stop) falls back to the open-loop basis, so that such samples get
        // exactly the answer they got before the stabilised basis existed.
        let (status, violation) = if stabilised.0 == QpStatus::Solved {
            stabilised
        } else {
            self.solve_open_loop(problem, matrices_changed, warm)
        };
        let status = match status {
            QpStatus::Solved if violation > RELAXED_TOLERANCE => SolveStatus::Relaxed,
            QpStatus::Solved => SolveStatus::Solved,
            QpStatus::MaxIterations => SolveStatus::MaxIterations,
            QpStatus::Infeasible => SolveStatus::Infeasible,
            QpStatus::NumericalError => SolveStatus::NumericalError,
        };
        let success = matches!(status, SolveStatus::Solved | SolveStatus::Relaxed);
        let follow = status == SolveStatus::NumericalError && self.plan_valid;
        if !success {
            if follow {
                self.follow_shifted_plan();
            }
            self.project_into_input_bounds(problem);
        }
        // The moves returned are the plan when they are a solution or the plan followed.
        self.plan_valid = success || follow;
        if self.plan_valid {
            self.plan.copy_from_slice(&self.solution.du);
        }
        self.solution.objective = self.qp.cost(problem, &self.solution.du);
        self.solution.status = status;
        let used = if self.stabiliser.in_use {
            &self.stabiliser.solver
        } else {
            &self.qp_solver
        };
        let info = &mut self.solution.info;
        info.iterations = used.iterations();
        info.inner_iterations = 0;
        info.primal_residual = used.primal_residual();
        info.dual_residual = used.dual_residual();
        info.output_violation = violation;
        info.solve_time_s = start.elapsed().as_secs_f64();
        &self.solution
    }

    fn reset_warm_start(&mut self) {
        self.qp_solver.reset();
        self.stabiliser.solver.reset();
        self.plan_valid = false;
    }
}

/// `trace(Hc) · trace(WΔu⁻¹)`, an upper bound on cond(Hc): `Hc ⪰ I_T ⊗ WΔu` gives
/// `λ_min(Hc) ≥ λ_min(WΔu) ≥ 1 / trace(WΔu⁻¹)`, and `λ_max(Hc) ≤ trace(Hc)`. Infinite when WΔu
/// is not numerically positive definite.
fn conditioning_bound(qp: &CondensedQp, p: &MpcProblem, st: &mut Stabiliser) -> f64 {
    let n = qp.n;
    let trace_h: f64 = (0..n).map(|k| qp.h[k * n + k]).sum();
    let nu = p.nu();
    for a in 0..nu {
        for b in 0..nu {
            st.w_chol[a * nu + b] = p.Wdu[(a, b)];
        }
    }
    if !cholesky_in_place(&mut st.w_chol, nu) {
        return f64::INFINITY;
    }
    // trace(W⁻¹) = Σ_c ‖L⁻¹ e_c‖² (forward substitution per column).
    let mut trace_inv = 0.0;
    for c in 0..nu {
        for i in 0..nu {
            let mut s = if i == c { 1.0 } else { 0.0 };
            for k in 0..i {
                s -= st.w_chol[i * nu + k] * st.w_col[k];
            }
            st.w_col[i] = s / st.w_chol[i * nu + i];
        }
        trace_inv += st.w_col.iter().map(|v| v * v).sum::<f64>();
    }
    trace_h * trace_inv
}
