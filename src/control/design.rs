//! The design step of `gmpc codegen`: one CONTROLLER of a PROCESS becomes the fixed linear MPC
//! problem the closed loop would solve at the controller's linearisation point.
//!
//! Why here and through the bank: the generated C must control the plant exactly as `gmpc
//! simulate` does, so nothing is rebuilt. The process is initialised and its SCHEDULE run by
//! the runtime with the real [`ControllerBank`] in the loop (other controllers act as they
//! would in simulation); at the target controller's first sample after its ACTIVATE, the
//! bank's own `relinearise_if_due` and `load_problem` (the code of every simulated sample)
//! linearise and discretise at that point, and the run stops there. A controller activated
//! at the start of the schedule is thus linearised at the process's initial point (its
//! INITIAL, e.g. STEADY_STATE), at t = 0.
//!
//! Only fixed-model controllers can be designed: `Linearisation := "at_start"`, or `"named"`
//! with a single LINEARISE result in `Models`. The every-sample (SL-MPC), periodic and
//! multi-model policies change the model while running, and measured DISTURBANCEs change the
//! model's affine term each sample; all are refused with `E430`.

use super::bank::{ControllerBank, cdal_settings};
use super::config::{self, ControllerConfig, Linearisation, SolverKind};
use gmpc_compiler::CompiledProcess;
use gmpc_compiler::dae::DaeSystem;
use gmpc_compiler::expr::VarId;
use gmpc_lang::{Code, Diagnostic};
use gmpc_mpc::MpcProblem;
use gmpc_runtime::{CompiledDae, RunSettings, SampleHook};

/// A CONTROLLER that cannot be turned into a fixed-model (generated) controller.
pub const NOT_FIXED: Code = Code("E430");

/// The message with which the design hook stops the run once it has its point.
const STOP: &str = "design point reached";

/// A controller designed at its linearisation point.
#[derive(Clone, Debug)]
pub struct FixedController {
    /// The controller's configuration (names, bounds, weights, options).
    pub config: ControllerConfig,
    /// The deviation-variable problem of the first sample; `x0`, `u_prev` and `dr` are that
    /// sample's (zero state and input deviations at the linearisation point).
    pub problem: MpcProblem,
    /// The time of the linearisation (the first sample after ACTIVATE).
    pub time: f64,
    /// Kept states (rows of Ad) by full dotted name, and their units.
    pub state_names: Vec<String>,
    /// See `state_names` (empty string: dimensionless).
    pub state_units: Vec<String>,
    /// Units of the manipulated and controlled variables (config order).
    pub input_units: Vec<String>,
    /// See `input_units`.
    pub output_units: Vec<String>,
    /// The linearisation point: kept states, manipulated inputs, controlled outputs.
    pub x_lin: Vec<f64>,
    /// See `x_lin`.
    pub u_lin: Vec<f64>,
    /// See `x_lin`.
    pub y_lin: Vec<f64>,
}

impl FixedController {
    /// The CDAL settings the closed loop would use: the controller's own for `Solver :=
    /// "cdal"`, else the CDAL defaults with the controller's warm-start choice.
    pub fn cdal_settings(&self) -> gmpc_mpc::cdal::Settings {
        match self.config.solver {
            SolverKind::Cdal => cdal_settings(&self.config),
            SolverKind::ActiveSet | SolverKind::Clarabel => gmpc_mpc::cdal::Settings {
                warm_start: self.config.warm_start,
                ..Default::default()
            },
        }
    }
}

/// Designs CONTROLLER `name` of `compiled` (see the module docs). Errors are diagnostics: the
/// configuration's own (E41x), an unknown name, a policy without a fixed model (E430), or a
/// run that fails before the controller's first sample.
pub fn design(compiled: &CompiledProcess, name: &str) -> Result<FixedController, Vec<Diagnostic>> {
    let dae = &compiled.dae;
    let flat = &compiled.procedure.controllers;
    let Some(flat_index) = flat.iter().position(|c| c.name == name) else {
        let names: Vec<&str> = flat.iter().map(|c| c.name.as_str()).collect();
        let d = Diagnostic::error(
            NOT_FIXED,
            dae.span,
            format!("PROCESS {} has no CONTROLLER `{name}`", dae.name),
        );
        return Err(vec![if names.is_empty() {
            d.with_hint("this PROCESS has no CONTROLLER section")
        } else {
            d.with_hint(format!("the controllers are: {}", names.join(", ")))
        }]);
    };
    let (configs, diags) = config::configure(dae, flat);
    if diags.iter().any(Diagnostic::is_error) || configs.len() != flat.len() {
        return Err(diags);
    }
    for d in &diags {
        eprintln!("warning[{}]: {}", d.code.0, d.message);
    }
    fixed_model_policy(&configs[flat_index])?;
    let indexed = configs.into_iter().enumerate().collect();
    let fail = |m: String| vec![Diagnostic::error(NOT_FIXED, dae.span, m)];
    let mut bank = ControllerBank::new(dae, indexed, flat.len()).map_err(fail)?;
    let target = bank
        .controllers
        .iter()
        .position(|c| c.config.name == name)
        .ok_or_else(|| fail(format!("CONTROLLER {name} was not configured")))?;
    let model = CompiledDae::new(dae).map_err(|e| fail(e.to_string()))?;
    let settings = RunSettings::from_procedure(&compiled.procedure)
        .map_err(|e| fail(format!("cannot run PROCESS {}: {e}", dae.name)))?;
    let mut hook = FirstSample {
        bank: &mut bank,
        flat_index: flat_index as u32,
        target,
        armed: false,
        captured: None,
    };
    let outcome = gmpc_runtime::run_with_hook(
        &model,
        &compiled.procedure,
        &settings,
        &mut |_| {},
        Some(&mut hook),
    );
    let armed = hook.armed;
    let captured = hook.captured.take();
    match captured {
        Some(Ok(mut fixed)) => {
            if let Some(w) = &bank.controllers[target].discretisation_warning {
                eprintln!("warning: {w}");
            }
            name_states(dae, &bank.controllers[target].kept_y, &mut fixed);
            Ok(fixed)
        }
        Some(Err(message)) => Err(fail(message)),
        None => {
            let span = compiled.procedure.controllers[flat_index].span;
            Err(vec![match &outcome.error {
                Some(e) => Diagnostic::error(
                    NOT_FIXED,
                    e.span().unwrap_or(span),
                    format!(
                        "the run of PROCESS {} failed at t = {} before CONTROLLER {name}'s first sample: {e}",
                        dae.name, outcome.time
                    ),
                ),
                None if armed => Diagnostic::error(
                    NOT_FIXED,
                    span,
                    format!(
                        "CONTROLLER {name} is ACTIVATEd but the schedule ends (t = {}) before its first sample",
                        outcome.time
                    ),
                ),
                None => Diagnostic::error(
                    NOT_FIXED,
                    span,
                    format!(
                        "CONTROLLER {name} is never ACTIVATEd in the SCHEDULE of PROCESS {}, so it has no linearisation point",
                        dae.name
                    ),
                )
                .with_hint("the controller is linearised at its first sample after ACTIVATE"),
            }])
        }
    }
}

/// Refuses controllers whose model is not fixed: the generated code holds one model.
fn fixed_model_policy(cfg: &ControllerConfig) -> Result<(), Vec<Diagnostic>> {
    let hint = "use OPTIONS Linearisation := \"at_start\" ; (one model, linearised at \
                activation), or Linearisation := \"named\" with one LINEARISE result in Models";
    let refuse = |why: String| {
        Err(vec![
            Diagnostic::error(NOT_FIXED, cfg.span, why).with_hint(hint),
        ])
    };
    match cfg.linearisation {
        Linearisation::AtStart => {}
        Linearisation::EverySample => {
            return refuse(format!(
                "CONTROLLER {} re-linearises at every sample (successive-linearisation MPC, \
                 Linearisation := \"every_sample\", the default); the generated code is for a \
                 fixed model",
                cfg.name
            ));
        }
        Linearisation::Every(n) => {
            return refuse(format!(
                "CONTROLLER {} re-linearises every {n} samples (Linearisation := \"every\"); \
                 the generated code is for a fixed model",
                cfg.name
            ));
        }
        // One named model is a fixed model (the bank's first sample picks it).
        Linearisation::Named if cfg.models.len() == 1 => {}
        Linearisation::Named => {
            return Err(vec![
                Diagnostic::error(
                    NOT_FIXED,
                    cfg.models_span,
                    format!(
                        "CONTROLLER {} switches between {} named models ({}); the generated \
                         code is for a fixed model",
                        cfg.name,
                        cfg.models.len(),
                        cfg.models.join(", ")
                    ),
                )
                .with_hint(
                    "name one LINEARISE result in Models, or use Linearisation := \"at_start\"",
                ),
            ]);
        }
    }
    if !cfg.disturbances.is_empty() {
        return Err(vec![
            Diagnostic::error(
                NOT_FIXED,
                cfg.span,
                format!(
                    "CONTROLLER {} has {}; the generated step has no disturbance input, so \
                     the effect of a measured disturbance on the prediction cannot be expressed",
                    cfg.name,
                    crate::render::plural(
                        cfg.disturbances.len(),
                        "measured DISTURBANCE",
                        "measured DISTURBANCEs"
                    )
                ),
            )
            .with_hint("remove the DISTURBANCE entries to generate a controller for a fixed model"),
        ]);
    }
    Ok(())
}

/// The runtime hook of the design run: the bank, except that the target controller's first
/// sample after its ACTIVATE is designed instead of solved, and stops the run.
struct FirstSample<'b> {
    bank: &'b mut ControllerBank,
    /// The target's index among the FlatControllers (the schedule's numbering).
    flat_index: u32,
    /// The target's index in `bank.controllers`.
    target: usize,
    /// The target was activated: its next sample is the design point.
    armed: bool,
    captured: Option<Result<FixedController, String>>,
}

impl SampleHook for FirstSample<'_> {
    fn activate(&mut self, index: u32, t: f64) -> Result<(), String> {
        let was_inactive = self.bank.controllers[self.target].next_sample().is_none();
        self.bank.activate(index, t)?;
        if index == self.flat_index && was_inactive {
            self.armed = true;
        }
        Ok(())
    }

    fn deactivate(&mut self, index: u32, t: f64) {
        if index == self.flat_index {
            self.armed = false;
        }
        self.bank.deactivate(index, t);
    }

    fn set_target(&mut self, controller: u32, variable: u32, value: f64) -> Result<(), String> {
        self.bank.set_target(controller, variable, value)
    }

    fn next_sample(&self) -> Option<f64> {
        self.bank.next_sample()
    }

    fn linearised(&mut self, task: &str, t: f64, y: &[f64], inputs: &[f64]) -> Result<(), String> {
        self.bank.linearised(task, t, y, inputs)
    }

    /// As `ControllerBank::sample` (controllers in bank order, each seeing the inputs the
    /// ones before it moved), with the target's design sample in place of its solve.
    fn sample(&mut self, t: f64, y: &[f64], inputs: &mut [f64]) -> Result<(), String> {
        let tol = 1e-9 * t.abs().max(1.0);
        for (i, c) in self.bank.controllers.iter_mut().enumerate() {
            let due = c.next_sample().is_some_and(|ts| ts <= t + tol);
            if !due {
                continue;
            }
            if i == self.target && self.armed {
                self.captured = Some(design_at(c, t, y, inputs));
                return Err(STOP.to_string());
            }
            c.sample(t, y, inputs)?;
        }
        Ok(())
    }
}

/// Linearises and loads `c`'s problem at `(t, y, inputs)` with the closed loop's own code
/// (names and units are filled in by [`design`]).
fn design_at(
    c: &mut super::bank::Controller,
    t: f64,
    y: &[f64],
    inputs: &[f64],
) -> Result<FixedController, String> {
    c.relinearise_if_due(t, y, inputs)?;
    c.load_problem(t, y, inputs)?;
    let (Some(fr), Some(problem)) = (c.frozen.as_ref(), c.problem.as_ref()) else {
        return Err(format!(
            "CONTROLLER {}: no model after linearisation",
            c.config.name
        ));
    };
    Ok(FixedController {
        config: c.config.clone(),
        problem: problem.clone(),
        time: t,
        state_names: Vec::new(),
        state_units: Vec::new(),
        input_units: Vec::new(),
        output_units: Vec::new(),
        x_lin: fr.x.clone(),
        u_lin: fr.u.clone(),
        y_lin: fr.y.clone(),
    })
}

/// Full dotted names and units of the kept states (`kept_y`: their indices in `[x; x'; z]`).
fn name_states(dae: &DaeSystem, kept_y: &[usize], fixed: &mut FixedController) {
    let unit = |v: VarId| dae.var(v).unit.clone().unwrap_or_default();
    for &i in kept_y {
        let v = dae.states[i];
        fixed.state_names.push(dae.var(v).name.clone());
        fixed.state_units.push(unit(v));
    }
    let cfg = &fixed.config;
    fixed.input_units = cfg.manipulated.iter().map(|m| unit(m.var)).collect();
    fixed.output_units = cfg.controlled.iter().map(|c| unit(c.var)).collect();
}
