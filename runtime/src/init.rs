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

/// Newton settings.
#[derive(Debug, Clone, PartialEq)]
pub struct InitOptions {
    /// Convergence when the max-norm of the block residual is at most this.
    pub residual_tolerance: f64,
    pub max_iterations: usize,
}

impl Default for InitOptions {
    fn default() -> Self {
        Self {
            residual_tolerance: 1e-10,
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
    matrix: BlockMatrix,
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
            n_blocks: blocks.map_or(1, <[BltBlock]>::len),
            variables: vec![],
            worst_equations: vec![],
            residual_norm: f64::NAN,
            iterations: 0,
            time: f64::NAN,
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
            self.solve_block(dae, b, t, y, u, &mut report)?;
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

    fn fail(
        &self,
        dae: &dyn SemiExplicitDae,
        b: usize,
        failure: InitFailure,
        iterations: usize,
        t: f64,
    ) -> InitError {
        let block = &self.blocks[b];
        let mut worst: Vec<(usize, f64)> = block
            .equations
            .iter()
            .map(|&r| (r, self.residual[r]))
            .collect();
        worst.sort_by(|a, c| {
            let key = |v: f64| if v.is_nan() { f64::INFINITY } else { v.abs() };
            key(c.1).total_cmp(&key(a.1))
        });
        InitError {
            failure,
            block: b,
            n_blocks: self.blocks.len(),
            variables: block
                .unknowns
                .iter()
                .map(|&c| dae.variable_name(c))
                .collect(),
            worst_equations: worst
                .into_iter()
                .take(5)
                .map(|(r, v)| (dae.equation_name(r), v))
                .collect(),
            residual_norm: self.block_norm(b),
            iterations,
            time: t,
        }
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
        let tol = self.options.residual_tolerance;
        let m = self.blocks[b].unknowns.len();
        if m == 0 {
            return Ok(());
        }
        dae.residual(t, y, u, &mut self.residual);
        report.residual_evaluations += 1;
        let mut norm = self.block_norm(b);
        // The Jacobian is evaluated at the start point and then at every accepted trial point
        // (where it is also checked for finiteness, so a trial whose derivatives are not finite
        // is backtracked from like one whose residual is not finite).
        let mut jacobian_current = false;
        for iteration in 0..=self.options.max_iterations {
            if norm.is_nan() || norm.is_infinite() {
                return Err(self.fail(dae, b, InitFailure::NonFinite, iteration, t));
            }
            if norm <= tol {
                report.iterations += iteration;
                return Ok(());
            }
            if iteration == self.options.max_iterations {
                break;
            }
            if !jacobian_current {
                dae.jacobian_values(t, y, u, &mut self.jac_values);
            }
            let block = &mut self.blocks[b];
            let jac = &self.jac_values;
            if block.entries.iter().any(|&k| !jac[k].is_finite()) {
                return Err(self.fail(dae, b, InitFailure::NonFinite, iteration, t));
            }
            block.matrix.fill(|l| jac[block.entries[l]]);
            let step = &mut self.step[..m];
            for (s, &r) in step.iter_mut().zip(&block.equations) {
                *s = -self.residual[r];
            }
            if !block.matrix.solve_in_place(step) {
                return Err(self.fail(dae, b, InitFailure::SingularJacobian, iteration, t));
            }
            for (s, &c) in self.saved[..m].iter_mut().zip(&block.unknowns) {
                *s = y[c];
            }
            // Backtracking on ½‖r‖² along the step, each component kept strictly inside its
            // bounds by the fraction-to-the-boundary rule: it never moves more than
            // FRACTION_TO_BOUNDARY of its distance to a bound (a component starting on a bound
            // may move away from it but not past it). A trial point where the residual or the
            // block Jacobian is not finite is treated as a failed trial: the step is halved.
            let phi0 = self.half_squared(b);
            let mut alpha = 1.0;
            let mut accepted = false;
            let mut finite_trial = false;
            while alpha >= 1e-10 {
                let block = &self.blocks[b];
                for (l, &c) in block.unknowns.iter().enumerate() {
                    let x0 = self.saved[l];
                    let lo = x0 - FRACTION_TO_BOUNDARY * (x0 - self.structure.lower[c]);
                    let hi = x0 + FRACTION_TO_BOUNDARY * (self.structure.upper[c] - x0);
                    y[c] = (x0 + alpha * self.step[l]).clamp(lo, hi);
                }
                dae.residual(t, y, u, &mut self.residual);
                report.residual_evaluations += 1;
                let phi = self.half_squared(b);
                if phi.is_finite() {
                    if phi <= (1.0 - 2e-4 * alpha) * phi0 {
                        if self.block_norm(b) <= tol {
                            // Converged: no further Newton step, no Jacobian needed.
                            finite_trial = true;
                            accepted = true;
                            break;
                        }
                        dae.jacobian_values(t, y, u, &mut self.jac_values);
                        let jac = &self.jac_values;
                        if self.blocks[b].entries.iter().all(|&k| jac[k].is_finite()) {
                            finite_trial = true;
                            accepted = true;
                            break;
                        }
                    } else {
                        finite_trial = true;
                    }
                }
                alpha *= 0.5;
            }
            if !accepted {
                // Name the offending equations of the last (non-finite) trial when no trial
                // point was finite; otherwise report the residual at the last iterate.
                let non_finite = if finite_trial {
                    None
                } else {
                    Some(self.fail(dae, b, InitFailure::NonFinite, iteration + 1, t))
                };
                let block = &self.blocks[b];
                for (l, &c) in block.unknowns.iter().enumerate() {
                    y[c] = self.saved[l];
                }
                dae.residual(t, y, u, &mut self.residual);
                report.residual_evaluations += 1;
                return Err(non_finite.unwrap_or_else(|| {
                    self.fail(dae, b, InitFailure::LineSearch, iteration + 1, t)
                }));
            }
            jacobian_current = true;
            norm = self.block_norm(b);
        }
        Err(self.fail(
            dae,
            b,
            InitFailure::MaxIterations,
            self.options.max_iterations,
            t,
        ))
    }

    fn half_squared(&self, b: usize) -> f64 {
        0.5 * self.blocks[b]
            .equations
            .iter()
            .map(|&r| self.residual[r] * self.residual[r])
            .sum::<f64>()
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
