//! What every solver returns: a status (non-convergence is a status, not an error), the
//! solution and statistics.

use serde::Serialize;

/// How a solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SolveStatus {
    /// Converged to the requested tolerances.
    Solved,
    /// Iteration budget exhausted; the best iterate is returned (inside the input bounds).
    MaxIterations,
    /// The constraints admit no solution (hard output bounds).
    Infeasible,
    /// Numerical breakdown (e.g. a singular factorisation); the best iterate is returned.
    NumericalError,
    /// Hard output bounds were infeasible; the soft (L1-penalised) solution is returned.
    Relaxed,
}

/// Statistics of one solve.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct SolveInfo {
    /// Outer iterations (CDAL: AL iterations; active set: working-set changes; IPM: iterations).
    pub iterations: usize,
    /// Inner iterations where the solver has them (CDAL: coordinate sweeps), else 0.
    pub inner_iterations: usize,
    /// Wall time of the solve alone, in seconds.
    pub solve_time_s: f64,
    /// Final primal residual (constraint violation), where the solver reports one.
    pub primal_residual: f64,
    /// Final dual residual, where the solver reports one.
    pub dual_residual: f64,
    /// Soft output bounds only: the largest slack of the solution, i.e. the largest violation
    /// of a hard output bound by the predicted outputs (0 when the bounds are hard).
    pub output_violation: f64,
}

/// A solver's answer for one problem: the move sequence, its cost, the status and statistics.
#[derive(Clone, Debug, PartialEq)]
pub struct Solution {
    /// The moves ΔU_0 … ΔU_{T−1}, stage-major (`du[t * nu + j]`), T·nu entries.
    pub du: Vec<f64>,
    /// The cost J of `mpc.md` §1 at `du` (constant terms included, so solvers compare directly),
    /// as computed by [`crate::MpcProblem::objective`].
    pub objective: f64,
    /// How the solve ended.
    pub status: SolveStatus,
    /// Statistics.
    pub info: SolveInfo,
}

impl Solution {
    /// An all-zero solution of the right size, for workspaces to fill in place.
    pub fn zeros(horizon: usize, nu: usize) -> Self {
        Self {
            du: vec![0.0; horizon * nu],
            objective: 0.0,
            status: SolveStatus::Solved,
            info: SolveInfo::default(),
        }
    }

    /// The first move ΔU_0 (the one applied, receding horizon).
    pub fn first_move(&self, nu: usize) -> &[f64] {
        &self.du[..nu]
    }
}

/// The interface every QP path implements: a workspace built once for the problem's dimensions
/// (`new`), then `solve` for each sample's data — allocation-free, warm-started from the previous
/// solve where the method allows.
pub trait MpcSolver {
    /// Solves `problem` (which must have the dimensions the solver was built for and have passed
    /// [`crate::MpcProblem::validate`]); the returned solution lives in the solver's workspace.
    fn solve(&mut self, problem: &crate::MpcProblem) -> &Solution;
    /// Forgets the warm start, so that the next solve is cold.
    fn reset_warm_start(&mut self);
}
