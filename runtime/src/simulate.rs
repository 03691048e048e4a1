//! The [`Simulator`]: integrates a [`SemiExplicitDae`] with diffsol (BDF by default, TR-BDF2 or
//! ESDIRK3(4) on request) on the mass-matrix form `M y' = [f; g]`, `M = diag(I, 0)`, with the
//! model's exact sparse Jacobian.
//!
//! It follows the stop / change / continue pattern of dependencies.md §3.4 (pattern A): the
//! diffsol problem and one solver borrowing it live here for the whole run (kept together in a
//! `self_cell`, see `diffsol_engine!`), and every [`Simulator::advance_to`] stops exactly at its
//! end time. An input change
//! ([`Simulator::set_inputs`]) re-solves the algebraic equations with the states held (a chord
//! iteration on the integrator's last Jacobian, `simulate/reinit.rs`, on only the unknowns
//! downstream of the changed inputs when the DAE can evaluate rows on their own,
//! `simulate/partial.rs`; else our own bounded Newton, [`crate::init`]), writes `y` and `y'`
//! (its algebraic part from the differentiated algebraic equations; for a one-step method only
//! when the next advance interpolates, else the last `z'`, see [`Simulator::set_inputs`]) into
//! the state and forces diffsol to restart its history (BDF at order 1) — without that, BDF
//! would integrate across the discontinuity with stale differences (§9.3). A BDF restart needs
//! the whole algebraic state consistent, not only the re-solved part (its first step's error
//! estimate counts any inconsistency at every step size; [`RESTART_CONSISTENCY`]). ESDIRK keeps
//! its last step size across the restart.
//!
//! Keeping the solver alive means an MPC sample pays for no solver setup (sparsity unions,
//! matrix assembly, allocations) and ESDIRK keeps its Newton matrix across the move; a BDF
//! restart starts its Newton matrix from the last Jacobian (`carry_jacobian`) and the sparse LU
//! keeps its analysis and factors ([`BandedOrSparseLu`]).
//! Variables for which [`SemiExplicitDae::in_error_test`] is false get an absolute tolerance
//! of 1e100, which removes them from diffsol's error and convergence norms.
//!
//! diffsol has no maximum step option; [`SimulationOptions::max_step`] is enforced by stop times
//! every `max_step`, which clamp the step without restarting the history.
//!
//! Linear algebra: dense nalgebra LU for small systems, faer sparse LU above
//! [`SimulationOptions::dense_limit`] states (dependencies.md §3.3: dense storage is ~300× slower
//! at n = 1000; BENCHMARKS.md records where the crossover lies on this machine).

use diffsol::{
    Bdf, BdfState, FaerSparseMat, NalgebraLU, NalgebraMat, OdeBuilder, OdeSolverConfig,
    OdeSolverMethod, OdeSolverProblem, OdeSolverState, OdeSolverStopReason, RkState, Sdirk,
    Tableau, Vector,
};

use crate::SimError;
use crate::banded::BandedOrSparseLu;
use crate::dae::{SemiExplicitDae, Structure};
use crate::equations::{DaeEquations, Storage};
use crate::init::{BltBlock, InitOptions, InitSpec, Initialiser};
use crate::trajectory::Trajectory;

mod partial;
mod reinit;
use reinit::{AlgebraicChord, RestartCheck};

/// Integration method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// Variable-order (1–5) BDF: the default for stiff DAEs.
    #[default]
    Bdf,
    /// TR-BDF2, an L-stable singly diagonally implicit RK method of order 2.
    TrBdf2,
    /// ESDIRK3(4): order-3 explicit-first-stage SDIRK with an embedded order-4 estimate.
    Esdirk34,
}

/// Which linear algebra the Newton iterations use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LinearSolverKind {
    /// Dense up to [`SimulationOptions::dense_limit`] variables, sparse above.
    #[default]
    Auto,
    /// nalgebra dense LU.
    Dense,
    /// faer sparse LU with the symbolic factorisation reused.
    Sparse,
}

/// Solver settings (SOLUTIONPARAMETERS). Defaults: BDF, rtol 1e-6, atol 1e-8, no reporting
/// grid (only the stop times are recorded), no maximum step, 500 000 steps per advance.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulationOptions {
    pub method: Method,
    pub linear_solver: LinearSolverKind,
    pub rtol: f64,
    pub atol: f64,
    /// Record the solution every this much time (from the start time), besides every stop time.
    pub reporting_interval: Option<f64>,
    /// Largest step the integrator may take.
    pub max_step: Option<f64>,
    /// First step size (diffsol's estimate when `None`).
    pub initial_step: Option<f64>,
    /// Step budget of one [`Simulator::advance_to`] call.
    pub max_steps: usize,
    /// Number of variables up to which [`LinearSolverKind::Auto`] uses dense algebra.
    pub dense_limit: usize,
    /// Fail when a variable leaves its bounds by more than its tolerance.
    pub check_bounds: bool,
    pub init: InitOptions,
    /// Checked after every accepted step: once requested, the advance records that step's end
    /// and fails with [`SimError::Interrupted`] (the caller's Ctrl-C; [`crate::Interrupt`]).
    pub interrupt: Option<crate::Interrupt>,
}

impl Default for SimulationOptions {
    fn default() -> Self {
        Self {
            method: Method::Bdf,
            linear_solver: LinearSolverKind::Auto,
            rtol: 1e-6,
            atol: 1e-8,
            reporting_interval: None,
            max_step: None,
            initial_step: None,
            max_steps: 500_000,
            dense_limit: 20,
            check_bounds: true,
            init: InitOptions::default(),
            interrupt: None,
        }
    }
}

/// Work done so far (summed over every advance).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Statistics {
    pub steps: usize,
    pub error_test_failures: usize,
    pub newton_iterations: usize,
    pub newton_failures: usize,
    /// LU factorisations of the Newton matrix (diffsol's linear-solver setups).
    pub lu_factorisations: usize,
    /// Evaluations of the model's Jacobian values.
    pub jacobian_evaluations: usize,
    /// Evaluations of the model's residual by the integrator.
    pub residual_evaluations: usize,
    /// Restarts after an input change.
    pub restarts: usize,
    /// Newton iterations of the consistent initialisations.
    pub init_iterations: usize,
    /// Residual evaluations of the consistent initialisations.
    pub init_residual_evaluations: usize,
}

/// The recorded rows and the reporting grid.
struct Recorder {
    trajectory: Trajectory,
    t0: f64,
    interval: Option<f64>,
    next_k: u64,
}

impl Recorder {
    fn next_time(&self) -> Option<f64> {
        self.interval.map(|h| self.t0 + self.next_k as f64 * h)
    }
    /// Skip grid points up to and including `t` (they coincide with a recorded stop time).
    fn skip_through(&mut self, t: f64) {
        while let Some(tr) = self.next_time() {
            if tr <= t + 1e-12 * t.abs().max(1.0) {
                self.next_k += 1;
            } else {
                break;
            }
        }
    }
}

/// Everything the stepping loop needs besides the solver.
struct Drive<'r> {
    t_end: f64,
    max_step: Option<f64>,
    /// Step budget of this advance ([`SimulationOptions::max_steps`]).
    max_steps: usize,
    check_bounds: bool,
    rtol: f64,
    atol: f64,
    lower: &'r [f64],
    upper: &'r [f64],
    inputs: &'r [f64],
    recorder: &'r mut Recorder,
    /// Scratch for the state, one entry per variable.
    y: &'r mut [f64],
    /// Number of differential states.
    nx: usize,
    /// Asked after every accepted step; `true` stops the advance there
    /// ([`Simulator::advance_watched`]).
    watch: Option<&'r mut StepWatch<'r>>,
    /// [`SimulationOptions::interrupt`].
    interrupt: Option<&'r crate::Interrupt>,
}

/// Asked after every accepted step of [`Simulator::advance_watched`].
type StepWatch<'w> = dyn FnMut(&mut AcceptedStep<'_>) -> bool + 'w;

/// One accepted integrator step `[t0, t1]` as [`Simulator::advance_watched`] shows it to its
/// watch: the state at its end and the integrator's dense output inside it (for zero
/// crossings that re-cross within the step, [`crate::events`]).
pub struct AcceptedStep<'s> {
    /// Start of the step (the previous step's end, or the advance's start).
    pub t0: f64,
    /// End of the step.
    pub t1: f64,
    /// The state at `t1`.
    pub y: &'s [f64],
    dense: &'s mut DenseOutput<'s>,
}

/// Writes the dense output at a time into a slice ([`AcceptedStep::interpolate`]).
type DenseOutput<'d> = dyn FnMut(f64, &mut [f64]) -> Result<(), SimError> + 'd;

impl AcceptedStep<'_> {
    /// The integrator's interpolant at `t` (within `[t0, t1]`) into `y` (length `n`).
    pub fn interpolate(&mut self, t: f64, y: &mut [f64]) -> Result<(), SimError> {
        (self.dense)(t, y)
    }
}

/// The object-safe face of one diffsol configuration (matrix type × linear solver).
trait Engine {
    fn advance(&mut self, d: Drive<'_>) -> Result<(), SimError>;
    /// Replace inputs and state (consistent `y`, `y'`) and restart the history.
    fn reset(&mut self, inputs: &[f64], y: &[f64], dy: &[f64]);
    /// Current time.
    fn time(&self) -> f64;
    /// Copy the state out.
    fn read_state(&self, y: &mut [f64]);
    /// Copy the integrator's current `y'` out (after a one-step method's step: its last
    /// stage derivative).
    fn read_derivative(&self, dy: &mut [f64]);
    /// Replace the integrator's current `y'` (the state, inputs and history stay).
    fn write_derivative(&mut self, dy: &[f64]);
    fn statistics(&self) -> Statistics;
    /// The integrator's last Jacobian values into `out`, and their evaluation count.
    fn carried_jacobian(&self, out: &mut [f64]) -> Option<usize>;
}

enum SolverState<V: Vector + diffsol::DefaultDenseMatrix> {
    Bdf(BdfState<V>),
    Rk(RkState<V>),
}

fn diffsol_error(e: diffsol::error::DiffsolError) -> SimError {
    SimError::InvalidModel {
        message: format!("diffsol rejected the problem: {e}"),
    }
}

/// Write a host slice into a diffsol vector.
fn write_vec<V: Vector<T = f64>>(v: &mut V, src: &[f64]) {
    v.for_each_batch_host([], |v, [], _| v.copy_from_slice(src));
}

/// Absolute tolerance of the variables left out of the error test
/// ([`SemiExplicitDae::in_error_test`]): their weighted errors vanish in diffsol's norms.
const EXCLUDED_ATOL: f64 = 1e100;

/// The chord re-initialisation after an input change converges to this fraction of the
/// integrator's tolerances ([`reinit`]).
const REINIT_TOLERANCE_FACTOR: f64 = 1e-3;

/// Before a BDF restart, the unknowns a partial re-initialisation left as they were must be
/// consistent to this fraction of the integrator's tolerances, else the whole algebraic system
/// is re-solved ([`reinit`], `RestartCheck`): the restart's first step counts an inconsistency
/// `δ` as `0.315·δ` in its error estimate at any step size, so 0.1 keeps it a few per cent of
/// the error test. The integrator's own iterate was measured at up to 9.5e-3 of the tolerances
/// at the default RelTol and 67 at RelTol 1e-8 (flash PI scenario).
const RESTART_CONSISTENCY: f64 = 0.1;

/// The per-variable absolute tolerances.
fn absolute_tolerances(dae: &dyn SemiExplicitDae, n: usize, atol: f64) -> Vec<f64> {
    (0..n)
        .map(|i| {
            if dae.in_error_test(i) {
                atol
            } else {
                EXCLUDED_ATOL
            }
        })
        .collect()
}

/// The engine's handle on the linear solver it hands to its diffsol solver: a clone sharing
/// the factorisation ([`BandedOrSparseLu`]), which is how the engine counts factorisations.
trait ShareLinearSolver {
    fn share(&self) -> Self;
    /// Numeric factorisations done, if the solver counts them (else diffsol's count of
    /// Newton-matrix setups is the count).
    fn factorisations(&self) -> Option<usize>;
}

impl ShareLinearSolver for NalgebraLU<f64> {
    fn share(&self) -> Self {
        Self::default()
    }
    fn factorisations(&self) -> Option<usize> {
        None
    }
}

impl ShareLinearSolver for BandedOrSparseLu {
    fn share(&self) -> Self {
        self.clone()
    }
    fn factorisations(&self) -> Option<usize> {
        Some(BandedOrSparseLu::factorisations(self))
    }
}

fn add_statistics(stats: &mut Statistics, s: &diffsol::ode_solver::OdeSolverStatistics) {
    stats.steps += s.number_of_steps;
    stats.error_test_failures += s.number_of_error_test_failures;
    stats.newton_iterations += s.number_of_nonlinear_solver_iterations;
    stats.newton_failures += s.number_of_nonlinear_solver_fails;
    stats.lu_factorisations += s.number_of_linear_solver_setups;
}

/// The [`LiveSolver`] methods BDF and SDIRK share (every one but `reset`): advancing by
/// [`drive`] and reading or writing the solver's state, for the solver over matrices `$mat`.
macro_rules! live_solver_common {
    ($mat:ty) => {
        fn advance(
            &mut self,
            d: Drive<'_>,
            interp: &mut <$mat as diffsol::MatrixCommon>::V,
        ) -> Result<(), SimError> {
            let problem = self.problem();
            drive(self, problem, d, interp)
        }
        fn time(&self) -> f64 {
            self.state().t
        }
        fn read_state(&self, y: &mut [f64]) {
            <$mat as Storage>::read(self.state().y, y);
        }
        fn read_derivative(&self, dy: &mut [f64]) {
            <$mat as Storage>::read(self.state().dy, dy);
        }
        fn write_derivative(&mut self, dy: &[f64]) {
            write_vec(self.state_mut().dy, dy);
        }
        fn solver_statistics(&self) -> diffsol::ode_solver::OdeSolverStatistics {
            self.get_statistics().clone()
        }
    };
}

/// One concrete diffsol configuration (matrix type × linear solver). A macro rather than a
/// generic type: diffsol's solver constructors carry long where-clauses that concrete types
/// satisfy for free.
///
/// One diffsol solver lives for the whole run, kept with the problem it borrows in a
/// [`self_cell`] (`$cell`; the crate's `unsafe` stays inside it): re-creating a solver at every
/// advance — every MPC sample — cost the sparsity unions and matrix assemblies of its setup
/// (about a fifth of the flash SL-MPC's integration) and reset its Newton convergence-rate
/// estimate, so that the first stage after each sample needed an extra iteration. An input
/// change writes the inputs through the problem's `RefCell` and the consistent `y`, `y'` into
/// the live solver's state ([`LiveSolver::reset`]).
macro_rules! diffsol_engine {
    ($name:ident, $cell:ident, $boxed:ident, $mat:ty, $ls:ty) => {
        /// The solver kept in the engine's cell, borrowing its problem for `'q`.
        type $boxed<'q> = Box<dyn LiveSolver<<$mat as diffsol::MatrixCommon>::V> + 'q>;

        self_cell::self_cell!(
            struct $cell<'d> {
                owner: OdeSolverProblem<DaeEquations<'d, $mat>>,
                #[covariant]
                dependent: $boxed,
            }
        );

        impl<'a, 'd: 'a> LiveSolver<<$mat as diffsol::MatrixCommon>::V>
            for Bdf<'a, DaeEquations<'d, $mat>, $ls>
        {
            live_solver_common!($mat);
            fn reset(&mut self, inputs: &[f64], y: &[f64], dy: &[f64]) {
                let problem = self.problem();
                problem.eqn().inputs.borrow_mut().copy_from_slice(inputs);
                // BDF restarts at order 1 with a fresh first-step estimate (dependencies.md
                // §3.4: halves the rejected steps compared with keeping the last step size,
                // which was taken at a higher order); its Newton matrix starts from the last
                // Jacobian.
                let mut st = self.state_clone();
                let m = st.as_mut();
                write_vec(m.y, y);
                write_vec(m.dy, dy);
                st.set_step_size(1.0, &problem.atol, problem.rtol, &problem.eqn, 1);
                problem.eqn().carry_jacobian.set(true);
                self.set_state(st);
                let _ = self.state_mut();
            }
        }

        impl<'a, 'd: 'a> LiveSolver<<$mat as diffsol::MatrixCommon>::V>
            for Sdirk<'a, DaeEquations<'d, $mat>, $ls>
        {
            live_solver_common!($mat);
            fn reset(&mut self, inputs: &[f64], y: &[f64], dy: &[f64]) {
                let problem = self.problem();
                problem.eqn().inputs.borrow_mut().copy_from_slice(inputs);
                // A one-step method has no history to lose: the last accepted step size, the
                // Newton matrix and its convergence rate stay (the state is continuous across
                // an input change).
                let m = self.state_mut();
                write_vec(m.y, y);
                write_vec(m.dy, dy);
            }
        }

        struct $name<'d> {
            cell: $cell<'d>,
            restarts: usize,
            /// A handle on the solver's linear solver (its factorisation count).
            linear_solver: $ls,
            /// Scratch for the dense output (grid rows, step watches), kept for the run so
            /// that an advance (an MPC sample) allocates nothing of its own.
            interp: <$mat as diffsol::MatrixCommon>::V,
        }

        impl<'d> $name<'d> {
            fn new(
                eqn: DaeEquations<'d, $mat>,
                t0: f64,
                options: &SimulationOptions,
            ) -> Result<Self, SimError> {
                let atol = absolute_tolerances(eqn.dae, eqn.y0.len(), options.atol);
                let inputs = eqn.inputs.borrow().clone();
                let mut problem = OdeBuilder::<$mat>::new()
                    .t0(t0)
                    .rtol(options.rtol)
                    .atol(atol)
                    .p(inputs)
                    .build_from_eqn(eqn)
                    .map_err(diffsol_error)?;
                problem.ode_options.max_number_timesteps = options.max_steps;
                let mut state = match options.method {
                    Method::Bdf => {
                        SolverState::Bdf(problem.bdf_state::<$ls>().map_err(diffsol_error)?)
                    }
                    Method::TrBdf2 => SolverState::Rk(
                        problem
                            .rk_state_and_consistent::<$ls>(&Tableau::tr_bdf2())
                            .map_err(diffsol_error)?,
                    ),
                    Method::Esdirk34 => SolverState::Rk(
                        problem
                            .rk_state_and_consistent::<$ls>(&Tableau::esdirk34())
                            .map_err(diffsol_error)?,
                    ),
                };
                // diffsol's builder `h0` only gives the direction of its own estimate; an
                // explicit first step is written into the state.
                if let Some(h0) = options.initial_step {
                    match &mut state {
                        SolverState::Bdf(s) => *s.as_mut().h = h0,
                        SolverState::Rk(s) => *s.as_mut().h = h0,
                    }
                }
                let linear_solver = <$ls>::default();
                let ls = linear_solver.share();
                let method = options.method;
                let cell = $cell::try_new(problem, |p| -> Result<$boxed<'_>, SimError> {
                    Ok(match state {
                        SolverState::Bdf(st) => {
                            let s: Bdf<'_, _, $ls> = Bdf::new(p, st, ls).map_err(diffsol_error)?;
                            Box::new(s)
                        }
                        SolverState::Rk(st) => {
                            let tableau = match method {
                                Method::Esdirk34 => Tableau::esdirk34(),
                                _ => Tableau::tr_bdf2(),
                            };
                            let s: Sdirk<'_, _, $ls> =
                                Sdirk::new(p, st, tableau, ls).map_err(diffsol_error)?;
                            Box::new(s)
                        }
                    })
                })?;
                let interp = {
                    let problem = cell.borrow_owner();
                    <<$mat as diffsol::MatrixCommon>::V as Vector>::zeros(
                        problem.eqn.y0.len(),
                        problem.context().clone(),
                    )
                };
                Ok(Self {
                    cell,
                    restarts: 0,
                    linear_solver,
                    interp,
                })
            }
        }

        impl Engine for $name<'_> {
            fn advance(&mut self, d: Drive<'_>) -> Result<(), SimError> {
                let interp = &mut self.interp;
                self.cell.with_dependent_mut(|_, s| s.advance(d, interp))
            }

            fn reset(&mut self, inputs: &[f64], y: &[f64], dy: &[f64]) {
                self.cell.with_dependent_mut(|_, s| s.reset(inputs, y, dy));
                self.restarts += 1;
            }

            fn time(&self) -> f64 {
                self.cell.borrow_dependent().time()
            }

            fn read_state(&self, y: &mut [f64]) {
                self.cell.borrow_dependent().read_state(y);
            }

            fn read_derivative(&self, dy: &mut [f64]) {
                self.cell.borrow_dependent().read_derivative(dy);
            }

            fn write_derivative(&mut self, dy: &[f64]) {
                self.cell.with_dependent_mut(|_, s| s.write_derivative(dy));
            }

            fn carried_jacobian(&self, out: &mut [f64]) -> Option<usize> {
                self.cell.borrow_owner().eqn().last_jacobian(out)
            }

            fn statistics(&self) -> Statistics {
                let mut stats = Statistics {
                    restarts: self.restarts,
                    ..Statistics::default()
                };
                add_statistics(
                    &mut stats,
                    &self.cell.borrow_dependent().solver_statistics(),
                );
                let c = &self.cell.borrow_owner().eqn().counters;
                Statistics {
                    jacobian_evaluations: c.jacobians.get(),
                    residual_evaluations: c.residuals.get(),
                    lu_factorisations: ShareLinearSolver::factorisations(&self.linear_solver)
                        .unwrap_or(stats.lu_factorisations),
                    ..stats
                }
            }
        }
    };
}

/// The face of one live diffsol solver that the engine drives (object-safe, so that the solver
/// of either method can be kept in the same [`self_cell`]).
trait LiveSolver<V> {
    /// [`drive`] with `interp` as the dense-output scratch.
    fn advance(&mut self, d: Drive<'_>, interp: &mut V) -> Result<(), SimError>;
    /// Replace inputs and state (consistent `y`, `y'`) at the current time.
    fn reset(&mut self, inputs: &[f64], y: &[f64], dy: &[f64]);
    fn time(&self) -> f64;
    fn read_state(&self, y: &mut [f64]);
    fn read_derivative(&self, dy: &mut [f64]);
    fn write_derivative(&mut self, dy: &[f64]);
    fn solver_statistics(&self) -> diffsol::ode_solver::OdeSolverStatistics;
}

diffsol_engine!(
    DenseEngine,
    DenseCell,
    DenseSolver,
    NalgebraMat<f64>,
    NalgebraLU<f64>
);
diffsol_engine!(
    SparseEngine,
    SparseCell,
    SparseSolver,
    FaerSparseMat<f64>,
    BandedOrSparseLu
);

/// Step `solver` to `d.t_end` exactly, recording the reporting grid and checking bounds.
///
/// A step that covers the whole advance (one step per MPC sample) does not grow the step size:
/// the next advance would clamp a grown step back to its stop time anyway, and diffsol treats
/// every accepted step whose size changed as a step-size change, forgetting its Newton
/// convergence-rate estimate (and proposing a step its Newton matrix was not set up for). On the
/// flash SL-MPC that spurious change cost 0.6 Newton iterations per sample (BENCHMARKS.md,
/// "Integrator cost per controller sample"). The solver's own growth limit applies to every
/// other step and is restored on return.
fn drive<'a, 'd, M, S>(
    solver: &mut S,
    problem: &'a OdeSolverProblem<DaeEquations<'d, M>>,
    d: Drive<'_>,
    interp: &mut M::V,
) -> Result<(), SimError>
where
    M: Storage,
    S: OdeSolverMethod<'a, DaeEquations<'d, M>>,
    'd: 'a,
{
    let growth = *solver.config().as_base_ref().maximum_timestep_growth;
    // diffsol counts its step budget over the solver's life (the whole run): the budget of
    // this advance starts from the steps taken so far.
    let taken = solver.get_statistics().number_of_steps;
    *solver.config_mut().as_base_mut().maximum_number_timesteps = taken.saturating_add(d.max_steps);
    let r = drive_steps(solver, problem, d, interp, growth);
    *solver.config_mut().as_base_mut().maximum_timestep_growth = growth;
    r
}

/// Set the growth limit of the step `solver` is about to take: none (1) if it spans the whole
/// advance from `t_start` and ends at the stop time `stop`, else the solver's own `growth`.
fn limit_growth<'a, Eqn, S>(solver: &mut S, t_start: f64, stop: f64, growth: f64)
where
    Eqn: diffsol::OdeEquationsImplicit<T = f64> + 'a,
    S: OdeSolverMethod<'a, Eqn>,
{
    let st = solver.state();
    let tol = 1e-12 * stop.abs().max(1.0);
    let spans = (st.t - t_start).abs() <= tol && (st.t + st.h - stop).abs() <= tol;
    *solver.config_mut().as_base_mut().maximum_timestep_growth = if spans { 1.0 } else { growth };
}

/// Relative distance below which a `max_step` segment end is merged with the advance's end
/// (diffsol treats stop times within `100 ε (|t| + |h|)` of the state as reached; 1e-12 leaves
/// a wide margin and lengthens the last segment by a negligible fraction of `max_step`).
const SEGMENT_ROUNDOFF: f64 = 1e-12;

/// After the accepted step to `t` (its row: `parts`, state and inputs): once
/// [`SimulationOptions::interrupt`] is requested, record the step's end in `rows` (unless a
/// grid row holds it) and end the advance.
fn stop_if_interrupted(
    interrupt: Option<&crate::Interrupt>,
    rows: &mut Trajectory,
    t: f64,
    parts: &[&[f64]],
) -> Result<(), SimError> {
    if !interrupt.is_some_and(crate::Interrupt::is_requested) {
        return Ok(());
    }
    if rows.times().last() != Some(&t) {
        rows.push_parts(t, parts);
    }
    Err(SimError::Interrupted { time: t })
}

/// [`drive`]'s stepping loop; `growth` is the solver's own step-growth limit.
fn drive_steps<'a, 'd, M, S>(
    solver: &mut S,
    problem: &'a OdeSolverProblem<DaeEquations<'d, M>>,
    mut d: Drive<'_>,
    interp: &mut M::V,
    growth: f64,
) -> Result<(), SimError>
where
    M: Storage,
    S: OdeSolverMethod<'a, DaeEquations<'d, M>>,
    'd: 'a,
{
    let eqn = problem.eqn();
    let n = d.y.len();
    // A segment that would end within rounding of `t_end` ends at it: the next stop would
    // otherwise lie within diffsol's time roundoff of the state and be refused.
    let segment_end = |t: f64| match d.max_step {
        Some(h) if t + h < d.t_end - SEGMENT_ROUNDOFF * (d.t_end.abs() + h) => t + h,
        _ => d.t_end,
    };
    let mut stop = segment_end(solver.state().t);
    solver
        .set_stop_time(stop)
        .map_err(|e| SimError::InvalidArgument {
            message: format!("cannot stop at t = {stop}: {e}"),
        })?;
    eqn.counters.non_finite.set(None);
    let mut t_prev = solver.state().t;
    let t_start = t_prev;
    loop {
        limit_growth(solver, t_start, stop, growth);
        let reason = match solver.step() {
            Ok(r) => r,
            Err(e) => return Err(step_error(solver, eqn, &d, e)),
        };
        eqn.counters.non_finite.set(None);
        let t = solver.state().t;
        // Reporting grid points passed by this step (the stop time itself is recorded below).
        while let Some(tr) = d.recorder.next_time() {
            if tr > t || tr >= d.t_end - 1e-12 * d.t_end.abs().max(1.0) {
                break;
            }
            solver
                .interpolate_inplace(tr, interp)
                .map_err(|e| SimError::InvalidArgument {
                    message: format!("interpolation at t = {tr} failed: {e}"),
                })?;
            M::read(interp, d.y);
            d.recorder.trajectory.push_parts(tr, &[d.y, d.inputs]);
            d.recorder.next_k += 1;
        }
        M::read(solver.state().y, d.y);
        if let Some(i) = d.y.iter().position(|v| !v.is_finite()) {
            return Err(SimError::NonFiniteResidual {
                time: t,
                equation: format!("variable {}", eqn.dae.variable_name(i)),
                solver_message: "the state became NaN or infinite".into(),
            });
        }
        if d.check_bounds {
            for i in 0..n {
                let (lo, hi, v) = (d.lower[i], d.upper[i], d.y[i]);
                let tol_lo = d.atol + d.rtol * lo.abs();
                let tol_hi = d.atol + d.rtol * hi.abs();
                if v < lo - tol_lo || v > hi + tol_hi {
                    d.recorder.trajectory.push_parts(t, &[d.y, d.inputs]);
                    return Err(SimError::BoundsViolated {
                        time: t,
                        variable: eqn.dae.variable_name(i),
                        value: v,
                        lower: lo,
                        upper: hi,
                    });
                }
            }
        }
        stop_if_interrupted(d.interrupt, &mut d.recorder.trajectory, t, &[d.y, d.inputs])?;
        if let Some(watch) = &mut d.watch {
            let s = &*solver;
            let mut dense = |tau: f64, out: &mut [f64]| {
                s.interpolate_inplace(tau, interp)
                    .map_err(|e| SimError::InvalidArgument {
                        message: format!("interpolation at t = {tau} failed: {e}"),
                    })?;
                M::read(interp, out);
                Ok(())
            };
            let mut step = AcceptedStep {
                t0: t_prev,
                t1: t,
                y: d.y,
                dense: &mut dense,
            };
            if watch(&mut step) {
                d.recorder.trajectory.push_parts(t, &[d.y, d.inputs]);
                return Ok(());
            }
        }
        t_prev = t;
        if let OdeSolverStopReason::TstopReached = reason {
            if stop >= d.t_end {
                break;
            }
            stop = segment_end(stop);
            solver
                .set_stop_time(stop)
                .map_err(|e| SimError::InvalidArgument {
                    message: format!("cannot stop at t = {stop}: {e}"),
                })?;
        }
    }
    d.recorder.trajectory.push_parts(d.t_end, &[d.y, d.inputs]);
    d.recorder.skip_through(d.t_end);
    Ok(())
}

fn step_error<'a, 'd, M, S>(
    solver: &S,
    eqn: &DaeEquations<'d, M>,
    d: &Drive<'_>,
    e: diffsol::error::DiffsolError,
) -> SimError
where
    M: Storage,
    S: OdeSolverMethod<'a, DaeEquations<'d, M>>,
    'd: 'a,
{
    let st = solver.state();
    if let Some((t, row)) = eqn.counters.non_finite.get() {
        return SimError::NonFiniteResidual {
            time: t,
            equation: eqn.dae.equation_name(row),
            solver_message: e.to_string(),
        };
    }
    // The differential state changing fastest relative to its tolerance.
    let n = d.y.len();
    let mut y = vec![0.0; n];
    let mut dy = vec![0.0; n];
    M::read(st.y, &mut y);
    M::read(st.dy, &mut dy);
    let mut worst = (0usize, -1.0f64);
    for i in 0..d.nx.max(1).min(n) {
        let rate = dy[i].abs() / (d.atol + d.rtol * y[i].abs());
        if rate > worst.1 || rate.is_nan() {
            worst = (i, rate);
        }
    }
    SimError::StepFailed {
        time: st.t,
        step_size: st.h,
        variable: eqn.dae.variable_name(worst.0),
        solver_message: e.to_string(),
    }
}

/// Integrates one DAE from a consistent initial state; see the module docs.
pub struct Simulator<'d> {
    dae: &'d dyn SemiExplicitDae,
    structure: Structure,
    engine: Box<dyn Engine + 'd>,
    reinit: Initialiser,
    /// The cheap first attempt at re-initialisation after an input change.
    chord: AlgebraicChord,
    options: SimulationOptions,
    inputs: Vec<f64>,
    /// Scratch: state, and derivative `[f; 0]` at a re-initialisation.
    y: Vec<f64>,
    dy: Vec<f64>,
    /// Scratch: the integrator's `y'` before an input change.
    rate: Vec<f64>,
    /// A one-step restart started from the old `z'` (`y`, `dy` hold its point): the next
    /// advance computes the linearised one if it interpolates.
    rates_pending: bool,
    recorder: Recorder,
    failed: Option<SimError>,
    init_iterations: usize,
    init_residuals: usize,
}

impl<'d> Simulator<'d> {
    /// Initialise `dae` consistently at `t0` (from the guesses `y_guess`, with the differential
    /// states fixed or at steady state as `spec` says, block by block when `blocks` is given)
    /// and prepare the integrator. The initial point is the first row of the trajectory.
    pub fn new(
        dae: &'d dyn SemiExplicitDae,
        t0: f64,
        y_guess: &[f64],
        inputs: &[f64],
        spec: &InitSpec,
        blocks: Option<&[BltBlock]>,
        options: SimulationOptions,
    ) -> Result<Self, SimError> {
        let structure = Structure::of(dae)?;
        let (n, nx, nu) = (structure.n, structure.nx, structure.nu);
        check_options(&options, t0)?;
        if y_guess.len() != n {
            return Err(SimError::InvalidArgument {
                message: format!(
                    "{} initial values given, the model has {n} variables",
                    y_guess.len()
                ),
            });
        }
        check_inputs(dae, inputs, nu)?;
        let mut y = y_guess.to_vec();
        let mut first = Initialiser::new(dae, &structure, spec, blocks, &options.init)?;
        let report = first.solve(dae, t0, &mut y, inputs)?;
        let reinit = Initialiser::new(dae, &structure, &InitSpec::fixed(nx), None, &options.init)?;
        let dense = match options.linear_solver {
            LinearSolverKind::Dense => true,
            LinearSolverKind::Sparse => false,
            LinearSolverKind::Auto => n <= options.dense_limit,
        };
        let engine: Box<dyn Engine + 'd> = if dense {
            let ctx = Default::default();
            let eqn = DaeEquations::<NalgebraMat<f64>>::new(
                dae,
                &structure,
                y.clone(),
                inputs.to_vec(),
                ctx,
            );
            Box::new(DenseEngine::new(eqn, t0, &options)?)
        } else {
            let ctx = Default::default();
            let eqn = DaeEquations::<FaerSparseMat<f64>>::new(
                dae,
                &structure,
                y.clone(),
                inputs.to_vec(),
                ctx,
            );
            Box::new(SparseEngine::new(eqn, t0, &options)?)
        };
        let mut names: Vec<String> = (0..n).map(|i| dae.variable_name(i)).collect();
        names.extend((0..nu).map(|i| dae.input_name(i)));
        let mut recorder = Recorder {
            trajectory: Trajectory::new(names),
            t0,
            interval: options.reporting_interval,
            next_k: 0,
        };
        engine.read_state(&mut y);
        recorder.trajectory.push_parts(t0, &[&y, inputs]);
        recorder.skip_through(t0);
        let mut chord = AlgebraicChord::new(&structure);
        if options.method == Method::Bdf {
            chord.restart_check = Some(RestartCheck {
                unknowns: (nx..n).filter(|&i| dae.in_error_test(i)).collect(),
                limit: RESTART_CONSISTENCY / REINIT_TOLERANCE_FACTOR,
            });
        }
        Ok(Self {
            dae,
            chord,
            structure,
            engine,
            reinit,
            options,
            inputs: inputs.to_vec(),
            y,
            dy: vec![0.0; n],
            rate: vec![0.0; n],
            rates_pending: false,
            recorder,
            failed: None,
            init_iterations: report.iterations,
            init_residuals: report.residual_evaluations,
        })
    }

    /// Current time.
    pub fn time(&self) -> f64 {
        self.engine.time()
    }

    /// Current state `y = [x; z]`.
    pub fn state(&self) -> Vec<f64> {
        let mut y = vec![0.0; self.structure.n];
        self.engine.read_state(&mut y);
        y
    }

    /// [`Simulator::state`] into `out` (length `n`) without allocating, for loops that read
    /// the state at every sample.
    ///
    /// # Panics
    /// If `out.len()` is not the number of variables.
    pub fn state_into(&self, out: &mut [f64]) {
        self.engine.read_state(out);
    }

    /// Current inputs.
    pub fn inputs(&self) -> &[f64] {
        &self.inputs
    }

    /// Integrate to exactly `t_end` and record it (plus the reporting grid on the way). On a
    /// failure the rows up to the failure stay in the trajectory and the simulator refuses to
    /// continue.
    pub fn advance_to(&mut self, t_end: f64) -> Result<(), SimError> {
        self.advance(t_end, None)
    }

    /// [`Simulator::advance_to`], showing `watch` every accepted step (its interval, end state
    /// and dense output, [`AcceptedStep`]): when it says `true` the advance stops at that
    /// step's end (recorded; [`Simulator::time`] is then before `t_end`). The schedule runner
    /// watches the IF conditions and CONTINUE UNTIL this way.
    pub fn advance_watched(
        &mut self,
        t_end: f64,
        watch: &mut dyn FnMut(&mut AcceptedStep<'_>) -> bool,
    ) -> Result<(), SimError> {
        self.advance(t_end, Some(watch))
    }

    fn advance(&mut self, t_end: f64, watch: Option<&mut StepWatch<'_>>) -> Result<(), SimError> {
        if let Some(e) = &self.failed {
            return Err(e.clone());
        }
        let t = self.engine.time();
        if !t_end.is_finite() || t_end < t {
            return Err(SimError::InvalidArgument {
                message: format!("cannot advance from t = {t} to t = {t_end}"),
            });
        }
        if t_end - t <= 1e-14 * t.abs().max(1.0) {
            return Ok(());
        }
        if std::mem::take(&mut self.rates_pending) {
            // The first step after a one-step restart interpolates (grid rows inside the
            // advance, or a watch): it needs the linearised `z'` (`self.y`, `self.dy` still
            // hold the restart point written by `set_inputs`).
            let grid_inside = self
                .recorder
                .next_time()
                .is_some_and(|tr| tr < t_end - 1e-12 * t_end.abs().max(1.0));
            if grid_inside || watch.is_some() {
                self.restart_algebraic_rates();
                self.engine.write_derivative(&self.dy);
            }
        }
        let d = Drive {
            t_end,
            max_step: self.options.max_step,
            max_steps: self.options.max_steps,
            check_bounds: self.options.check_bounds,
            rtol: self.options.rtol,
            atol: self.options.atol,
            lower: &self.structure.lower,
            upper: &self.structure.upper,
            inputs: &self.inputs,
            recorder: &mut self.recorder,
            y: &mut self.y,
            nx: self.structure.nx,
            watch: watch.map(|w| w as &mut StepWatch<'_>),
            interrupt: self.options.interrupt.as_ref(),
        };
        let r = self.engine.advance(d);
        if let Err(e) = &r {
            self.failed = Some(e.clone());
        }
        r
    }

    /// Change the inputs discontinuously at the current time: the differential states stay,
    /// the algebraic variables are re-solved for the new inputs (a chord iteration on the
    /// integrator's last Jacobian, the bounded Newton of [`crate::init`] if that fails), and
    /// the integrator restarts (BDF at order 1). The new consistent point is recorded (a second row at
    /// the same time).
    pub fn set_inputs(&mut self, inputs: &[f64]) -> Result<(), SimError> {
        if let Some(e) = &self.failed {
            return Err(e.clone());
        }
        check_inputs(self.dae, inputs, self.structure.nu)?;
        let t = self.engine.time();
        self.engine.read_state(&mut self.y);
        let engine = &self.engine;
        let chord = self.chord.solve(
            self.dae,
            &self.structure,
            t,
            &mut self.y,
            (inputs, &self.inputs),
            (
                REINIT_TOLERANCE_FACTOR * self.options.rtol,
                REINIT_TOLERANCE_FACTOR * self.options.atol,
            ),
            |out| engine.carried_jacobian(out),
        );
        let (iterations, residuals) = match chord {
            Some(r) => (r.iterations, r.residual_evaluations),
            None => match self.reinit.solve(self.dae, t, &mut self.y, inputs) {
                Ok(r) => (r.iterations, r.residual_evaluations),
                Err(e) => {
                    let e = SimError::Init(e);
                    self.failed = Some(e.clone());
                    return Err(e);
                }
            },
        };
        self.init_iterations += iterations;
        self.init_residuals += residuals;
        // y' at the new consistent point: x' = f (read from y when f copies unknowns), the
        // algebraic part from the differentiated algebraic equations (0 if that is not
        // available).
        let nx = self.structure.nx;
        match self.dae.derivatives_in_state() {
            Some(k) => self.dy[..nx].copy_from_slice(&self.y[k..k + nx]),
            None => self.dae.residual(t, &self.y, inputs, &mut self.dy),
        }
        if self.options.method == Method::Bdf {
            self.restart_algebraic_rates();
        } else {
            // A one-step method's step values do not depend on the algebraic part of its
            // first stage (the algebraic equations fix every stage's `z`); only its error
            // estimate and its dense output inside that step do. It starts from the last `z'`
            // before the move; the linearised one ([`Self::restart_algebraic_rates`]) is
            // computed only if the next advance interpolates ([`Self::advance`];
            // BENCHMARKS.md, "The algebraic rates at a one-step restart").
            self.engine.read_derivative(&mut self.rate);
            self.dy[nx..].copy_from_slice(&self.rate[nx..]);
            self.rates_pending = true;
        }
        self.inputs.copy_from_slice(inputs);
        self.engine.reset(inputs, &self.y, &self.dy);
        self.recorder
            .trajectory
            .push_parts(t, &[&self.y, &self.inputs]);
        Ok(())
    }

    /// `z' = −(∂g/∂z)⁻¹ (∂g/∂x) x'` into `self.dy[nx..]` ([`AlgebraicChord::algebraic_derivative`];
    /// 0 when it is not available).
    fn restart_algebraic_rates(&mut self) {
        if !self.chord.algebraic_derivative(&mut self.dy) {
            let nx = self.structure.nx;
            self.dy[nx..].iter_mut().for_each(|v| *v = 0.0);
        }
    }

    /// Re-solve, after an input change, only the algebraic unknowns downstream of the changed
    /// inputs (when the DAE can evaluate rows on their own, [`SemiExplicitDae::prepare_rows`]);
    /// the others keep the integrator's values bit for bit, i.e. its Newton consistency instead
    /// of 10⁻³ of the tolerances. That consistency is diffsol's root-mean-square convergence
    /// test, which leaves a few unknowns far off at tight tolerances: with BDF, whose restart
    /// cannot absorb that, the whole system is re-solved when one of them is off by more than
    /// [`RESTART_CONSISTENCY`] of the tolerances. Off by default for a bare simulator; the
    /// schedule runner turns it on. Results then differ from whole-system re-solves by up to the
    /// integrator's tolerance (2e-8 relative on a short flash SL-MPC run).
    pub fn set_partial_reinitialisation(&mut self, on: bool) {
        self.chord.partial = on;
    }

    /// Work done so far.
    pub fn statistics(&self) -> Statistics {
        Statistics {
            init_iterations: self.init_iterations,
            init_residual_evaluations: self.init_residuals,
            ..self.engine.statistics()
        }
    }

    /// The rows recorded so far: variables, then inputs.
    pub fn trajectory(&self) -> &Trajectory {
        &self.recorder.trajectory
    }

    pub fn into_trajectory(self) -> Trajectory {
        self.recorder.trajectory
    }

    /// Drop the rows recorded so far (the caller took what it needs), keeping their memory
    /// for the next ones.
    pub fn forget_rows(&mut self) {
        self.recorder.trajectory.clear();
    }
}

fn check_options(o: &SimulationOptions, t0: f64) -> Result<(), SimError> {
    let bad = |m: &str| {
        Err(SimError::InvalidArgument {
            message: m.to_string(),
        })
    };
    if !t0.is_finite() {
        return bad("the start time must be finite");
    }
    if !(o.rtol > 0.0 && o.rtol.is_finite() && o.atol > 0.0 && o.atol.is_finite()) {
        return bad("tolerances must be positive and finite");
    }
    for (name, v) in [
        ("reporting interval", o.reporting_interval),
        ("maximum step", o.max_step),
        ("initial step", o.initial_step),
    ] {
        if let Some(v) = v
            && !(v > 0.0 && v.is_finite())
        {
            return Err(SimError::InvalidArgument {
                message: format!("the {name} must be positive and finite, not {v}"),
            });
        }
    }
    if o.max_steps == 0 {
        return bad("the step budget must be positive");
    }
    Ok(())
}

fn check_inputs(dae: &dyn SemiExplicitDae, u: &[f64], nu: usize) -> Result<(), SimError> {
    if u.len() != nu {
        return Err(SimError::InvalidArgument {
            message: format!("{} inputs given, the model has {nu}", u.len()),
        });
    }
    if let Some(i) = u.iter().position(|v| !v.is_finite()) {
        return Err(SimError::InvalidArgument {
            message: format!("input {} is not finite ({})", dae.input_name(i), u[i]),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    //! The step-growth cap of [`drive`] on advances of one step each (MPC samples).

    use super::*;

    /// `x' = -k x + u`, `0 = z - (2 x + u)`; on a sample with input `u_i` from `x_i`:
    /// `x(t) = u_i/k + (x_i - u_i/k) e^{-k (t - t_i)}`.
    struct Lag;

    const K: f64 = 3.0;
    const SAMPLE: f64 = 0.02;

    /// The lag started at `x = x0` under input `u`, with its algebraic `z = 2 x0 + u`.
    fn lag_at(x0: f64, u: f64, options: SimulationOptions) -> Simulator<'static> {
        let y0 = [x0, 2.0 * x0 + u];
        Simulator::new(&Lag, 0.0, &y0, &[u], &InitSpec::fixed(1), None, options)
            .expect("initialises")
    }

    impl SemiExplicitDae for Lag {
        fn n_differential(&self) -> usize {
            1
        }
        fn n_algebraic(&self) -> usize {
            1
        }
        fn n_inputs(&self) -> usize {
            1
        }
        fn residual(&self, _t: f64, y: &[f64], u: &[f64], out: &mut [f64]) {
            out[0] = -K * y[0] + u[0];
            out[1] = y[1] - (2.0 * y[0] + u[0]);
        }
        fn jacobian_pattern(&self) -> Vec<(usize, usize)> {
            vec![(0, 0), (1, 0), (1, 1)]
        }
        fn jacobian_values(&self, _t: f64, _y: &[f64], _u: &[f64], values: &mut [f64]) {
            values.copy_from_slice(&[-K, -2.0, 1.0]);
        }
    }

    fn input(i: usize) -> f64 {
        1.0 + 0.5 * (0.3 * i as f64).sin()
    }

    /// Run `samples` samples with a move at each; the statistics after the first `warm_up` and
    /// at the end, and the largest error against the analytic solution.
    fn run(method: Method, samples: usize, warm_up: usize) -> (Statistics, Statistics, f64) {
        let options = SimulationOptions {
            method,
            ..SimulationOptions::default()
        };
        let (x0, u0) = (0.2, input(0));
        let mut sim = lag_at(x0, u0, options);
        let (mut x, mut worst, mut warm) = (x0, 0.0f64, Statistics::default());
        for i in 0..samples {
            if i > 0 {
                sim.set_inputs(&[input(i)]).expect("moves");
            }
            let u = input(i);
            sim.advance_to((i + 1) as f64 * SAMPLE).expect("advances");
            x = u / K + (x - u / K) * (-K * SAMPLE).exp();
            let y = sim.state();
            worst = worst
                .max((y[0] - x).abs())
                .max((y[1] - (2.0 * x + u)).abs());
            if i + 1 == warm_up {
                warm = sim.statistics();
            }
        }
        (warm, sim.statistics(), worst)
    }

    /// Once the step size has grown to the sample, ESDIRK3(4) takes one step per sample; the
    /// step that ends at the sample keeps its size, so the convergence-rate estimate survives
    /// from step to step and most of the three implicit stages converge in one Newton
    /// iteration on this linear DAE. Without the cap every step "grows" to two samples, is
    /// clamped back, and the reset estimate costs a second iteration on the first stage.
    #[test]
    fn esdirk_sample_steps_keep_their_newton_rate() {
        let (warm, end, worst) = run(Method::Esdirk34, 200, 50);
        let steps = end.steps - warm.steps;
        let newton = end.newton_iterations - warm.newton_iterations;
        assert_eq!(steps, 150, "one step per sample after the warm-up");
        // 525 with the cap, 616 without (a second iteration on about 60 % of the steps).
        assert!(
            10 * newton <= 36 * steps,
            "{newton} Newton iterations over {steps} steps"
        );
        assert!(
            worst < 1e-5,
            "error {worst:e} against the analytic solution"
        );
    }

    /// `MaxStep` segments that add up to the sample end within rounding of it (0.001 × 20
    /// from t = 1.0 gives 1.0199999999999998 before the stop at 1.02) merge with the advance's
    /// end instead of asking diffsol for a stop within its time roundoff (which it refuses).
    #[test]
    fn max_step_segments_meet_the_sample_end() {
        for method in [Method::Esdirk34, Method::TrBdf2, Method::Bdf] {
            let options = SimulationOptions {
                method,
                max_step: Some(0.001),
                ..SimulationOptions::default()
            };
            let (x0, u) = (0.2, 1.0);
            let mut sim = lag_at(x0, u, options);
            for i in 0..100 {
                let t = (i + 1) as f64 * SAMPLE;
                sim.advance_to(t)
                    .unwrap_or_else(|e| panic!("{method:?}: sample {i} to t = {t}: {e}"));
            }
            let t = 100.0 * SAMPLE;
            let x = u / K + (x0 - u / K) * (-K * t).exp();
            let y = sim.state();
            assert!((y[0] - x).abs() < 1e-6, "{method:?}: {} vs {x}", y[0]);
            // At least 20 steps per sample: the segments bound the step.
            assert!(sim.statistics().steps >= 2000, "{method:?}");
        }
    }

    /// `max_steps` is a budget per advance, not per simulator: 40 samples of 20 steps each
    /// (800 in all) pass a budget of 50, one advance that needs 100 steps does not.
    #[test]
    fn step_budget_is_per_advance() {
        for method in [Method::Esdirk34, Method::Bdf] {
            let options = SimulationOptions {
                method,
                max_step: Some(0.001),
                max_steps: 50,
                ..SimulationOptions::default()
            };
            let mut sim = lag_at(0.2, 1.0, options);
            for i in 0..40 {
                sim.advance_to((i + 1) as f64 * SAMPLE)
                    .unwrap_or_else(|e| panic!("{method:?}: sample {i}: {e}"));
            }
            assert!(sim.statistics().steps >= 800, "{method:?}");
            let t = sim.time();
            let e = sim
                .advance_to(t + 0.1)
                .expect_err("100 steps exceed the budget");
            assert!(
                matches!(e, SimError::StepFailed { .. }) && e.to_string().contains("50"),
                "{method:?}: {e}"
            );
        }
    }

    /// A one-step restart starts from the last `z'` before the move, which the step values
    /// do not depend on but the dense output inside the first step does: with reporting rows
    /// inside the samples the linearised `z'` is computed, and the interpolated rows match the
    /// analytic solution (the old `z'` alone gave 8.8e-4 on `z` for ESDIRK3(4)).
    #[test]
    fn rows_inside_samples_after_moves_match_the_analytic_solution() {
        for method in [Method::Esdirk34, Method::TrBdf2] {
            let options = SimulationOptions {
                method,
                reporting_interval: Some(0.007),
                ..SimulationOptions::default()
            };
            let (x0, u0) = (0.2, input(0));
            let mut sim = lag_at(x0, u0, options);
            let (mut xs, mut worst_x, mut worst_z, mut inside) = (x0, 0.0f64, 0.0f64, 0);
            for i in 0..200 {
                if i > 0 {
                    sim.set_inputs(&[input(i)]).expect("moves");
                }
                let (start, ts) = (sim.trajectory().len(), i as f64 * SAMPLE);
                sim.advance_to(ts + SAMPLE).expect("advances");
                let (u, tr) = (input(i), sim.trajectory());
                for r in start..tr.len() {
                    let (t, row) = (tr.times()[r], tr.row(r));
                    let x = u / K + (xs - u / K) * (-K * (t - ts)).exp();
                    worst_x = worst_x.max((row[0] - x).abs());
                    worst_z = worst_z.max((row[1] - (2.0 * x + u)).abs());
                    inside += usize::from(t < ts + SAMPLE - 1e-12);
                }
                xs = u / K + (xs - u / K) * (-K * SAMPLE).exp();
            }
            assert!(inside > 500, "{method:?}: {inside} rows inside samples");
            // Measured: ESDIRK3(4) x 3.4e-7, z 6.7e-7; TR-BDF2 x 2.2e-6, z 4.4e-6.
            assert!(worst_x < 1e-5, "{method:?}: x error {worst_x:e}");
            assert!(worst_z < 2e-5, "{method:?}: z error {worst_z:e}");
        }
    }

    /// The cap lasts for the step that spans the advance only: after 20 one-step samples a long
    /// advance grows its step again, taking no more than a few steps beyond a run that went to
    /// its end in one advance (the doublings back up from the sample-sized step).
    #[test]
    fn growth_resumes_after_sample_steps() {
        for method in [Method::Esdirk34, Method::Bdf] {
            let sim = || {
                let options = SimulationOptions {
                    method,
                    ..SimulationOptions::default()
                };
                lag_at(0.2, 1.0, options)
            };
            let mut reference = sim();
            reference.advance_to(20.0).expect("advances");
            let mut sampled = sim();
            for i in 0..20 {
                sampled
                    .advance_to((i + 1) as f64 * SAMPLE)
                    .expect("advances");
            }
            let short = sampled.statistics().steps;
            sampled.advance_to(20.0).expect("advances");
            let long = sampled.statistics().steps - short;
            let whole = reference.statistics().steps;
            assert!(
                long <= whole + 12,
                "{method:?}: {long} steps after the samples, {whole} in one advance"
            );
            let (a, b) = (sampled.state(), reference.state());
            assert!((a[0] - b[0]).abs() < 1e-5, "{method:?}: {a:?} vs {b:?}");
        }
    }
}
