//! The closed loop: one [`ControllerBank`] holds every CONTROLLER of a PROCESS and implements the
//! runtime's [`SampleHook`], so the schedule runner calls it at sample instants.
//!
//! Per sample of an active controller (`mpc.md` §1): read the plant point (full state
//! measurement), re-evaluate the prepared linearisation at (x_k, u_{k−1}) (SL-MPC) or reuse the
//! frozen one (linear MPC, X̂₀ = [x_k − x_c; u_{k−1} − u_c]), discretise in place (Euler) into the
//! solver's [`MpcProblem`], solve warm-started, and return `u_k = u_{k−1} + ΔU₀`; the runner
//! holds it over the sample (zero-order hold) and restarts the integrator at the discontinuity.
//! With `Linearisation := "named"` the frozen model is, at each sample, the nearest of the
//! models taken where their LINEARISE tasks ran ([`models`]).
//!
//! Allocation: after a controller's first sample, a sample allocates nothing (the linearizer,
//! the in-place Euler or [`ZohWorkspace`] discretisation, the problem update, the condensed and CDAL
//! solves and the record, whose buffers come from a pool filled by
//! [`ControllerBank::reserve_samples`]); `tests/control_alloc.rs` counts it. Clarabel builds its
//! problem per solve and allocates.

#![allow(non_snake_case)]

// Explicit paths: the benches and tests include this file by path, where the default child
// module location would differ.
#[path = "bank/euler_check.rs"]
pub mod euler_check;
#[path = "bank/models.rs"]
pub mod models;

use super::config::{ControllerConfig, Discretization, Linearisation, SolverKind};
use faer::Mat;
use gmpc_compiler::dae::DaeSystem;
use gmpc_compiler::expr::Leaf;
use gmpc_compiler::linearize::{
    DaeOutput, LinearModel, LinearizeOptions, Linearizer, StateSelection, guess_point,
};
use gmpc_compiler::tape::SlotKind;
use gmpc_mpc::discretize::ZohWorkspace;
use gmpc_mpc::{MpcProblem, MpcSolver, SolveStatus};
use gmpc_runtime::SampleHook;
use std::path::PathBuf;
use std::time::Instant;

/// Quadratic slack weight of a SOFT output, relative to its ℓ1 penalty (small: it only keeps
/// the QP strictly convex).
const SOFT_QUADRATIC: f64 = 1e-3;

/// One sample's record.
#[derive(Clone, Debug, PartialEq)]
pub struct SampleRecord {
    pub time: f64,
    /// Targets of the controlled variables (config order).
    pub targets: Vec<f64>,
    /// Measured controlled variables at the sample.
    pub outputs: Vec<f64>,
    /// The inputs applied from this sample on (manipulated variables, config order).
    pub moves: Vec<f64>,
    pub status: SolveStatus,
    pub iterations: usize,
    pub solve_time: f64,
    /// Seconds spent linearising, discretising (building the problem), solving.
    pub t_linearise: f64,
    pub t_discretise: f64,
    pub t_solve: f64,
    /// Seconds since the previous sample ended (the integration of one sample, mostly).
    pub t_integrate: f64,
    /// `Linearisation := "named"`: the index (in `Models`) of the model used at this sample.
    pub model: Option<usize>,
}

impl SampleRecord {
    /// An empty record with room for `ny` targets and outputs and `nu` moves.
    fn with_capacity(ny: usize, nu: usize) -> Self {
        Self {
            time: 0.0,
            targets: Vec::with_capacity(ny),
            outputs: Vec::with_capacity(ny),
            moves: Vec::with_capacity(nu),
            status: SolveStatus::Solved,
            iterations: 0,
            solve_time: 0.0,
            t_linearise: 0.0,
            t_discretise: 0.0,
            t_solve: 0.0,
            t_integrate: 0.0,
            model: None,
        }
    }
}

/// The frozen linearisation of linear MPC.
#[derive(Clone)]
pub(crate) struct Frozen {
    pub(crate) x: Vec<f64>,
    pub(crate) u: Vec<f64>,
    d: Vec<f64>,
    pub(crate) y: Vec<f64>,
    A: Mat<f64>,
    B: Mat<f64>,
    C: Mat<f64>,
    xdot: Vec<f64>,
}

/// One controller's live state.
pub struct Controller {
    pub config: ControllerConfig,
    linearizer: Linearizer,
    /// The linearizer's point (slot layout); parameters filled once.
    point: Vec<f64>,
    /// (slot, index in the runtime's `y`) of every slot of x', x, z the plant measures: the
    /// copy into `point` at each sample walks only these, not the parameter slots.
    measured: Vec<(usize, usize)>,
    /// For each input slot: its index in the DAE's inputs.
    input_of_slot: Vec<(usize, usize)>,
    /// Index in `y` of each kept state.
    pub(crate) kept_y: Vec<usize>,
    /// Index in `y` of each controlled variable.
    cv_y: Vec<usize>,
    time_slot: Option<usize>,
    /// Number of differential states of the DAE (the first entries of the runtime's `y`).
    n_states: usize,
    pub(crate) problem: Option<MpcProblem>,
    /// Whether `problem`'s weights were validated (once: they never change).
    validated: bool,
    zoh: Option<ZohWorkspace>,
    /// Scratch: the affine drift f of the ZOH discretisation.
    drift: Vec<f64>,
    solver: Option<Box<dyn MpcSolver>>,
    pub(crate) frozen: Option<Frozen>,
    /// `Linearisation := "named"`: each model's linearisation (once its LINEARISE task ran),
    /// its operating point, and the model in `frozen`.
    named: Vec<Option<Frozen>>,
    model_points: models::ModelPoints,
    model_in_use: Option<usize>,
    active: bool,
    activated_at: f64,
    k: usize,
    samples_since_linearisation: usize,
    /// When the first sample started and the last one ended (`gmpc simulate -v`'s account).
    first_start: Option<Instant>,
    last_end: Option<Instant>,
    pub records: Vec<SampleRecord>,
    /// Empty records with their buffers, taken by the next samples (see `reserve_samples`).
    spare: Vec<SampleRecord>,
    /// Activation and deactivation times.
    pub switches: Vec<(f64, bool)>,
    /// Write the problem of this (global) sample number to this file.
    dump: Option<(usize, PathBuf)>,
    /// Whether the first design's discretisation was checked ([`euler_check`]; once).
    euler_checked: bool,
    /// The first design's Euler discretisation mis-predicts a mode of the plant
    /// ([`euler_check::warning`]); the caller prints it with the run's report.
    pub discretisation_warning: Option<String>,
}

/// Every controller of a PROCESS.
pub struct ControllerBank {
    pub controllers: Vec<Controller>,
    /// Index into `controllers` of each FlatController (None: not configured).
    by_flat: Vec<Option<usize>>,
}

/// Relative tolerance below which a D entry on a structural feed-through path counts as zero.
const FEEDTHROUGH_RTOL: f64 = 1e-9;

/// The first (controlled, manipulated) pair with a genuine feed-through, if any.
///
/// An entry of D off the linearizer's structural `feedthrough` pairs (input, output) is zero by
/// structure: any value there is round-off from the sparse solve for the sensitivities (seen as
/// 2.6e-16 on the flash drum's ∂P/∂stem against a C·B of 2.1). On a structural path, D counts
/// only when it is not negligible against what the move does through the states within one
/// sample, Σ_q |C_iq| |B_qj| Ts.
fn feedthrough(
    m: &LinearModel,
    structural: &[(usize, usize)],
    nmv: usize,
    ts: f64,
) -> Option<(usize, usize)> {
    structural
        .iter()
        .filter(|&&(j, i)| j < nmv && i < m.d.nrows())
        .map(|&(j, i)| (i, j))
        .find(|&(i, j)| {
            let through_states: f64 = (0..m.c.ncols())
                .map(|q| (m.c[(i, q)] * m.b[(q, j)]).abs())
                .sum::<f64>()
                * ts;
            let d = m.d[(i, j)].abs();
            d != 0.0 && d > FEEDTHROUGH_RTOL * through_states
        })
}

impl Controller {
    /// Prepares the linearisation of `config` on `dae` (structure once).
    pub fn new(dae: &DaeSystem, config: ControllerConfig) -> Result<Self, String> {
        let mut inputs: Vec<_> = config.manipulated.iter().map(|m| m.var).collect();
        inputs.extend(config.disturbances.iter().map(|d| d.0));
        let outputs: Vec<_> = config
            .controlled
            .iter()
            .map(|c| DaeOutput::Var(c.var))
            .collect();
        let options = LinearizeOptions {
            states: StateSelection::Observable,
            ..LinearizeOptions::default()
        };
        let (linearizer, layout) = Linearizer::for_dae(dae, &inputs, &outputs, options)
            .map_err(|e| format!("CONTROLLER {}: cannot linearise: {e}", config.name))?;
        let point = guess_point(dae, &layout, 0.0);
        let nx = dae.states.len();
        let mut y_of_slot = vec![usize::MAX; layout.len()];
        for (i, &x) in dae.states.iter().enumerate() {
            if let Some(s) = layout.slot(Leaf::Var(x)) {
                y_of_slot[s.index()] = i;
            }
            if let Some(s) = layout.slot(Leaf::Der(x)) {
                y_of_slot[s.index()] = nx + i;
            }
        }
        for (i, &z) in dae.algebraics.iter().enumerate() {
            if let Some(s) = layout.slot(Leaf::Var(z)) {
                y_of_slot[s.index()] = 2 * nx + i;
            }
        }
        let mut input_of_slot = Vec::new();
        let mut time_slot = None;
        for s in 0..layout.len() {
            let slot = gmpc_compiler::tape::SlotId(s as u32);
            match (layout.kind(slot), layout.leaf(slot)) {
                (SlotKind::Input, Leaf::Var(v)) => {
                    if let Some(i) = dae.inputs.iter().position(|&u| u == v) {
                        input_of_slot.push((s, i));
                    }
                }
                (SlotKind::Time, _) => time_slot = Some(s),
                _ => {}
            }
        }
        let kept_y = linearizer
            .state_subset()
            .kept
            .iter()
            .map(|s| y_of_slot[s.index()])
            .collect();
        let cv_y = config
            .controlled
            .iter()
            .map(|c| {
                layout
                    .slot(Leaf::Var(c.var))
                    .map_or(usize::MAX, |s| y_of_slot[s.index()])
            })
            .collect();
        let n_models = config.models.len();
        Ok(Self {
            config,
            linearizer,
            point,
            measured: y_of_slot
                .iter()
                .enumerate()
                .filter(|&(_, &i)| i != usize::MAX)
                .map(|(s, &i)| (s, i))
                .collect(),
            input_of_slot,
            kept_y,
            cv_y,
            time_slot,
            n_states: nx,
            problem: None,
            validated: false,
            zoh: None,
            drift: Vec::new(),
            solver: None,
            frozen: None,
            named: (0..n_models).map(|_| None).collect(),
            model_points: models::ModelPoints::new(n_models, nx),
            model_in_use: None,
            active: false,
            activated_at: 0.0,
            k: 0,
            samples_since_linearisation: 0,
            first_start: None,
            last_end: None,
            records: Vec::new(),
            spare: Vec::new(),
            switches: Vec::new(),
            dump: None,
            euler_checked: false,
            discretisation_warning: None,
        })
    }

    /// Room for `n` more samples: the records vector and `n` records' buffers, so that
    /// the samples allocate nothing for their records (more samples still work, growing
    /// the records vector geometrically).
    pub fn reserve_samples(&mut self, n: usize) {
        let (ny, nu) = (self.config.controlled.len(), self.config.manipulated.len());
        self.records.reserve(n);
        let missing = n.saturating_sub(self.spare.len());
        self.spare.reserve(missing);
        self.spare
            .extend((0..missing).map(|_| SampleRecord::with_capacity(ny, nu)));
    }

    /// When the first sample started and the last one ended, once it sampled.
    pub fn sample_span(&self) -> Option<(Instant, Instant)> {
        Some((self.first_start?, self.last_end?))
    }

    /// The next sample time of an active controller.
    pub fn next_sample(&self) -> Option<f64> {
        self.active
            .then_some(self.activated_at + self.k as f64 * self.config.sample)
    }

    fn fill_point(&mut self, t: f64, y: &[f64], inputs: &[f64]) {
        for &(s, i) in &self.measured {
            self.point[s] = y[i];
        }
        for &(s, i) in &self.input_of_slot {
            self.point[s] = inputs[i];
        }
        if let Some(s) = self.time_slot {
            self.point[s] = t;
        }
    }

    /// Re-evaluates the linearisation when the policy says so (else keeps the frozen one); a
    /// named-models controller takes the model nearest to the plant state.
    pub(crate) fn relinearise_if_due(
        &mut self,
        t: f64,
        y: &[f64],
        inputs: &[f64],
    ) -> Result<(), String> {
        let cfg = &self.config;
        let relinearise = match cfg.linearisation {
            Linearisation::EverySample => true,
            Linearisation::AtStart => self.frozen.is_none(),
            Linearisation::Every(n) => {
                self.frozen.is_none() || self.samples_since_linearisation >= n
            }
            Linearisation::Named => return self.choose_named_model(t, y),
        };
        if relinearise {
            self.linearise_at(t, y, inputs)?;
            let mut fr = self.frozen.take();
            Self::store_model(
                self.linearizer.model(),
                self.config.manipulated.len(),
                &mut fr,
            );
            self.frozen = fr;
            self.samples_since_linearisation = 0;
        }
        self.samples_since_linearisation += 1;
        Ok(())
    }

    /// The prepared linearisation at the plant point `(t, y, inputs)`, checked for feed-through.
    fn linearise_at(&mut self, t: f64, y: &[f64], inputs: &[f64]) -> Result<(), String> {
        self.fill_point(t, y, inputs);
        let name = &self.config.name;
        self.linearizer
            .at(&self.point)
            .map_err(|e| format!("CONTROLLER {name} at t = {t}: linearisation failed: {e}"))?;
        let nmv = self.config.manipulated.len();
        let m = self.linearizer.model();
        if let Some((i, j)) = feedthrough(m, self.linearizer.feedthrough(), nmv, self.config.sample)
        {
            return Err(format!(
                "CONTROLLER {name}: {} depends directly (algebraically) on {}; the MPC formulation has no feed-through",
                self.config.controlled[i].name, self.config.manipulated[j].name
            ));
        }
        Ok(())
    }

    /// Copies the linear model `m` into `slot` (allocating only when the slot is empty).
    fn store_model(m: &LinearModel, nmv: usize, slot: &mut Option<Frozen>) {
        let fr = slot.get_or_insert_with(|| Frozen {
            x: vec![0.0; m.n_states()],
            u: vec![0.0; nmv],
            d: vec![0.0; m.n_inputs() - nmv],
            y: vec![0.0; m.n_outputs()],
            A: Mat::zeros(m.n_states(), m.n_states()),
            B: Mat::zeros(m.n_states(), m.n_inputs()),
            C: Mat::zeros(m.n_outputs(), m.n_states()),
            xdot: vec![0.0; m.n_states()],
        });
        fr.x.copy_from_slice(&m.x);
        fr.u.copy_from_slice(&m.u[..nmv]);
        fr.d.copy_from_slice(&m.u[nmv..]);
        fr.y.copy_from_slice(&m.y0);
        fr.A.copy_from(&m.a);
        fr.B.copy_from(&m.b);
        fr.C.copy_from(&m.c);
        fr.xdot.copy_from_slice(&m.xdot);
    }

    /// A LINEARISE task named `task` ran at `(t, y, inputs)`: if it is one of this controller's
    /// `Models`, linearise there (with the controller's own inputs and outputs) and keep it.
    pub fn linearised(
        &mut self,
        task: &str,
        t: f64,
        y: &[f64],
        inputs: &[f64],
    ) -> Result<(), String> {
        let Some(m) = self.config.models.iter().position(|n| n == task) else {
            return Ok(());
        };
        self.linearise_at(t, y, inputs)?;
        Self::store_model(
            self.linearizer.model(),
            self.config.manipulated.len(),
            &mut self.named[m],
        );
        self.model_points.set(m, &y[..self.n_states]);
        if self.model_in_use == Some(m) {
            // The model in use was replaced by a later run of its task.
            self.model_in_use = None;
        }
        Ok(())
    }

    /// Puts the named model nearest to the plant state `y[..n_states]` into `frozen`, among
    /// the models whose LINEARISE task has run by now.
    fn choose_named_model(&mut self, t: f64, y: &[f64]) -> Result<(), String> {
        let Some(m) = self.model_points.nearest(&y[..self.n_states]) else {
            return Err(format!(
                "CONTROLLER {} at t = {t}: none of its models ({}) has been linearised yet: a LINEARISE task of one of them must run before the controller's first sample",
                self.config.name,
                self.config.models.join(", ")
            ));
        };
        if self.model_in_use != Some(m) {
            let src = self.named[m]
                .as_ref()
                .expect("a model with a point is linearised");
            match self.frozen.as_mut() {
                Some(fr) if fr.A.nrows() == src.A.nrows() => {
                    fr.x.copy_from_slice(&src.x);
                    fr.u.copy_from_slice(&src.u);
                    fr.d.copy_from_slice(&src.d);
                    fr.y.copy_from_slice(&src.y);
                    fr.A.copy_from(&src.A);
                    fr.B.copy_from(&src.B);
                    fr.C.copy_from(&src.C);
                    fr.xdot.copy_from_slice(&src.xdot);
                }
                _ => self.frozen = Some(src.clone()),
            }
            self.model_in_use = Some(m);
        }
        Ok(())
    }

    /// Writes this sample's problem (Euler in place, or ZOH) into `self.problem`.
    pub(crate) fn load_problem(&mut self, t: f64, y: &[f64], inputs: &[f64]) -> Result<(), String> {
        let nmv = self.config.manipulated.len();
        let cfg = &self.config;
        let fr = self.frozen.as_ref().expect("linearised above");
        let (nx, ny) = (fr.A.nrows(), fr.C.nrows());
        let ts = cfg.sample;
        let problem = self.problem.get_or_insert_with(|| new_problem(cfg, nx, ny));
        // Affine term: x' at the linearisation point plus, for a frozen model, the effect of the
        // measured disturbances' change since then (δd is zero when linearised this sample).
        match cfg.discretisation {
            Discretization::Euler => {
                for i in 0..nx {
                    for j in 0..nx {
                        problem.Ad[(i, j)] = f64::from(u8::from(i == j)) + ts * fr.A[(i, j)];
                    }
                    for j in 0..nmv {
                        problem.Bd[(i, j)] = ts * fr.B[(i, j)];
                    }
                    let mut fi = fr.xdot[i];
                    for (k, &(_, di)) in cfg.disturbances.iter().enumerate() {
                        fi += fr.B[(i, nmv + k)] * (inputs[di] - fr.d[k]);
                    }
                    problem.e[i] = ts * fi;
                }
            }
            Discretization::ZeroOrderHold => {
                let drift = &mut self.drift;
                drift.resize(nx, 0.0);
                for (i, fi) in drift.iter_mut().enumerate() {
                    *fi = fr.xdot[i];
                    for (k, &(_, di)) in cfg.disturbances.iter().enumerate() {
                        *fi += fr.B[(i, nmv + k)] * (inputs[di] - fr.d[k]);
                    }
                }
                let zoh = match &mut self.zoh {
                    Some(z) if z.fits(nx, nmv) => z,
                    slot => slot.insert(ZohWorkspace::new(nx, nmv)),
                };
                let finite = zoh.discretise(fr.A.as_ref(), fr.B.subcols(0, nmv), drift, ts);
                zoh.write(&mut problem.Ad, &mut problem.Bd, &mut problem.e);
                if !finite {
                    return Err(format!(
                        "CONTROLLER {} at t = {t}: the zero-order-hold discretisation is not finite (the linear model has a non-finite entry)",
                        cfg.name
                    ));
                }
            }
        }
        if !self.euler_checked {
            // The first design only: SL-MPC's later models are not checked (no cost per sample).
            self.euler_checked = true;
            if matches!(cfg.discretisation, Discretization::Euler) {
                self.discretisation_warning =
                    euler_check::warning(&cfg.name, t, fr.A.as_ref(), ts, cfg.horizon);
            }
        }
        problem.Cd.copy_from(&fr.C);
        for (i, &yi) in self.kept_y.iter().enumerate() {
            problem.x0[i] = y[yi] - fr.x[i];
        }
        for (j, m) in cfg.manipulated.iter().enumerate() {
            problem.u_prev[j] = inputs[m.input] - fr.u[j];
            problem.u_min[j] = m.lower - fr.u[j];
            problem.u_max[j] = m.upper - fr.u[j];
        }
        for (i, c) in cfg.controlled.iter().enumerate() {
            problem.dr[i] = c.target - fr.y[i];
            problem.y_min[i] = c.lower - fr.y[i];
            problem.y_max[i] = c.upper - fr.y[i];
        }
        // The full check (weights by Cholesky, which allocates) once; later samples change only
        // model and vector data, so a finiteness scan suffices, and the full check runs again
        // to name the field when that scan fails.
        if !self.validated || !finite_data(problem) {
            if let Err(e) = problem.validate() {
                return Err(format!("CONTROLLER {} at t = {t}: {e}", cfg.name));
            }
            self.validated = true;
        }
        Ok(())
    }

    /// One sample at time `t`: writes the new manipulated values into `inputs`.
    pub fn sample(&mut self, t: f64, y: &[f64], inputs: &mut [f64]) -> Result<(), String> {
        let t_integrate = self.last_end.map_or(0.0, |e| e.elapsed().as_secs_f64());
        let start = Instant::now();
        self.first_start.get_or_insert(start);
        self.relinearise_if_due(t, y, inputs)?;
        let t_lin = start.elapsed().as_secs_f64();
        self.load_problem(t, y, inputs)?;
        let cfg = &self.config;
        let nmv = cfg.manipulated.len();
        let problem = self.problem.as_mut().expect("loaded above");
        let t_disc = start.elapsed().as_secs_f64() - t_lin;
        if self.solver.is_none() {
            self.solver = Some(make_solver(cfg, problem)?);
        }
        if let Some((k, dir)) = &self.dump
            && *k == self.records.len()
        {
            let path = dir.join(format!("qp_{}_{k}.json", cfg.name));
            let text = gmpc_mpc::file::problem_to_json(problem).to_string();
            std::fs::write(&path, text)
                .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        }
        let solver = self.solver.as_mut().expect("built above");
        let sol = solver.solve(problem);
        let t_solve = start.elapsed().as_secs_f64() - t_lin - t_disc;
        let ny = cfg.controlled.len();
        let mut record = self
            .spare
            .pop()
            .unwrap_or_else(|| SampleRecord::with_capacity(ny, nmv));
        record.moves.clear();
        for (j, m) in cfg.manipulated.iter().enumerate() {
            let u = inputs[m.input] + sol.du[j];
            inputs[m.input] = u;
            record.moves.push(u);
        }
        record.targets.clear();
        record
            .targets
            .extend(cfg.controlled.iter().map(|c| c.target));
        record.outputs.clear();
        record.outputs.extend(
            self.cv_y
                .iter()
                .map(|&i| if i == usize::MAX { f64::NAN } else { y[i] }),
        );
        record.time = t;
        record.status = sol.status;
        record.iterations = sol.info.iterations;
        record.solve_time = sol.info.solve_time_s;
        record.t_linearise = t_lin;
        record.t_discretise = t_disc;
        record.t_solve = t_solve;
        record.t_integrate = t_integrate;
        record.model = self.model_in_use;
        self.records.push(record);
        self.k += 1;
        self.last_end = Some(Instant::now());
        Ok(())
    }
}

/// The CDAL settings of a `Solver := "cdal"` controller (Tolerance, MaxIterations, WarmStart).
pub(crate) fn cdal_settings(cfg: &ControllerConfig) -> gmpc_mpc::cdal::Settings {
    let mut s = gmpc_mpc::cdal::Settings::default();
    if let Some(tol) = cfg.tolerance {
        s.eps_primal = tol;
        s.eps_dual = tol;
    }
    if let Some(n) = cfg.max_iterations {
        s.max_iter = n;
    }
    s.warm_start = cfg.warm_start;
    s
}

fn make_solver(cfg: &ControllerConfig, p: &MpcProblem) -> Result<Box<dyn MpcSolver>, String> {
    Ok(match cfg.solver {
        SolverKind::Cdal => Box::new(gmpc_mpc::cdal::Cdal::new(p, cdal_settings(cfg))),
        SolverKind::ActiveSet => {
            let mut s = gmpc_mpc::condensed::Settings {
                cold_start: !cfg.warm_start,
                ..Default::default()
            };
            if let Some(n) = cfg.max_iterations {
                s.active_set.max_iterations = n;
            }
            Box::new(
                gmpc_mpc::condensed::CondensedSolver::new(p, s)
                    .map_err(|e| format!("CONTROLLER {}: {e}", cfg.name))?,
            )
        }
        SolverKind::Clarabel => {
            let mut s = gmpc_mpc::clarabel::ClarabelSettings::default();
            if let Some(tol) = cfg.tolerance {
                s.tolerance = tol;
            }
            if let Some(n) = cfg.max_iterations {
                s.max_iter = n as u32;
            }
            Box::new(gmpc_mpc::clarabel::ClarabelMpc::new(p, s))
        }
    })
}

impl ControllerBank {
    /// Builds every configured controller; `n_flat` is the number of FlatControllers and
    /// `flat_index` maps each config to its FlatController index.
    pub fn new(
        dae: &DaeSystem,
        configs: Vec<(usize, ControllerConfig)>,
        n_flat: usize,
    ) -> Result<Self, String> {
        let mut by_flat = vec![None; n_flat];
        let mut controllers = Vec::new();
        for (flat, cfg) in configs {
            by_flat[flat] = Some(controllers.len());
            controllers.push(Controller::new(dae, cfg)?);
        }
        Ok(Self {
            controllers,
            by_flat,
        })
    }

    /// When the first sample of any controller started and the last one ended.
    pub fn sample_span(&self) -> Option<(Instant, Instant)> {
        let spans = self.controllers.iter().filter_map(Controller::sample_span);
        spans.reduce(|(a0, a1), (b0, b1)| (a0.min(b0), a1.max(b1)))
    }

    /// [`Controller::reserve_samples`] for every controller.
    pub fn reserve_samples(&mut self, n: usize) {
        for c in &mut self.controllers {
            c.reserve_samples(n);
        }
    }

    /// Write every controller's problem of its sample `k` (0-based) to
    /// `dir/qp_<controller>_<k>.json`.
    pub fn dump_qp(&mut self, k: usize, dir: PathBuf) {
        for c in &mut self.controllers {
            c.dump = Some((k, dir.clone()));
        }
    }

    fn get(&mut self, index: u32) -> Result<&mut Controller, String> {
        match self.by_flat.get(index as usize).copied().flatten() {
            Some(i) => Ok(&mut self.controllers[i]),
            None => Err(format!("controller #{index} is not configured")),
        }
    }
}

impl SampleHook for ControllerBank {
    fn activate(&mut self, index: u32, t: f64) -> Result<(), String> {
        let c = self.get(index)?;
        if !c.active {
            c.active = true;
            c.activated_at = t;
            c.k = 0;
            c.last_end = None;
            c.switches.push((t, true));
            if c.config.linearisation != Linearisation::EverySample {
                c.frozen = None;
                c.model_in_use = None;
            }
            if let Some(s) = c.solver.as_mut() {
                s.reset_warm_start();
            }
        }
        Ok(())
    }

    fn deactivate(&mut self, index: u32, t: f64) {
        if let Ok(c) = self.get(index)
            && c.active
        {
            c.active = false;
            c.switches.push((t, false));
        }
    }

    fn set_target(&mut self, controller: u32, variable: u32, value: f64) -> Result<(), String> {
        let c = self.get(controller)?;
        match c
            .config
            .controlled
            .iter_mut()
            .find(|cv| cv.flat_index == variable)
        {
            Some(cv) => {
                cv.target = value;
                Ok(())
            }
            None => Err(format!(
                "CONTROLLER {}: no TARGET at variable #{variable}",
                c.config.name
            )),
        }
    }

    fn next_sample(&self) -> Option<f64> {
        self.controllers
            .iter()
            .filter_map(Controller::next_sample)
            .min_by(f64::total_cmp)
    }

    fn linearised(&mut self, task: &str, t: f64, y: &[f64], inputs: &[f64]) -> Result<(), String> {
        for c in &mut self.controllers {
            c.linearised(task, t, y, inputs)?;
        }
        Ok(())
    }

    fn sample(&mut self, t: f64, y: &[f64], inputs: &mut [f64]) -> Result<(), String> {
        let tol = 1e-9 * t.abs().max(1.0);
        for c in &mut self.controllers {
            if let Some(ts) = c.next_sample()
                && ts <= t + tol
            {
                c.sample(t, y, inputs)?;
            }
        }
        Ok(())
    }
}

/// The problem buffers of `cfg` for a model with `nx` kept states and `ny` outputs.
fn new_problem(cfg: &ControllerConfig, nx: usize, ny: usize) -> MpcProblem {
    let nmv = cfg.manipulated.len();
    MpcProblem {
        Ad: Mat::zeros(nx, nx),
        Bd: Mat::zeros(nx, nmv),
        Cd: Mat::zeros(ny, nx),
        e: vec![0.0; nx],
        horizon: cfg.horizon,
        Wy: Mat::from_fn(ny, ny, |i, j| {
            if i == j {
                cfg.controlled[i].weight
            } else {
                0.0
            }
        }),
        Wdu: Mat::from_fn(nmv, nmv, |i, j| {
            if i == j {
                cfg.manipulated[i].move_weight
            } else {
                0.0
            }
        }),
        x0: vec![0.0; nx],
        u_prev: vec![0.0; nmv],
        dr: vec![0.0; ny],
        du_min: cfg.manipulated.iter().map(|m| -m.rate).collect(),
        du_max: cfg.manipulated.iter().map(|m| m.rate).collect(),
        u_min: vec![0.0; nmv],
        u_max: vec![0.0; nmv],
        y_min: vec![0.0; ny],
        y_max: vec![0.0; ny],
        control_horizon: cfg.control,
        soft: cfg.controlled.iter().any(|c| c.soft.is_some()).then(|| {
            let l1: Vec<f64> = cfg
                .controlled
                .iter()
                .map(|c| c.soft.unwrap_or(0.0))
                .collect();
            let quadratic = l1.iter().map(|w| SOFT_QUADRATIC * w).collect();
            gmpc_mpc::problem::soft::SoftOutputs { l1, quadratic }
        }),
    }
}

/// Whether every model and vector entry the loop writes is finite (bounds may be infinite but
/// not NaN): the part of [`MpcProblem::validate`] that can change between samples.
fn finite_data(p: &MpcProblem) -> bool {
    let finite_mat =
        |m: &Mat<f64>| (0..m.ncols()).all(|j| (0..m.nrows()).all(|i| m[(i, j)].is_finite()));
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    let ordered = |lo: &[f64], hi: &[f64]| lo.iter().zip(hi).all(|(l, h)| l <= h);
    finite_mat(&p.Ad)
        && finite_mat(&p.Bd)
        && finite_mat(&p.Cd)
        && finite(&p.e)
        && finite(&p.x0)
        && finite(&p.u_prev)
        && finite(&p.dr)
        && ordered(&p.u_min, &p.u_max)
        && ordered(&p.y_min, &p.y_max)
}
