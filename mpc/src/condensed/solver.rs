//! [`CondensedSolver`]: the condensed path behind [`MpcSolver`] — condense, solve the dense QP by
//! the dual active-set method warm-started from the previous working set, report.
//!
//! Status mapping: a KKT point is `Solved`; an exhausted budget is `MaxIterations`; inconsistent
//! constraints are `Infeasible`; a Hessian that is not numerically positive definite, or a
//! problem whose dimensions differ from the workspace's, is `NumericalError`. Whenever the status
//! is not `Solved`, the returned moves are the last iterate projected into the input bounds
//! (ΔU box, then the cumulative-input box stage by stage), so they can be applied.
//!
//! Soft output bounds (`problem.soft`): the QP solved is the slack-extended
//! [`SoftCondensedQp`]; a KKT point with a slack above [`RELAXED_TOLERANCE`] is `Relaxed`, and
//! `info.output_violation` is the largest slack.

use std::time::Instant;

use super::active_set::{ActiveSet, ActiveSetSettings, QpData, QpStatus};
use super::condense::CondensedQp;
use super::soft::SoftCondensedQp;
use crate::problem::soft::RELAXED_TOLERANCE;
use crate::{MpcError, MpcProblem, MpcSolver, Solution, SolveStatus};

/// Settings of the condensed solver (defaults in [`Default`]).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Settings {
    /// The QP solver's settings (see [`ActiveSetSettings`] for their defaults).
    pub active_set: ActiveSetSettings,
    /// Do not warm start from the previous working set (default false: warm start on).
    pub cold_start: bool,
}

/// Condensing plus dense dual active set, with a workspace for one problem size.
#[derive(Clone, Debug)]
pub struct CondensedSolver {
    settings: Settings,
    qp: CondensedQp,
    qp_solver: ActiveSet,
    /// The slack-extended QP when the problem has soft output bounds.
    soft: Option<SoftCondensedQp>,
    solution: Solution,
    nu: usize,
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
        Ok(Self {
            settings,
            qp_solver,
            soft,
            qp,
            solution: Solution::zeros(problem.horizon, problem.nu()),
            nu: problem.nu(),
        })
    }

    /// The condensed QP of the last solve (for inspection and tests).
    pub fn qp(&self) -> &CondensedQp {
        &self.qp
    }

    /// The QP solver's state after the last solve (working set, residuals).
    pub fn active_set(&self) -> &ActiveSet {
        &self.qp_solver
    }

    /// The settings in use.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// Clips the moves into the ΔU box and, stage by stage, into the cumulative-input box
    /// (where both can hold), so that a non-converged answer is still applicable.
    fn project_into_input_bounds(&mut self, p: &MpcProblem) {
        let nu = self.nu;
        for c in 0..nu {
            let mut u = p.u_prev[c];
            for t in 0..p.horizon {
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
        let qp = &self.qp;
        let hard_data = QpData {
            h: &qp.h,
            g: &qp.g,
            lb: &qp.lb,
            ub: &qp.ub,
            a: &qp.a,
            lba: &qp.lba,
            uba: &qp.uba,
            row_len: &qp.row_len,
        };
        let data = match (&mut self.soft, &problem.soft) {
            (Some(soft), Some(weights)) => {
                soft.update(qp, problem, weights, matrices_changed);
                soft.data()
            }
            // `fits` above: a soft workspace always gets a softened problem.
            _ => hard_data,
        };
        let status = self
            .qp_solver
            .solve(&data, matrices_changed, !self.settings.cold_start);
        let x = self.qp_solver.x();
        let n_moves = self.solution.du.len();
        self.solution.du.copy_from_slice(&x[..n_moves]);
        let violation = self.soft.as_ref().map_or(0.0, |s| s.max_slack(x));
        let status = match status {
            QpStatus::Solved if violation > RELAXED_TOLERANCE => SolveStatus::Relaxed,
            QpStatus::Solved => SolveStatus::Solved,
            QpStatus::MaxIterations => SolveStatus::MaxIterations,
            QpStatus::Infeasible => SolveStatus::Infeasible,
            QpStatus::NumericalError => SolveStatus::NumericalError,
        };
        if !matches!(status, SolveStatus::Solved | SolveStatus::Relaxed) {
            self.project_into_input_bounds(problem);
        }
        self.solution.objective = self.qp.cost(problem, &self.solution.du);
        self.solution.status = status;
        let info = &mut self.solution.info;
        info.iterations = self.qp_solver.iterations();
        info.inner_iterations = 0;
        info.primal_residual = self.qp_solver.primal_residual();
        info.dual_residual = self.qp_solver.dual_residual();
        info.output_violation = violation;
        info.solve_time_s = start.elapsed().as_secs_f64();
        &self.solution
    }

    fn reset_warm_start(&mut self) {
        self.qp_solver.reset();
    }
}
