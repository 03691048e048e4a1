//! Re-solving the algebraic variables after an input change, cheaply.
//!
//! At an MPC sample only the inputs jump; the differential states are continuous and the
//! algebraic variables move a little. The full bounded Newton of [`crate::init`] evaluates a
//! Jacobian and factors it for every iteration — about half of the integration cost of the
//! flash SL-MPC run. Here a chord (simplified Newton) iteration uses the algebraic block
//! `∂g/∂z` of the Jacobian the integrator last evaluated, factored once per such evaluation and
//! reused for every later input change until the integrator evaluates a new one.
//!
//! Convergence: a chord step below `10⁻³ (rtol·|y_j| + atol)` in every unknown, with the
//! integrator's tolerances — the integrator's own Newton iterations stop three orders of
//! magnitude earlier, so the re-initialised point is as good as the integration can use.
//!
//! When the chord iteration does not converge quickly (the carried matrix too far from the
//! current one), produces a non-finite value or leaves a variable's bounds, the caller falls
//! back to the full bounded Newton, so robustness is that of [`crate::init`].

use crate::dae::{SemiExplicitDae, Structure};
use crate::linsolve::BlockMatrix;

/// Most chord iterations before falling back.
const MAX_ITERATIONS: usize = 12;
/// Required decrease of the step's weighted max-norm per iteration.
const MIN_CONTRACTION: f64 = 0.5;

/// The chord iteration's matrix and workspaces (allocated once).
pub(super) struct AlgebraicChord {
    nx: usize,
    /// Pattern positions of the entries in the algebraic block (rows and columns ≥ nx).
    block_entries: Vec<usize>,
    matrix: BlockMatrix,
    /// Jacobian evaluation count the factorisation belongs to.
    factored_for: Option<usize>,
    jacobian: Vec<f64>,
    residual: Vec<f64>,
    trial: Vec<f64>,
}

/// What one successful chord solve cost.
pub(super) struct ChordReport {
    pub iterations: usize,
    pub residual_evaluations: usize,
}

impl AlgebraicChord {
    pub fn new(structure: &Structure) -> Self {
        let nx = structure.nx;
        let nz = structure.n - nx;
        let mut block_entries = Vec::new();
        let mut local = Vec::new();
        for (k, &(i, j)) in structure.pattern.iter().enumerate() {
            if i >= nx && j >= nx {
                block_entries.push(k);
                local.push((i - nx, j - nx));
            }
        }
        Self {
            nx,
            block_entries,
            matrix: BlockMatrix::new(nz, &local),
            factored_for: None,
            jacobian: vec![0.0; structure.pattern.len()],
            residual: vec![0.0; structure.n],
            trial: vec![0.0; structure.n],
        }
    }

    /// Solve `g(t, x, z, u) = 0` for `z` with `x` held, starting from `y`, until a chord step
    /// is below `rtol·|y_j| + atol` in every unknown. `carried` copies the integrator's last
    /// Jacobian values into its argument and returns their evaluation count (`None`: no
    /// Jacobian yet). On success `y` holds the solution; on `None` it is unchanged.
    #[allow(clippy::too_many_arguments)]
    pub fn solve(
        &mut self,
        dae: &dyn SemiExplicitDae,
        structure: &Structure,
        t: f64,
        y: &mut [f64],
        u: &[f64],
        (rtol, atol): (f64, f64),
        carried: impl FnOnce(&mut [f64]) -> Option<usize>,
    ) -> Option<ChordReport> {
        let nx = self.nx;
        let mut report = ChordReport {
            iterations: 0,
            residual_evaluations: 0,
        };
        if y.len() == nx {
            return Some(report);
        }
        if !self.refactor(carried) {
            return None;
        }
        self.trial.copy_from_slice(y);
        let mut last = f64::INFINITY;
        loop {
            if report.iterations == MAX_ITERATIONS {
                return None;
            }
            dae.residual(t, &self.trial, u, &mut self.residual);
            report.residual_evaluations += 1;
            let step = &mut self.residual[nx..];
            if !self.matrix.solve_factored(step) {
                return None;
            }
            let mut norm = 0.0f64;
            for (v, d) in self.trial[nx..].iter_mut().zip(step.iter()) {
                *v -= d;
                norm = norm.max(d.abs() / (rtol * v.abs() + atol));
            }
            report.iterations += 1;
            if !norm.is_finite() || norm > MIN_CONTRACTION * last {
                return None;
            }
            if norm <= 1.0 {
                break;
            }
            last = norm;
        }
        let within = (nx..y.len())
            .all(|i| self.trial[i] >= structure.lower[i] && self.trial[i] <= structure.upper[i]);
        if !within || self.trial.iter().any(|v| !v.is_finite()) {
            return None;
        }
        y.copy_from_slice(&self.trial);
        Some(report)
    }

    /// Factor the algebraic block of the carried Jacobian unless already done for it.
    fn refactor(&mut self, carried: impl FnOnce(&mut [f64]) -> Option<usize>) -> bool {
        let Some(count) = carried(&mut self.jacobian) else {
            return false;
        };
        if self.factored_for == Some(count) {
            return true;
        }
        let (entries, jacobian) = (&self.block_entries, &self.jacobian);
        self.matrix.fill(|k| jacobian[entries[k]]);
        let ok = self.matrix.factor();
        self.factored_for = ok.then_some(count);
        ok
    }
}
