//! Consistent initialisation: given the differential states (or asking `x' = 0` for some or all
//! of them — STEADY_STATE), solve the algebraic equations (and the steady-state rows) for their
//! unknowns by a damped Newton method that respects variable bounds.
//!
//! The unknowns are the algebraic variables `z` plus every differential state marked
//! [`StateInit::SteadyState`]; the equations are `g` plus the rows `f_i` of those states. When
//! the caller supplies the compiler's BLT order (a list of blocks of equations and unknowns),
//! the blocks are solved one after the other, each for its own unknowns with the earlier ones
//! fixed; otherwise the whole system is one block.
//!
//! Newton step: `J_B Δ = −r_B`, then a backtracking line search on `½‖r_B‖²` (Armijo) along the
//! step, each component limited to 99 % of its distance to a bound (fraction to the boundary);
//! a trial point with a non-finite residual or Jacobian is backtracked from. A failure names
//! the block, its unknowns, its worst equations and the residual norm reached ([`InitError`]).
//!
//! # Convergence (scale-aware)
//!
//! An absolute residual tolerance is wrong for badly scaled rows: `v = Z R T / P` with `v` of
//! order 1e-4 m³/mol has residuals of order 1e-14 when `v` is off by 1e-10 relative, while an
//! energy balance in J has residuals of 1e-6 at full accuracy. So a block is converged when
//! both hold, with `w_j = rtol·|y_j| + atol` ([`InitOptions`]):
//!
//! * **residual**: every row is within what steps of `w` would change it,
//!   `|r_i| ≤ Σ_j |∂r_i/∂y_j|·w_j` — the sum runs over the whole Jacobian row (the block's
//!   unknowns and the variables of earlier blocks), so the row's scale is the size of its terms;
//! * **step**: the Newton step is below the tolerance, `max_j |Δ_j| / w_j ≤ 1`. It is either the
//!   step computed at the point (then taken: the error after it is second order) or, to save
//!   the last factorisation, estimated from the contraction of the last two full steps:
//!   `ρ/(1−ρ)·‖Δ_k‖_w ≤ 1` with `ρ = ‖Δ_k‖_w / ‖Δ_{k−1}‖_w < 1`.
//!
//! # The rounding floor
//!
//! A row cannot be evaluated more accurately than the rounding of its terms: an enthalpy
//! balance `h − (h_ig + h_dep)` with values ~1e4 J/mol has residuals of one unit in the last
//! place, 1.8e-12, at the exact solution. That noise propagates through the Newton step into
//! unknowns whose value is far below the size of the terms that fix them — a drum's `dN/dt`
//! of 1e-5 mol/s, determined to ~5e-13 by flows and enthalpies — so with a tight tolerance
//! (`w` = 1e-15 there) the step test can never be met. So a point is also converged when its
//! residual test holds and **every row is at its rounding floor**,
//! `|r_i| ≤ ROW_ROUNDING·Σ_j |∂r_i/∂y_j|·|y_j|` (each row measured by the size of its own terms,
//! not by a fixed absolute number): no Newton step can improve it, the step is rounding noise.
//! For the same reason the residual test uses `max(rtol, ROW_ROUNDING)` as the relative
//! tolerance: a tolerance below the floor asks for what floating point cannot give.
//!
//! At the round-off floor the step of an ill-conditioned block may also stay above `w` while no
//! trial point reduces the residual any more; a point whose residual test holds is then
//! accepted (the step test cannot be met in floating point). A point failing the residual test
//! is never accepted; the error then lists the rows furthest above what the tolerance allows.
//!
//! # Workspace
//!
//! Everything a solve needs — residual and Jacobian values, the step, the block matrices (dense
//! LU for small blocks, faer's sparse LU with its symbolic analysis and numeric storage for
//! large ones, [`crate::linsolve`]) — is allocated when the [`Initialiser`] is built; the
//! Newton iterations do not allocate.

use crate::dae::{SemiExplicitDae, Structure};
use crate::error::{InitError, InitFailure};
use crate::linsolve::BlockMatrix;

/// How one differential state is initialised.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StateInit {
    /// The state keeps its given value; its derivative follows from `f`.
    Fixed,
    /// The state is an unknown and its derivative is zero (`f_i = 0`).
    SteadyState,
}

/// Initial conditions for every differential state.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InitSpec {
    pub states: Vec<StateInit>,
}

impl InitSpec {
    /// All states fixed at their given values.
    pub fn fixed(nx: usize) -> Self {
        Self {
            states: vec![StateInit::Fixed; nx],
        }
    }
    /// STEADY_STATE: `x' = 0` for every state.
    pub fn steady_state(nx: usize) -> Self {
        Self {
            states: vec![StateInit::SteadyState; nx],
        }
    }
}

/// One block of the compiler's BLT decomposition: residual rows and the variables they are
/// solved for (indices into `y`), the same number of each.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BltBlock {
    pub equations: Vec<usize>,
    pub unknowns: Vec<usize>,
}

/// Newton settings. Each unknown `y_j` has the tolerance `w_j = rtol·|y_j| + atol`; a block is
/// converged when its Newton step is below `w` and every residual row is within what steps of
/// `w` would change it (module docs, "Convergence").
#[derive(Debug, Clone, PartialEq)]
pub struct InitOptions {
    /// Relative tolerance of the unknowns (default 1e-10).
    pub rtol: f64,
    /// Absolute tolerance of the unknowns (default 1e-15): it only matters for unknowns whose
    /// value is (near) zero, so it is far below the smallest physical magnitudes (a mole
    /// fraction of 1e-5 known to 1e-10 relative is 1e-15 absolute).
    pub atol: f64,
    pub max_iterations: usize,
}

impl Default for InitOptions {
    fn default() -> Self {
        Self {
            rtol: 1e-10,
            atol: 1e-15,
            max_iterations: 50,
        }
    }
}

/// What a successful initialisation did.
#[derive(Debug, Clone, PartialEq)]
pub struct InitReport {
    pub blocks: usize,
    /// Newton iterations summed over the blocks.
    pub iterations: usize,
    /// Residual evaluations (including line-search trials).
    pub residual_evaluations: usize,
    /// Max-norm of the residual of all initial equations at the solution.
    pub residual_norm: f64,
}

struct Block {
    equations: Vec<usize>,
    unknowns: Vec<usize>,
    /// Pattern indices `k` that fall in this block, with their local (row, column).
    entries: Vec<usize>,
    /// Every pattern index `k` of the block's rows (all columns, also those of earlier
    /// blocks), grouped by local row: `row_terms[row_start[l]..row_start[l + 1]]` (the row
    /// scales of the residual test).
    row_start: Vec<usize>,
    row_terms: Vec<usize>,
    matrix: BlockMatrix,
}

/// Relative rounding of a residual row's evaluation, as a multiple of the size of its terms
/// `Σ_j |∂r_i/∂y_j|·|y_j|` (module docs, "The rounding floor"). A row of a few operations
/// rounds to about one unit in the last place of its largest term (the flash drum's rows sit at
/// 0.6-1.0 ε at a converged point); 16 ε leaves room for rows whose intermediate terms exceed
/// the linearised ones.
pub(crate) const ROW_ROUNDING: f64 = 16.0 * f64::EPSILON;

/// The residual test of one row (module docs): the row's residual against what steps of the
/// tolerance would change it and against its rounding floor.
#[derive(Clone, Copy)]
struct RowTest {
    /// `|r_i| ≤ Σ_j |∂r_i/∂y_j|·(max(rtol, ROW_ROUNDING)·|y_j| + atol)` for every row.
    within: bool,
    /// `|r_i| ≤ ROW_ROUNDING·Σ_j |∂r_i/∂y_j|·|y_j|` for every row.
    at_floor: bool,
}

/// Fraction-to-the-boundary rule of the Newton step: a component of the unknowns never moves
/// more than this fraction of its distance to a bound, so the iterates stay strictly inside the
/// bounds (where, e.g., `SQRT` of a variable bounded below by 0 has a finite derivative).
const FRACTION_TO_BOUNDARY: f64 = 0.99;

/// Reusable initialisation workspace for one DAE, spec and block order (used again after every
/// input change, so it allocates only when built).
pub(crate) struct Initialiser {
    structure: Structure,
    blocks: Vec<Block>,
    residual: Vec<f64>,
    jac_values: Vec<f64>,
    step: Vec<f64>,
    saved: Vec<f64>,
    /// Whether the last line search met a trial point with a finite residual.
    finite_trial: bool,
    options: InitOptions,
}

impl Initialiser {
    pub fn new(
        dae: &dyn SemiExplicitDae,
        structure: &Structure,
        spec: &InitSpec,
        blocks: Option<&[BltBlock]>,
        options: &InitOptions,
    ) -> Result<Self, InitError> {
        let (nx, n) = (structure.nx, structure.n);
        let invalid = |m: String| InitError {
            failure: InitFailure::InvalidBlocks(m),
            block: 0,
            n_blocks: blocks.map_or(1, <[BltBlock]>::len) as u32,
            variables: vec![],
            worst_equations: vec![],
            residual_norm: f64::NAN,
            iterations: 0,
            time: f64::NAN,
            bounds: Box::default(),
        };
        if spec.states.len() != nx {
            return Err(invalid(format!(
                "the initial specification covers {} states, the model has {nx}",
                spec.states.len()
            )));
        }
        // Unknowns of the initial system and their equations (same index sets here: for a
        // steady state, row i = f_i pairs with column i = x_i; for algebraics, rows g).
        let mut is_unknown = vec![false; n];
        for (i, s) in spec.states.iter().enumerate() {
            is_unknown[i] = *s == StateInit::SteadyState;
        }
        is_unknown[nx..].iter_mut().for_each(|u| *u = true);
        let all: Vec<usize> = (0..n).filter(|&i| is_unknown[i]).collect();
        let given = match blocks {
            None => vec![(all.clone(), all)],
            Some(bs) => validate_blocks(dae, bs, &is_unknown, &all).map_err(invalid)?,
        };
        let mut local_row = vec![usize::MAX; n];
        let mut local_col = vec![usize::MAX; n];
        let mut built = Vec::with_capacity(given.len());
        for (equations, unknowns) in given {
            for (l, &r) in equations.iter().enumerate() {
                local_row[r] = l;
            }
            for (l, &c) in unknowns.iter().enumerate() {
                local_col[c] = l;
            }
            let mut entries = Vec::new();
            let mut local = Vec::new();
            for (k, &(i, j)) in structure.pattern.iter().enumerate() {
                if local_row[i] != usize::MAX && local_col[j] != usize::MAX {
                    entries.push(k);
                    local.push((local_row[i], local_col[j]));
                }
            }
            let matrix = BlockMatrix::new(unknowns.len(), &local);
            let mut row_count = vec![0usize; equations.len() + 1];
            for &(i, _) in &structure.pattern {
                if local_row[i] != usize::MAX {
                    row_count[local_row[i] + 1] += 1;
                }
            }
            for l in 0..equations.len() {
                row_count[l + 1] += row_count[l];
            }
            let row_start = row_count.clone();
            let mut row_terms = vec![0usize; row_start[equations.len()]];
            for (k, &(i, _)) in structure.pattern.iter().enumerate() {
                if local_row[i] != usize::MAX {
                    row_terms[row_count[local_row[i]]] = k;
                    row_count[local_row[i]] += 1;
                }
            }
            for &r in &equations {
                local_row[r] = usize::MAX;
            }
            for &c in &unknowns {
                local_col[c] = usize::MAX;
            }
            built.push(Block {
                equations,
                unknowns,
                entries,
                row_start,
                row_terms,
                matrix,
            });
        }
        let max_block = built.iter().map(|b| b.unknowns.len()).max().unwrap_or(0);
        Ok(Self {
            structure: structure.clone(),
            blocks: built,
            residual: vec![0.0; n],
            jac_values: vec![0.0; structure.pattern.len()],
            step: vec![0.0; max_block],
            saved: vec![0.0; max_block],
            finite_trial: false,
            options: options.clone(),
        })
    }

    /// Solve the initial system in place. `y` holds the given states and the guesses.
    pub fn solve(
        &mut self,
        dae: &dyn SemiExplicitDae,
        t: f64,
        y: &mut [f64],
        u: &[f64],
    ) -> Result<InitReport, InitError> {
        let n_blocks = self.blocks.len();
        // Start inside the bounds.
        for (i, v) in y.iter_mut().enumerate() {
            *v = v.clamp(self.structure.lower[i], self.structure.upper[i]);
        }
        let mut report = InitReport {
            blocks: n_blocks,
            iterations: 0,
            residual_evaluations: 0,
            residual_norm: 0.0,
        };
        for b in 0..n_blocks {
            if let Err(mut e) = self.solve_block(dae, b, t, y, u, &mut report) {
                e.bounds.results_out_of_bounds = self.results_out_of_bounds(dae, b, t, y, u);
                if matches!(
                    e.failure,
                    InitFailure::LineSearch | InitFailure::MaxIterations
                ) {
                    e.bounds.held_at_bounds = self.held_at_bounds(dae, b, y);
                }
                return Err(e);
            }
        }
        dae.residual(t, y, u, &mut self.residual);
        report.residual_evaluations += 1;
        report.residual_norm = self
            .blocks
            .iter()
            .flat_map(|b| b.equations.iter())
            .map(|&r| self.residual[r].abs())
            .fold(0.0, f64::max);
        Ok(report)
    }

    fn block_norm(&self, b: usize) -> f64 {
        self.blocks[b]
            .equations
            .iter()
            .map(|&r| self.residual[r].abs())
            .fold(0.0, |m, v| if v.is_nan() { f64::NAN } else { m.max(v) })
    }

    /// The error for block `b`. Its worst equations are those furthest above what the
    /// tolerance allows them when `at` is the point the residual and Jacobian values belong
    /// to (rows of different scales compared fairly; a row at its rounding floor is never
    /// named before one that truly stalls), else the largest residuals.
    fn fail(
        &self,
        dae: &dyn SemiExplicitDae,
        b: usize,
        failure: InitFailure,
        iterations: usize,
        (t, at): (f64, Option<&[f64]>),
    ) -> InitError {
        let block = &self.blocks[b];
        let mut worst: Vec<(usize, f64, f64)> = (0..block.equations.len())
            .map(|l| {
                let r = block.equations[l];
                let key = match at {
                    Some(y) => {
                        let (residual, allowed, _) = self.row_scales(b, l, y);
                        residual / allowed
                    }
                    None => self.residual[r].abs(),
                };
                (
                    r,
                    self.residual[r],
                    if key.is_nan() { f64::INFINITY } else { key },
                )
            })
            .collect();
        worst.sort_by(|a, c| c.2.total_cmp(&a.2));
        InitError {
            failure,
            block: b as u32,
            n_blocks: self.blocks.len() as u32,
            variables: block
                .unknowns
                .iter()
                .map(|&c| dae.variable_name(c))
                .collect(),
            worst_equations: worst
                .into_iter()
                .take(5)
                .map(|(r, v, _)| (dae.equation_name(r), v))
                .collect(),
            residual_norm: self.block_norm(b),
            iterations: iterations as u32,
            time: t,
            bounds: Box::default(),
        }
    }

    /// After block `b` failed at `y` in its line search or at the iteration limit: its unknowns
    /// whose last Newton step (from `saved`, the point it was computed at) ends past a bound,
    /// as [`crate::BoundNotes::held_at_bounds`]. Runs only on failure, so it may allocate.
    fn held_at_bounds(
        &self,
        dae: &dyn SemiExplicitDae,
        b: usize,
        y: &[f64],
    ) -> Vec<(String, f64, f64, f64)> {
        let block = &self.blocks[b];
        let mut out = Vec::new();
        for (l, &c) in block.unknowns.iter().enumerate() {
            let target = self.saved[l] + self.step[l];
            let (lo, hi) = (self.structure.lower[c], self.structure.upper[c]);
            let bound = if target > hi { hi } else { lo };
            if target.is_finite() && (target > hi || target < lo) {
                out.push((dae.variable_name(c), y[c], bound, target));
            }
        }
        out
    }

    /// After block `failed` failed at `y`: solve every later one-variable block at that
    /// iterate by plain Newton (no bounds) and list those results outside their bounds
    /// ([`crate::BoundNotes::results_out_of_bounds`]). Runs only on failure, so it may allocate.
    fn results_out_of_bounds(
        &self,
        dae: &dyn SemiExplicitDae,
        failed: usize,
        t: f64,
        y: &[f64],
        u: &[f64],
    ) -> Vec<(String, f64, f64, f64)> {
        let mut probe = y.to_vec();
        let mut residual = vec![0.0; self.residual.len()];
        let mut jac = vec![0.0; self.jac_values.len()];
        let mut out = Vec::new();
        for block in &self.blocks[failed + 1..] {
            let ([r], [c], [k]) = (
                &block.equations[..],
                &block.unknowns[..],
                &block.entries[..],
            ) else {
                continue;
            };
            for _ in 0..20 {
                dae.residual(t, &probe, u, &mut residual);
                dae.jacobian_values(t, &probe, u, &mut jac);
                let step = -residual[*r] / jac[*k];
                if !step.is_finite() {
                    break;
                }
                probe[*c] += step;
                if step.abs() <= 1e-12 * probe[*c].abs() {
                    break;
                }
            }
            let (v, lo, hi) = (
                probe[*c],
                self.structure.lower[*c],
                self.structure.upper[*c],
            );
            if v.is_finite() && (v < lo || v > hi) {
                out.push((dae.variable_name(*c), v, lo, hi));
            }
        }
        out
    }

    fn solve_block(
        &mut self,
        dae: &dyn SemiExplicitDae,
        b: usize,
        t: f64,
        y: &mut [f64],
        u: &[f64],
        report: &mut InitReport,
    ) -> Result<(), InitError> {
        let m = self.blocks[b].unknowns.len();
        if m == 0 {
            return Ok(());
        }
        dae.residual(t, y, u, &mut self.residual);
        report.residual_evaluations += 1;
        // The Jacobian is evaluated at the start point and then at every accepted trial point
        // (where it is also checked for finiteness, so a trial whose derivatives are not finite
        // is backtracked from like one whose residual is not finite).
        let mut jacobian_current = false;
        // Weighted norms of the last two full (undamped, unclamped) Newton steps, newest first.
        let mut full_steps: [Option<f64>; 2] = [None, None];
        for iteration in 0..self.options.max_iterations {
            let norm = self.block_norm(b);
            if norm.is_nan() || norm.is_infinite() {
                return Err(self.fail(dae, b, InitFailure::NonFinite, iteration, (t, None)));
            }
            if !jacobian_current {
                dae.jacobian_values(t, y, u, &mut self.jac_values);
            }
            let block = &self.blocks[b];
            let jac = &self.jac_values;
            if block.entries.iter().any(|&k| !jac[k].is_finite()) {
                return Err(self.fail(dae, b, InitFailure::NonFinite, iteration, (t, None)));
            }
            let rows = self.residual_test(b, y);
            let residual_ok = rows.within;
            if residual_ok && contracted_below_tolerance(full_steps) {
                // The contraction of the last two full steps bounds the remaining error.
                report.iterations += iteration;
                return Ok(());
            }
            let block = &mut self.blocks[b];
            block.matrix.fill(|l| jac[block.entries[l]]);
            let step = &mut self.step[..m];
            for (s, &r) in step.iter_mut().zip(&block.equations) {
                *s = -self.residual[r];
            }
            if !block.matrix.solve_in_place(step) {
                if residual_ok {
                    // A singular Jacobian at a point that satisfies the residual test (e.g.
                    // `(x − 1)·z = 0` at x = 1): a solution, not unique; later stages (the
                    // linearizer) report the singularity.
                    report.iterations += iteration;
                    return Ok(());
                }
                return Err(self.fail(dae, b, InitFailure::SingularJacobian, iteration, (t, None)));
            }
            let (rtol, atol) = (self.options.rtol, self.options.atol);
            let step_norm = block
                .unknowns
                .iter()
                .zip(step.iter())
                .map(|(&c, s)| s.abs() / (rtol * y[c].abs() + atol))
                .fold(0.0, f64::max);
            for (s, &c) in self.saved[..m].iter_mut().zip(&block.unknowns) {
                *s = y[c];
            }
            if residual_ok && step_norm <= 1.0 {
                // Converged: take this last (tiny) step, whose error is second order.
                self.move_along_step(b, 1.0, y);
                report.iterations += iteration + 1;
                return Ok(());
            }
            if rows.at_floor {
                // Every row at its rounding floor: the step is rounding noise (module docs).
                report.iterations += iteration;
                return Ok(());
            }
            let outcome = self.line_search(dae, b, t, y, u, report);
            let Some(full) = outcome else {
                // Name the offending equations of the last (non-finite) trial when no trial
                // point was finite; otherwise report the residual at the last iterate.
                let non_finite = (!self.finite_trial)
                    .then(|| self.fail(dae, b, InitFailure::NonFinite, iteration + 1, (t, None)));
                let block = &self.blocks[b];
                for (l, &c) in block.unknowns.iter().enumerate() {
                    y[c] = self.saved[l];
                }
                dae.residual(t, y, u, &mut self.residual);
                report.residual_evaluations += 1;
                if residual_ok && non_finite.is_none() {
                    // The round-off floor: no trial reduces a residual that already passes
                    // its test (module docs).
                    report.iterations += iteration + 1;
                    return Ok(());
                }
                return Err(non_finite.unwrap_or_else(|| {
                    self.fail(dae, b, InitFailure::LineSearch, iteration + 1, (t, Some(y)))
                }));
            };
            jacobian_current = true;
            full_steps = if full {
                [Some(step_norm), full_steps[0]]
            } else {
                [None, None]
            };
        }
        // The last iterate converged if its residual test holds and the contraction of the
        // last two full steps bounds its error; otherwise the iteration limit is the failure.
        let norm = self.block_norm(b);
        if norm.is_finite()
            && self.residual_test(b, y).within
            && contracted_below_tolerance(full_steps)
        {
            report.iterations += self.options.max_iterations;
            return Ok(());
        }
        Err(self.fail(
            dae,
            b,
            InitFailure::MaxIterations,
            self.options.max_iterations,
            (t, Some(y)),
        ))
    }

    /// Backtracking on ½‖r‖² along the step from `saved`, each component kept strictly inside
    /// its bounds by the fraction-to-the-boundary rule: it never moves more than
    /// FRACTION_TO_BOUNDARY of its distance to a bound (a component starting on a bound may
    /// move away from it but not past it). A trial point where the residual or the block
    /// Jacobian is not finite is treated as a failed trial: the step is halved. On acceptance
    /// the residual and the Jacobian are those of the new point and the result says whether
    /// the full, unclamped Newton step was taken; `None` when no trial was accepted (then
    /// `finite_trial` tells whether any trial point was finite).
    fn line_search(
        &mut self,
        dae: &dyn SemiExplicitDae,
        b: usize,
        t: f64,
        y: &mut [f64],
        u: &[f64],
        report: &mut InitReport,
    ) -> Option<bool> {
        let phi0 = self.half_squared(b);
        let mut alpha = 1.0;
        self.finite_trial = false;
        while alpha >= 1e-10 {
            let unclamped = self.move_along_step(b, alpha, y);
            dae.residual(t, y, u, &mut self.residual);
            report.residual_evaluations += 1;
            let phi = self.half_squared(b);
            if phi.is_finite() {
                self.finite_trial = true;
                if phi <= (1.0 - 2e-4 * alpha) * phi0 {
                    dae.jacobian_values(t, y, u, &mut self.jac_values);
                    let jac = &self.jac_values;
                    if self.blocks[b].entries.iter().all(|&k| jac[k].is_finite()) {
                        return Some(alpha == 1.0 && unclamped);
                    }
                }
            }
            alpha *= 0.5;
        }
        None
    }

    /// Set the block's unknowns to `saved + alpha·step`, each component limited by the
    /// fraction-to-the-boundary rule. True when no component was limited.
    fn move_along_step(&self, b: usize, alpha: f64, y: &mut [f64]) -> bool {
        let mut unclamped = true;
        for (l, &c) in self.blocks[b].unknowns.iter().enumerate() {
            let x0 = self.saved[l];
            let lo = x0 - FRACTION_TO_BOUNDARY * (x0 - self.structure.lower[c]);
            let hi = x0 + FRACTION_TO_BOUNDARY * (self.structure.upper[c] - x0);
            let trial = x0 + alpha * self.step[l];
            y[c] = trial.clamp(lo, hi);
            unclamped &= y[c] == trial;
        }
        unclamped
    }

    /// The residual tests of the module docs at the current point (residual and Jacobian
    /// values current) for every row of block `b` ([`RowTest`]).
    fn residual_test(&self, b: usize, y: &[f64]) -> RowTest {
        let mut test = RowTest {
            within: true,
            at_floor: true,
        };
        for l in 0..self.blocks[b].equations.len() {
            let (residual, allowed, floor) = self.row_scales(b, l, y);
            test.within &= residual <= allowed;
            test.at_floor &= residual <= floor;
        }
        test
    }

    /// Row `l` of block `b`: `|r_i|`, what the tolerance allows (`Σ_j |∂r_i/∂y_j|·w_j` with
    /// the relative tolerance at least [`ROW_ROUNDING`]) and its rounding floor.
    fn row_scales(&self, b: usize, l: usize, y: &[f64]) -> (f64, f64, f64) {
        let block = &self.blocks[b];
        let rtol = self.options.rtol.max(ROW_ROUNDING);
        let atol = self.options.atol;
        let (mut allowed, mut size) = (0.0, 0.0);
        for &k in &block.row_terms[block.row_start[l]..block.row_start[l + 1]] {
            let (d, v) = (
                self.jac_values[k].abs(),
                y[self.structure.pattern[k].1].abs(),
            );
            allowed += d * (rtol * v + atol);
            size += d * v;
        }
        let residual = self.residual[block.equations[l]].abs();
        (residual, allowed, ROW_ROUNDING * size)
    }

    fn half_squared(&self, b: usize) -> f64 {
        0.5 * self.blocks[b]
            .equations
            .iter()
            .map(|&r| self.residual[r] * self.residual[r])
            .sum::<f64>()
    }
}

/// The error estimate of the module docs from the weighted norms of the last two full Newton
/// steps (newest first): contraction `ρ < 1` and `ρ/(1−ρ)·‖Δ_k‖_w ≤ 1`.
fn contracted_below_tolerance(full_steps: [Option<f64>; 2]) -> bool {
    match full_steps {
        [Some(last), Some(before)] if last < before => {
            let rho = last / before;
            rho / (1.0 - rho) * last <= 1.0
        }
        _ => false,
    }
}

/// (equation rows, unknown columns) of one block.
type EquationsAndUnknowns = (Vec<usize>, Vec<usize>);

/// Check that the caller's blocks partition the unknowns and equations of the initial system.
fn validate_blocks(
    dae: &dyn SemiExplicitDae,
    bs: &[BltBlock],
    is_unknown: &[bool],
    all: &[usize],
) -> Result<Vec<EquationsAndUnknowns>, String> {
    let n = is_unknown.len();
    let mut row_seen = vec![false; n];
    let mut col_seen = vec![false; n];
    for (b, blk) in bs.iter().enumerate() {
        if blk.equations.len() != blk.unknowns.len() {
            return Err(format!(
                "block {} has {} equations and {} unknowns",
                b + 1,
                blk.equations.len(),
                blk.unknowns.len()
            ));
        }
        for &r in &blk.equations {
            if r >= n || !is_unknown[r] || std::mem::replace(&mut row_seen[r], true) {
                return Err(format!(
                    "block {}: equation {} is not an initial equation or appears twice",
                    b + 1,
                    dae.equation_name(r.min(n - 1))
                ));
            }
        }
        for &c in &blk.unknowns {
            if c >= n || !is_unknown[c] || std::mem::replace(&mut col_seen[c], true) {
                return Err(format!(
                    "block {}: variable index {c} is not an unknown of the initial system or appears twice",
                    b + 1
                ));
            }
        }
    }
    if let Some(&r) = all.iter().find(|&&r| !row_seen[r]) {
        return Err(format!("equation {} is in no block", dae.equation_name(r)));
    }
    if let Some(&c) = all.iter().find(|&&c| !col_seen[c]) {
        return Err(format!("variable {} is in no block", dae.variable_name(c)));
    }
    Ok(bs
        .iter()
        .map(|b| (b.equations.clone(), b.unknowns.clone()))
        .collect())
}

/// Make `y` consistent at time `t` with inputs `u`: solve the initial system described by
/// `spec` (block by block in `blocks` when given). On success `y` satisfies `g = 0` (and
/// `f_i = 0` for the steady states) within the tolerance and lies within the bounds.
pub fn initialise(
    dae: &dyn SemiExplicitDae,
    t: f64,
    y: &mut [f64],
    u: &[f64],
    spec: &InitSpec,
    blocks: Option<&[BltBlock]>,
    options: &InitOptions,
) -> Result<InitReport, crate::SimError> {
    let structure = Structure::of(dae)?;
    if y.len() != structure.n || u.len() != structure.nu {
        return Err(crate::SimError::InvalidArgument {
            message: format!(
                "initialise: y has {} entries (model: {}), u has {} (model: {})",
                y.len(),
                structure.n,
                u.len(),
                structure.nu
            ),
        });
    }
    let mut init = Initialiser::new(dae, &structure, spec, blocks, options)?;
    Ok(init.solve(dae, t, y, u)?)
}
