//! Runs a compiled PROCESS: consistent initial values, then its SCHEDULE (or the default
//! `CONTINUE FOR EndTime`), recording one results table.
//!
//! Why a runner of its own: the [`Simulator`] integrates between stop times and takes input
//! changes; the schedule adds what needs the model's expressions — RESET values with `OLD()`,
//! CONTINUE UNTIL conditions, the IF equations' switches — and event location, which needs to
//! look *past* the root. While a CONTINUE UNTIL runs or the model has IF conditions on
//! variables, the runner integrates one monitoring interval at a time (up to the next
//! reporting point; never across a controller sample), checking the live IF comparisons and
//! the condition after every accepted integrator step ([`Simulator::advance_watched`]): at the
//! step's end, and inside it on the integrator's dense output for the switching functions
//! within reach of zero ([`crate::events::StepScan`]), so that a crossing and re-crossing
//! within one step is seen too. When one turns in `(t_s, t_p]` (`t_s` the last step end
//! before it, `t_p` the first point found past it), the rows after the interval's start are
//! dropped and the crossing is located ([`crate::events::locate`]: Illinois regula falsi on
//! the switching function `a - b`, bisection on the truth value for an AND/OR/NOT condition),
//! each trial a short probe integration from the last point known to be before the root with
//! the inputs held. The run continues from the root with a fresh integrator; the reporting grid
//! stays anchored at the start time (after an off-grid event the monitoring intervals end on
//! the grid, or, without monitoring, the first interval is integrated separately so the grid
//! rows fall on `t0 + k·h`).
//!
//! # IF equations
//! The IF branches are locked during integration ([`CompiledDae::lock_modes`]; the modes start
//! from the branches the initialisation selected): residual and Jacobian stay smooth, the
//! locked branch is extrapolated past its switch. At a located crossing the runner records the
//! point before the switch, flips the modes and re-initialises the algebraic variables with the
//! differential states held (as after a RESET), iterating while the new branches flip further
//! comparisons; the point after the switch is a second row at the same time, and integration
//! continues with a fresh history. A RESET or a controller move that changes a comparison
//! switches its branch at once the same way. A condition that switches back immediately
//! ([`crate::events::CHATTER_SWITCHES`] switches within a millionth of the reporting interval,
//! or no consistent branch at one instant) stops the run with [`RunError::Chattering`].
//! A crossing pair inside one step is found when the switching function's rate inside the
//! step stays within twice the largest rate seen at the step's ends or earlier in the interval
//! ([`crate::events::StepScan`] says what can still be missed, e.g. a fast `SIN(w*TIME)`
//! sampled at its extrema only): set `MaxStep` below the shortest time a branch is held to be
//! sure.
//!
//! # Controllers
//! With an active controller the monitoring intervals end at every sample instant, where the
//! hook's moves are applied: a bracket therefore never contains a sample, and the probes of a
//! CONTINUE UNTIL see the zero-order-hold input of the interval that holds the root.
//!
//! # SOLUTIONPARAMETERS and their defaults
//! - `RelTol` 1e-6, `AbsTol` 1e-8;
//! - `Solver` `"bdf"` (also `"trbdf2"`, `"esdirk34"`);
//! - `EndTime` 100: the run's length without a SCHEDULE, and the bound of every CONTINUE UNTIL;
//! - `ReportingInterval` `EndTime / 100`: results every this much time from the start, besides
//!   every schedule event: the start, the end of every CONTINUE, a RESET, an IF switch, a
//!   CONTINUE UNTIL root (the instants of a discontinuity have two rows, before and after).
//!   A controller sample is not an event: a sample on the grid (`t0 + k·h` within a relative
//!   1e-12) has the two rows of a discontinuity, the point before the move and the consistent
//!   point after it; a sample off the grid has none, unless its move switches IF branches; a
//!   sample at the start of a task (the first after ACTIVATE, one after a RESET) is at an
//!   instant already recorded and keeps its row after the move. To see every sample, set
//!   `ReportingInterval` to the sample time (or a divisor of it). The controller columns of a
//!   row are those of the last sample at or before its time either way;
//! - `MaxStep` unlimited; `OutputFile` is a default for the caller; `UnitCheck` is the compiler's.
//! - `HoistParameterEquations` `TRUE`: the parameter-only equations are solved once before
//!   the run and fixed (read by [`crate::hoist_for_run`], applied by the caller; `FALSE`: not).
//!
//! LINEARISE linearises at the current point and writes its FILE ([`crate::linearise`]).
//! ACTIVATE, DEACTIVATE and RESETs of controller targets need a [`SampleHook`]; without one, a
//! schedule that uses them is refused before the run starts, naming the task.

use gmpc_compiler::expr::{CmpOp, CondId, ExprId, Node};
use gmpc_compiler::flat::{FlatTask, FlatVar, Procedure, ResetSpec, ResetTarget, SolutionValue};
use gmpc_lang::Span;

use crate::SimError;
use crate::compiled::{CompiledDae, InitialSystem};
use crate::dae::SemiExplicitDae;
use crate::events::{ModeWatch, StepScan, add_statistics};
use crate::hook::SampleHook;
use crate::init::{InitSpec, initialise};
use crate::simulate::{Method, SimulationOptions, Simulator, Statistics};

#[path = "stepping.rs"]
mod stepping;
use crate::trajectory::Trajectory;

/// `EndTime` when SOLUTIONPARAMETERS does not give it.
pub const DEFAULT_END_TIME: f64 = 100.0;
/// Reporting points per `EndTime` when `ReportingInterval` is not given.
pub const DEFAULT_REPORTS_PER_END_TIME: f64 = 100.0;
/// The most reporting-grid rows a run may plan (`(t_end - t0) / ReportingInterval`): the rows
/// are held in memory, and a horizon like `CONTINUE FOR 1E300` or an interval like `1E-300`
/// would otherwise exhaust it (or never advance, the interval being below the float
/// resolution of `t`) instead of being refused before the work.
pub const MAX_RUN_ROWS: f64 = 1e8;

/// Settings of one run, from SOLUTIONPARAMETERS with the defaults of the module docs.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSettings {
    /// Integrator options (tolerances, method, maximum step; the reporting grid is the runner's).
    pub simulation: SimulationOptions,
    pub end_time: f64,
    pub reporting_interval: f64,
    /// `OutputFile`, if given.
    pub output_file: Option<String>,
}

impl RunSettings {
    /// Read SOLUTIONPARAMETERS.
    pub fn from_procedure(procedure: &Procedure) -> Result<Self, RunError> {
        // Runs with controllers integrate with ESDIRK3(4) unless `Solver` says otherwise: at
        // every sample the inputs jump and the integrator restarts; BDF restarts at order 1 and
        // needs ~24 steps per 0.02 s sample of the flash SL-MPC, ESDIRK (a one-step method that
        // keeps its step size) ~1 (BENCHMARKS.md, "Flash flowsheet: the 300 s MPC runs").
        // TR-BDF2 (order 2, two implicit stages instead of three) costs ~20 % less per flash
        // sample, but against tight references it is as accurate on the flash only (both
        // within 2.5e-7 of the column scale there, about the references' own agreement) and
        // less accurate on the CSTR and AFTI-16 loops (column-wise errors 2-10x larger, with
        // 3-4x more steps at their tight tolerances; BENCHMARKS.md, "Integrator for runs with
        // controllers: ESDIRK3(4) or TR-BDF2"): it stays an opt-in, `Solver := "trbdf2"`.
        let mut simulation = SimulationOptions {
            method: if procedure.controllers.is_empty() {
                Method::Bdf
            } else {
                Method::Esdirk34
            },
            ..SimulationOptions::default()
        };
        let mut end_time = DEFAULT_END_TIME;
        let mut interval = None;
        let mut output_file = None;
        for p in &procedure.solution_parameters {
            let bad = |why: &str| RunError::Settings {
                message: format!("SOLUTIONPARAMETERS {}: {why}", p.key),
                span: p.span,
            };
            let positive = || match p.value {
                SolutionValue::Number(v) if v > 0.0 && v.is_finite() => Ok(v),
                _ => Err(bad("expected a positive number")),
            };
            match p.key {
                "RelTol" => simulation.rtol = positive()?,
                "AbsTol" => simulation.atol = positive()?,
                "MaxStep" => simulation.max_step = Some(positive()?),
                "EndTime" => end_time = positive()?,
                "ReportingInterval" => interval = Some((positive()?, p.span)),
                "Solver" => {
                    let SolutionValue::Text(name) = &p.value else {
                        return Err(bad("expected a solver name in quotes"));
                    };
                    simulation.method = match name.to_ascii_lowercase().as_str() {
                        "bdf" => Method::Bdf,
                        "trbdf2" | "tr-bdf2" => Method::TrBdf2,
                        "esdirk34" | "esdirk" => Method::Esdirk34,
                        _ => {
                            return Err(bad(&format!(
                                "unknown solver \"{name}\" (expected \"bdf\", \"trbdf2\" or \"esdirk34\")"
                            )));
                        }
                    };
                }
                "OutputFile" => match &p.value {
                    SolutionValue::Text(f) => output_file = Some(f.clone()),
                    SolutionValue::Number(_) => return Err(bad("expected a file name in quotes")),
                },
                _ => {}
            }
        }
        simulation.reporting_interval = None;
        let settings = Self {
            simulation,
            end_time,
            reporting_interval: interval.map_or(end_time / DEFAULT_REPORTS_PER_END_TIME, |i| i.0),
            output_file,
        };
        if let Some((h, span)) = interval {
            settings.check_interval(procedure, h, span)?;
        }
        Ok(settings)
    }

    /// [`RunError::TooManyRows`] when the given `ReportingInterval` `h` makes more than
    /// [`MAX_RUN_ROWS`] rows over the schedule ([`planned_end`]), before any work (the
    /// simulator would otherwise start by stepping through the grid points near `t0` one by
    /// one). A CONTINUE FOR too long for the default interval is refused at its task.
    fn check_interval(&self, procedure: &Procedure, h: f64, span: Span) -> Result<(), RunError> {
        let until = planned_end(procedure, self);
        let rows = until / h;
        if rows <= MAX_RUN_ROWS {
            return Ok(());
        }
        Err(RunError::TooManyRows {
            task: "the schedule",
            until,
            interval: h,
            rows,
            span,
        })
    }
}

/// Why a run stopped early.
#[derive(Debug, Clone, PartialEq)]
pub enum RunError {
    /// A SOLUTIONPARAMETERS value is invalid.
    Settings { message: String, span: Span },
    /// The schedule uses a task this runner does not execute yet.
    Unsupported {
        task: &'static str,
        span: Span,
        hint: &'static str,
    },
    /// The model cannot be evaluated (compilation of its tapes failed).
    Model(SimError),
    /// Initialisation, integration or a re-initialisation failed during `task`.
    Simulation {
        error: Box<SimError>,
        /// The schedule task running when it failed (`None`: the initialisation).
        task: Option<Span>,
    },
    /// A CONTINUE UNTIL whose condition never became true before `EndTime`.
    UntilNeverTriggered {
        condition: String,
        end_time: f64,
        span: Span,
    },
    /// A RESET changes a variable that is not ASSIGNed.
    ResetNotInput { variable: String, span: Span },
    /// A RESET gives an input a value outside its LOWER/UPPER bounds (or NaN).
    ResetOutOfBounds {
        variable: String,
        value: f64,
        lower: f64,
        upper: f64,
        time: f64,
        span: Span,
    },
    /// A CONTINUE FOR with a negative or non-finite duration.
    BadDuration { duration: f64, span: Span },
    /// A task whose reporting grid up to `until` would have more than [`MAX_RUN_ROWS`] rows.
    TooManyRows {
        task: &'static str,
        until: f64,
        interval: f64,
        rows: f64,
        span: Span,
    },
    /// A CONTROLLER could not act (activation, a sample, a TARGET reset).
    Controller { message: String, span: Span },
    /// A LINEARISE task failed (its `E3xx` code leads the message).
    Linearise {
        name: String,
        failure: crate::linearise::LineariseFailure,
        span: Span,
    },
    /// IF conditions that switch straight back after their switch: `switches` switches within
    /// `window` up to `time`, or (`switches` re-initialisations, `window` 0) no consistent
    /// branch at the instant `time`. `span` is the task that was running.
    Chattering {
        condition: String,
        time: f64,
        switches: usize,
        window: f64,
        span: Span,
    },
}

impl RunError {
    /// The source statement the error is about, if any.
    pub fn span(&self) -> Option<Span> {
        match self {
            RunError::Settings { span, .. }
            | RunError::Unsupported { span, .. }
            | RunError::UntilNeverTriggered { span, .. }
            | RunError::ResetNotInput { span, .. }
            | RunError::ResetOutOfBounds { span, .. }
            | RunError::BadDuration { span, .. }
            | RunError::TooManyRows { span, .. }
            | RunError::Controller { span, .. }
            | RunError::Linearise { span, .. }
            | RunError::Chattering { span, .. } => Some(*span),
            RunError::Simulation { task, .. } => *task,
            RunError::Model(_) => None,
        }
    }

    /// The time the run stopped at when it was interrupted ([`crate::Interrupt`]).
    pub fn interrupted_at(&self) -> Option<f64> {
        match self {
            RunError::Simulation { error, .. } => match **error {
                SimError::Interrupted { time } => Some(time),
                _ => None,
            },
            _ => None,
        }
    }

    /// A hint for the user, if there is one beyond the message.
    pub fn hint(&self) -> Option<&'static str> {
        match self {
            RunError::Unsupported { hint, .. } => Some(hint),
            RunError::UntilNeverTriggered { .. } => Some(
                "raise EndTime in SOLUTIONPARAMETERS if the condition is reached later, or check the condition",
            ),
            RunError::ResetNotInput { .. } => Some("only ASSIGNed variables can be RESET"),
            RunError::ResetOutOfBounds { .. } => Some(
                "RESET a value within the bounds, or widen the variable's LOWER/UPPER bounds if the value is physical",
            ),
            RunError::TooManyRows { .. } => Some(
                "raise ReportingInterval in SOLUTIONPARAMETERS, or shorten the CONTINUE (EndTime bounds a CONTINUE UNTIL)",
            ),
            RunError::Chattering { .. } => Some(
                "the branch taken after the switch drives its condition straight back (e.g. a relay without hysteresis); add hysteresis (a state or input that remembers the branch), a continuous transition between the branches, or reformulate the IF",
            ),
            _ => None,
        }
    }
}

impl std::fmt::Display for RunError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RunError::Settings { message, .. } => write!(f, "{message}"),
            RunError::Unsupported { task, .. } => {
                write!(f, "{task} is not supported by `gmpc simulate` yet")
            }
            RunError::Model(e) => write!(f, "{e}"),
            RunError::Simulation { error, .. } => write!(f, "{error}"),
            RunError::UntilNeverTriggered {
                condition,
                end_time,
                ..
            } => write!(
                f,
                "CONTINUE UNTIL {condition}: the condition did not become true before EndTime = {end_time}"
            ),
            RunError::ResetNotInput { variable, .. } => {
                write!(f, "RESET of {variable}, which is not ASSIGNed")
            }
            RunError::ResetOutOfBounds {
                variable,
                value,
                lower,
                upper,
                time,
                ..
            } => write!(
                f,
                "RESET sets {variable} = {value} at t = {time}, outside its bounds [{lower}, {upper}]"
            ),
            RunError::Controller { message, .. } => write!(f, "{message}"),
            RunError::Linearise { name, failure, .. } => {
                write!(
                    f,
                    "LINEARISE {name}: {}: {}",
                    failure.code.0, failure.message
                )?;
                match &failure.hint {
                    Some(h) => write!(f, " ({h})"),
                    None => Ok(()),
                }
            }
            RunError::Chattering {
                condition,
                time,
                switches,
                window,
                ..
            } => {
                if *window > 0.0 {
                    write!(
                        f,
                        "IF {condition} chatters: {switches} switches within {window:e} up to t = {time}"
                    )
                } else {
                    write!(
                        f,
                        "IF {condition} has no consistent branch at t = {time}: the branches switch back and forth at that instant ({switches} re-initialisations)"
                    )
                }
            }
            RunError::BadDuration { duration, .. } => {
                write!(
                    f,
                    "CONTINUE FOR {duration}: the duration must be finite and not negative"
                )
            }
            RunError::TooManyRows {
                task,
                until,
                interval,
                rows,
                ..
            } => write!(
                f,
                "{task} to t = {} with ReportingInterval = {} would record {rows:.3e} rows, more than the {MAX_RUN_ROWS:.0e} a run keeps",
                short(*until),
                short(*interval)
            ),
        }
    }
}

impl std::error::Error for RunError {}

/// `v` as written in a model for ordinary magnitudes, in exponent form beyond them (`{}` of
/// `1e300` is 301 digits).
fn short(v: f64) -> String {
    if v == 0.0 || (1e-4..1e7).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// What the runner reports while it works.
pub enum RunEvent<'m> {
    /// Integration reached this time.
    Progress(f64),
    /// A MESSAGE task at this time.
    Message(f64, &'m str),
}

/// The result of a run: every row recorded (also on failure) and the work done.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    /// Columns: every variable of `y` (x, $x, z), then the inputs.
    pub trajectory: Trajectory,
    pub statistics: Statistics,
    /// The time reached.
    pub time: f64,
    /// Whether a STOP task ended the run.
    pub stopped: bool,
    /// Located switches of IF equations (each an event row pair in the trajectory).
    pub switches: usize,
    pub error: Option<RunError>,
}

/// [`RunError::ResetOutOfBounds`] when the RESET value `v` of `var` at time `t` lies outside
/// `[lower, upper]` beyond rounding (a relative 1e-12, so that `OLD(x) + 0.1` steps landing on
/// a bound pass); NaN is always outside.
fn within_bounds(var: &FlatVar, v: f64, t: f64, span: Span) -> Result<(), RunError> {
    let slack = |b: f64| 1e-12 * b.abs().max(1.0);
    if v.is_nan() || v < var.lower - slack(var.lower) || v > var.upper + slack(var.upper) {
        return Err(RunError::ResetOutOfBounds {
            variable: var.name.clone(),
            value: v,
            lower: var.lower,
            upper: var.upper,
            time: t,
            span,
        });
    }
    Ok(())
}

/// The planned end of the run for progress display (`EndTime` where a CONTINUE UNTIL is).
pub fn planned_end(procedure: &Procedure, settings: &RunSettings) -> f64 {
    fn walk(t: &FlatTask, now: f64, bound: f64) -> f64 {
        match t {
            FlatTask::Sequence(ts) => ts.iter().fold(now, |acc, t| walk(t, acc, bound)),
            FlatTask::ContinueFor(d, _) => now + d.max(0.0),
            FlatTask::ContinueUntil(..) => bound.max(now),
            _ => now,
        }
    }
    match &procedure.schedule {
        None => settings.end_time,
        Some(t) => walk(t, 0.0, settings.end_time),
    }
}

/// Refuse the tasks this runner does not execute, before any work is done.
fn check_supported(task: &FlatTask, controllers: bool) -> Result<(), RunError> {
    match task {
        FlatTask::Sequence(ts) => ts.iter().try_for_each(|t| check_supported(t, controllers)),
        FlatTask::Activate(..) | FlatTask::Deactivate(..) if controllers => Ok(()),
        FlatTask::Reset(..) if controllers => Ok(()),
        FlatTask::Activate(_, span) => Err(RunError::Unsupported {
            task: "ACTIVATE of a CONTROLLER",
            span: *span,
            hint: "closed-loop CONTROLLER runs are issue 9; remove ACTIVATE/DEACTIVATE to simulate open loop",
        }),
        FlatTask::Deactivate(_, span) => Err(RunError::Unsupported {
            task: "DEACTIVATE of a CONTROLLER",
            span: *span,
            hint: "closed-loop CONTROLLER runs are issue 9; remove ACTIVATE/DEACTIVATE to simulate open loop",
        }),
        FlatTask::Reset(specs, span) => {
            if specs
                .iter()
                .any(|s| matches!(s.target, ResetTarget::ControllerTarget { .. }))
            {
                Err(RunError::Unsupported {
                    task: "RESET of a controller TARGET",
                    span: *span,
                    hint: "controller set points are issue 9; remove the RESET to simulate open loop",
                })
            } else {
                Ok(())
            }
        }
        _ => Ok(()),
    }
}

/// Run `procedure` on `model`: initialise, execute the schedule, return every row recorded.
pub fn run(
    model: &CompiledDae<'_>,
    procedure: &Procedure,
    settings: &RunSettings,
    observer: &mut dyn FnMut(RunEvent<'_>),
) -> RunOutcome {
    run_with_hook(model, procedure, settings, observer, None)
}

/// [`run`] with a controller bank: ACTIVATE/DEACTIVATE and RESETs of controller TARGETs go to
/// `hook`, and every CONTINUE FOR stops at the hook's sample instants to apply its moves.
pub fn run_with_hook<'m>(
    model: &'m CompiledDae<'_>,
    procedure: &Procedure,
    settings: &'m RunSettings,
    observer: &mut dyn FnMut(RunEvent<'_>),
    hook: Option<&'m mut dyn SampleHook>,
) -> RunOutcome {
    let mut names: Vec<String> = (0..model.n_differential() + model.n_algebraic())
        .map(|i| model.variable_name(i))
        .collect();
    names.extend((0..model.n_inputs()).map(|i| model.input_name(i)));
    let mut outcome = RunOutcome {
        trajectory: Trajectory::new(names),
        statistics: Statistics::default(),
        time: 0.0,
        stopped: false,
        switches: 0,
        error: None,
    };
    let default_task = FlatTask::ContinueFor(settings.end_time, model.system().span);
    let task = procedure.schedule.as_ref().unwrap_or(&default_task);
    if let Err(e) = check_supported(task, hook.is_some()) {
        outcome.error = Some(e);
        return outcome;
    }
    let mut runner = match Runner::start(model, settings, hook, &mut outcome) {
        Ok(r) => r,
        Err(e) => {
            model.unlock_modes();
            outcome.error = Some(e);
            return outcome;
        }
    };
    let result = runner.task(task, &mut outcome, observer);
    runner.finish(&mut outcome);
    model.unlock_modes();
    match result {
        Ok(Flow::Stop) => outcome.stopped = true,
        Ok(Flow::Continue) => {}
        Err(e) => outcome.error = Some(e),
    }
    outcome
}

enum Flow {
    Continue,
    Stop,
}

struct Runner<'m, 'a> {
    model: &'m CompiledDae<'a>,
    settings: &'m RunSettings,
    t0: f64,
    sim: Simulator<'m>,
    /// Rows of `sim`'s trajectory already copied to the outcome.
    copied: usize,
    /// Whether `sim`'s reporting grid is the run's (`t0 + k·h`).
    aligned: bool,
    inputs: Vec<f64>,
    hook: Option<&'m mut dyn SampleHook>,
    /// Plant state and inputs handed to the hook at a sample (reused across samples).
    sample_buffers: (Vec<f64>, Vec<f64>),
    /// The locked IF modes (`None`: no IF condition can change).
    watch: Option<ModeWatch>,
    /// The per-step crossing check of the monitoring intervals (buffers reused).
    scan: StepScan,
}

impl<'m, 'a> Runner<'m, 'a> {
    fn start(
        model: &'m CompiledDae<'a>,
        settings: &'m RunSettings,
        hook: Option<&'m mut dyn SampleHook>,
        outcome: &mut RunOutcome,
    ) -> Result<Self, RunError> {
        let t0 = 0.0;
        let system = InitialSystem::new(model).map_err(RunError::Model)?;
        let blocks = system.blocks();
        let mut y = model.default_guess();
        let inputs = model.system().input_values.clone();
        let fail = |error| RunError::Simulation {
            error: Box::new(error),
            task: None,
        };
        let report = initialise(
            &system,
            t0,
            &mut y,
            &inputs,
            &InitSpec::fixed(0),
            blocks.as_deref(),
            &settings.simulation.init,
        )
        .map_err(fail)?;
        outcome.statistics.init_iterations += report.iterations;
        outcome.statistics.init_residual_evaluations += report.residual_evaluations;
        // The branches the initialisation selected are locked from here on.
        let watch = ModeWatch::lock_at(model, t0, &y, &inputs).map_err(fail)?;
        let sim = new_simulator(model, settings, t0, &y, &inputs, true).map_err(fail)?;
        let mut runner = Self {
            model,
            settings,
            t0,
            sim,
            copied: 0,
            aligned: true,
            inputs,
            hook,
            sample_buffers: (Vec::new(), Vec::new()),
            watch,
            scan: StepScan::new(),
        };
        runner.collect(outcome, f64::INFINITY);
        // A SWITCH TO whose condition holds at the start fires there.
        runner.switch_after_input_change(model.system().span, outcome)?;
        Ok(runner)
    }

    fn finish(&mut self, outcome: &mut RunOutcome) {
        self.collect(outcome, f64::INFINITY);
        add_statistics(&mut outcome.statistics, &self.sim.statistics());
        outcome.time = self.sim.time();
        outcome.switches = self.watch.as_ref().map_or(0, |w| w.events);
    }

    /// Copy the rows of the current simulator up to time `until` into the outcome.
    fn collect(&mut self, outcome: &mut RunOutcome, until: f64) {
        let tr = self.sim.trajectory();
        while self.copied < tr.len() && tr.times()[self.copied] <= until {
            outcome
                .trajectory
                .push(tr.times()[self.copied], tr.row(self.copied));
            self.copied += 1;
        }
    }

    /// Copy the rows of the current simulator into the outcome except its last one, which
    /// stays pending (the point at a controller sample off the reporting grid, whose fate the
    /// sample decides; the row of the old IF branches after an input change, which the next
    /// simulator replaces).
    fn collect_all_but_last(&mut self, outcome: &mut RunOutcome) {
        let tr = self.sim.trajectory();
        let last = tr.len().saturating_sub(1);
        while self.copied < last {
            outcome
                .trajectory
                .push(tr.times()[self.copied], tr.row(self.copied));
            self.copied += 1;
        }
    }

    /// Continue from `(t, y)` with a fresh integrator (after an event or to re-anchor the grid).
    /// The first row of the new simulator repeats a recorded point unless `record_first`.
    fn restart(
        &mut self,
        outcome: &mut RunOutcome,
        t: f64,
        y: &[f64],
        aligned: bool,
        record_first: bool,
    ) -> Result<(), SimError> {
        let sim = new_simulator(self.model, self.settings, t, y, &self.inputs, aligned)?;
        self.install(outcome, sim, aligned, record_first);
        Ok(())
    }

    /// Continue with `sim` (started at the current time; `aligned` as for [`Self::restart`]).
    fn install(
        &mut self,
        outcome: &mut RunOutcome,
        sim: Simulator<'m>,
        aligned: bool,
        record_first: bool,
    ) {
        add_statistics(&mut outcome.statistics, &self.sim.statistics());
        self.sim = sim;
        self.copied = usize::from(!record_first);
        self.aligned = aligned;
        self.collect(outcome, f64::INFINITY);
    }

    /// Whether `t` is a point of the run's reporting grid `t0 + k·h` (within the rounding the
    /// simulator's recorder allows when a grid point meets a stop time).
    fn on_grid(&self, t: f64) -> bool {
        let h = self.settings.reporting_interval;
        let k = ((t - self.t0) / h).round();
        (t - (self.t0 + k * h)).abs() <= 1e-12 * t.abs().max(1.0)
    }

    /// [`RunError::TooManyRows`] when the grid from `t0` to `until` has more than
    /// [`MAX_RUN_ROWS`] points (checked before a task integrates).
    fn check_rows(&self, task: &'static str, until: f64, span: Span) -> Result<(), RunError> {
        let interval = self.settings.reporting_interval;
        let rows = (until - self.t0) / interval;
        if rows <= MAX_RUN_ROWS {
            return Ok(());
        }
        Err(RunError::TooManyRows {
            task,
            until,
            interval,
            rows,
            span,
        })
    }

    /// The first point of the run's reporting grid after `t`.
    fn next_grid_point(&self, t: f64) -> f64 {
        let h = self.settings.reporting_interval;
        let k = ((t - self.t0) / h).floor() + 1.0;
        let mut g = self.t0 + k * h;
        if g <= t + 1e-12 * t.abs().max(1.0) {
            g += h;
        }
        g
    }

    /// Integrate to `target`, keeping the grid anchored at `t0`, taking the controller samples
    /// due before it and switching IF branches on the way ([`Self::integrate`]).
    fn advance(
        &mut self,
        target: f64,
        span: Span,
        outcome: &mut RunOutcome,
        observer: &mut dyn FnMut(RunEvent<'_>),
    ) -> Result<(), RunError> {
        self.integrate(target, None, span, outcome, observer)
            .map(|_| ())
    }

    /// The controller sample due now: let the hook move the inputs (zero-order hold until its
    /// next sample) and restart the integrator at the discontinuity. `record`: the sample is a
    /// reporting point (its rows before and after the move are kept); otherwise the simulator's
    /// last row (the point at the sample) is still uncollected and is dropped with the row after
    /// the move, unless the move switches IF branches (an event) or the sample fails (the
    /// partial results end at the last point reached, collected by [`Self::finish`]).
    fn take_sample(
        &mut self,
        span: Span,
        outcome: &mut RunOutcome,
        record: bool,
    ) -> Result<(), RunError> {
        let fail = |error| RunError::Simulation {
            error: Box::new(error),
            task: Some(span),
        };
        // The sample buffers are reused: no allocation here after the first sample.
        let (mut y, mut u) = std::mem::take(&mut self.sample_buffers);
        if y.is_empty() {
            y = self.sim.state();
        } else {
            self.sim.state_into(&mut y);
        }
        u.clear();
        u.extend_from_slice(&self.inputs);
        let t = self.sim.time();
        if let Some(h) = self.hook.as_mut() {
            h.recorded(t, &outcome.trajectory);
            h.sample(t, &y, &mut u)
                .map_err(|message| RunError::Controller { message, span })?;
        }
        let mut keep = record;
        if u != self.inputs {
            self.sim.set_inputs(&u).map_err(fail)?;
            std::mem::swap(&mut self.inputs, &mut u);
            keep |= self.switch_after_input_change(span, outcome)?;
        }
        if keep {
            self.collect(outcome, f64::INFINITY);
        } else {
            self.copied = self.sim.trajectory().len();
        }
        // Every row of the simulator is in the outcome or dropped: it need not keep a second
        // copy (30 000 rows, 68 MB, for the 300 s flash SL-MPC run; freed after the last sample).
        self.sim.forget_rows();
        self.copied = 0;
        self.sample_buffers = (y, u);
        Ok(())
    }

    fn task(
        &mut self,
        task: &FlatTask,
        outcome: &mut RunOutcome,
        observer: &mut dyn FnMut(RunEvent<'_>),
    ) -> Result<Flow, RunError> {
        match task {
            FlatTask::Sequence(tasks) => {
                for t in tasks {
                    if let Flow::Stop = self.task(t, outcome, observer)? {
                        return Ok(Flow::Stop);
                    }
                }
            }
            FlatTask::ContinueFor(d, span) => {
                if !(d.is_finite() && *d >= 0.0) {
                    return Err(RunError::BadDuration {
                        duration: *d,
                        span: *span,
                    });
                }
                let target = self.sim.time() + d;
                self.check_rows("CONTINUE FOR", target, *span)?;
                self.advance(target, *span, outcome, observer)?;
            }
            FlatTask::ContinueUntil(c, span) => self.until(*c, *span, outcome, observer)?,
            FlatTask::Reset(specs, span) => self.reset(specs, *span, outcome)?,
            FlatTask::Message(text, _) => observer(RunEvent::Message(self.sim.time(), text)),
            FlatTask::Stop(_) => return Ok(Flow::Stop),
            FlatTask::Activate(index, span) if self.hook.is_some() => {
                let t = self.sim.time();
                if let Some(h) = self.hook.as_mut() {
                    h.activate(*index, t)
                        .map_err(|message| RunError::Controller {
                            message,
                            span: *span,
                        })?;
                }
            }
            FlatTask::Deactivate(index, _) if self.hook.is_some() => {
                let t = self.sim.time();
                if let Some(h) = self.hook.as_mut() {
                    h.deactivate(*index, t);
                }
            }
            FlatTask::Linearise(task, span) => {
                let (t, y) = (self.sim.time(), self.sim.state());
                let report = crate::linearise::run_task(self.model, task, t, &y, &self.inputs)
                    .map_err(|failure| RunError::Linearise {
                        name: task.name.clone(),
                        failure,
                        span: *span,
                    })?;
                self.notify_linearised(&task.name, t, &y, *span)?;
                observer(RunEvent::Message(t, &report));
            }
            FlatTask::Activate(_, span) | FlatTask::Deactivate(_, span) => {
                // Refused by `check_supported` before the run; kept total for safety.
                return Err(RunError::Unsupported {
                    task: "this task",
                    span: *span,
                    hint: "see the SCHEDULE tasks `gmpc simulate` supports in the documentation",
                });
            }
        }
        Ok(Flow::Continue)
    }

    /// RESET: the new input values, all read on the state before it (`OLD`), then a consistent
    /// re-initialisation (switching the IF branches the new inputs flip).
    fn reset(
        &mut self,
        specs: &[ResetSpec],
        span: Span,
        outcome: &mut RunOutcome,
    ) -> Result<(), RunError> {
        let t = self.sim.time();
        let y = self.sim.state();
        let mut u = self.inputs.clone();
        for s in specs {
            let v = match s.target {
                ResetTarget::Var(v) => v,
                ResetTarget::ControllerTarget {
                    controller,
                    variable,
                } => {
                    let value = self.model.eval(s.value, t, &y, &self.inputs);
                    let message = match self.hook.as_mut() {
                        Some(h) => h.set_target(controller, variable, value).err(),
                        None => Some("controller targets need a controller run".into()),
                    };
                    if let Some(message) = message {
                        return Err(RunError::Controller {
                            message,
                            span: s.span,
                        });
                    }
                    continue;
                }
            };
            let dae = self.model.system();
            let Some(i) = dae.inputs.iter().position(|&w| w == v) else {
                return Err(RunError::ResetNotInput {
                    variable: dae.var(v).name.clone(),
                    span: s.span,
                });
            };
            // OLD(v) is the leaf Var(v): every value is read on the state before the
            // RESET, i.e. the simultaneous assignment of gPROMS.
            u[i] = self.model.eval(s.value, t, &y, &self.inputs);
            within_bounds(dae.var(v), u[i], t, s.span)?;
        }
        self.sim
            .set_inputs(&u)
            .map_err(|error| RunError::Simulation {
                error: Box::new(error),
                task: Some(span),
            })?;
        self.inputs = u;
        self.switch_after_input_change(span, outcome)?;
        self.collect(outcome, f64::INFINITY);
        Ok(())
    }

    /// Tell the hook that LINEARISE `name` ran at `(t, y)` (controllers with named models).
    fn notify_linearised(
        &mut self,
        name: &str,
        t: f64,
        y: &[f64],
        span: Span,
    ) -> Result<(), RunError> {
        match self.hook.as_mut() {
            Some(h) => h
                .linearised(name, t, y, &self.inputs)
                .map_err(|message| RunError::Controller { message, span }),
            None => Ok(()),
        }
    }

    /// CONTINUE UNTIL `cond`: integrate towards `EndTime`, stopping exactly at its root.
    fn until(
        &mut self,
        cond: CondId,
        span: Span,
        outcome: &mut RunOutcome,
        observer: &mut dyn FnMut(RunEvent<'_>),
    ) -> Result<(), RunError> {
        let condition = Condition::new(self.model, cond);
        let bound = self.settings.end_time;
        self.check_rows("CONTINUE UNTIL", bound, span)?;
        if self.integrate(bound, Some(&condition), span, outcome, observer)? {
            return Ok(());
        }
        Err(RunError::UntilNeverTriggered {
            condition: condition.text.clone(),
            end_time: bound,
            span,
        })
    }
}

/// A CONTINUE UNTIL condition: its truth value and, for a comparison, the switching function.
struct Condition<'m, 'a> {
    model: &'m CompiledDae<'a>,
    cond: CondId,
    /// `(a, b, op)` of a top-level comparison `a op b`.
    compare: Option<(ExprId, ExprId, CmpOp)>,
    /// `(a, b)` of every comparison in the condition (the top-level one first): the switching
    /// functions `a - b` the step scan watches ([`crate::events::StepScan`]).
    comparisons: Vec<(ExprId, ExprId)>,
    text: String,
}

impl<'m, 'a> Condition<'m, 'a> {
    fn new(model: &'m CompiledDae<'a>, cond: CondId) -> Self {
        let dae = model.system();
        let compare = match dae.arena.cond_node(cond) {
            Node::Compare(op, a, b) => Some((a, b, op)),
            _ => None,
        };
        let mut comparisons = Vec::new();
        collect_comparisons(model, cond, &mut comparisons);
        let text = dae
            .arena
            .display(ExprId(cond.0), |leaf, f| {
                use gmpc_compiler::expr::Leaf;
                match leaf {
                    Leaf::Var(v) => write!(f, "{}", dae.var(v).name),
                    Leaf::Der(v) => write!(f, "${}", dae.var(v).name),
                    Leaf::Param(p) => write!(f, "{}", dae.params[p.0 as usize].name),
                    Leaf::Time => write!(f, "TIME"),
                }
            })
            .to_string();
        Self {
            model,
            cond,
            compare,
            comparisons,
            text,
        }
    }

    /// The switching function `a - b` of every comparison into `out` (one each).
    fn comparison_values(&self, t: f64, y: &[f64], u: &[f64], out: &mut [f64]) {
        for (o, &(a, b)) in out.iter_mut().zip(&self.comparisons) {
            *o = self.model.eval(a, t, y, u) - self.model.eval(b, t, y, u);
        }
    }

    fn holds(&self, t: f64, y: &[f64], u: &[f64]) -> bool {
        self.model.eval(ExprId(self.cond.0), t, y, u) != 0.0
    }

    fn has_switch(&self) -> bool {
        self.compare.is_some()
    }

    /// `=` holds only at an isolated instant: it triggers on a sign change of `a - b`.
    fn is_equality(&self) -> bool {
        matches!(self.compare, Some((_, _, CmpOp::Eq)))
    }

    /// `a - b` for a comparison (0 otherwise).
    fn switch(&self, t: f64, y: &[f64], u: &[f64]) -> f64 {
        match self.compare {
            Some((a, b, _)) => self.model.eval(a, t, y, u) - self.model.eval(b, t, y, u),
            None => 0.0,
        }
    }
}

/// The comparisons inside the boolean expression `c` (through AND, OR and NOT).
fn collect_comparisons(model: &CompiledDae<'_>, c: CondId, out: &mut Vec<(ExprId, ExprId)>) {
    match model.system().arena.cond_node(c) {
        Node::Compare(_, a, b) => out.push((a, b)),
        Node::And(p, q) | Node::Or(p, q) => {
            collect_comparisons(model, p, out);
            collect_comparisons(model, q, out);
        }
        Node::Not(p) => collect_comparisons(model, p, out),
        _ => {}
    }
}

fn new_simulator<'m>(
    model: &'m CompiledDae<'_>,
    settings: &RunSettings,
    t: f64,
    y: &[f64],
    inputs: &[f64],
    aligned: bool,
) -> Result<Simulator<'m>, SimError> {
    let nx = model.n_differential();
    let options = SimulationOptions {
        reporting_interval: aligned.then_some(settings.reporting_interval),
        ..settings.simulation.clone()
    };
    let mut sim = Simulator::new(model, t, y, inputs, &InitSpec::fixed(nx), None, options)?;
    // A controller move re-solves only the unknowns downstream of the moved inputs; the rest keep
    // the integrator's own consistency (well inside RelTol).
    sim.set_partial_reinitialisation(true);
    Ok(sim)
}
