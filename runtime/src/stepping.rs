//! The runner's integration loop: monitoring intervals, controller samples, CONTINUE UNTIL
//! roots and IF switches (the parent module's docs say what each does and why). The IF
//! comparisons and a CONTINUE UNTIL condition are checked after every accepted integrator step
//! ([`crate::Simulator::advance_watched`]), at its end and — for the switching functions
//! within reach of zero — inside it on the dense output ([`crate::events::StepScan`]: a crossing pair inside
//! one step is found too).
//!
//! A child of [`super`] so that it extends the private `Runner` without widening it; the
//! zero-crossing numerics themselves are in [`crate::events`].

use gmpc_lang::Span;

use super::{Condition, RunError, RunEvent, RunOutcome, Runner};
use crate::SimError;
use crate::compiled::CompiledDae;
use crate::events::{
    BracketEnd, Crossing, ModeWatch, SwitchFailure, Switching, chatter_window, locate,
};
use crate::simulate::AcceptedStep;

/// A time and the state there.
type Point = (f64, Vec<f64>);

/// Which switching function guides a bracket search.
#[derive(Clone, Copy)]
enum Key {
    Until,
    Mode(usize),
}

/// The crossing a bracket search looks for: the CONTINUE UNTIL condition (with its switching
/// value at the bracket's start, for `=`) and the locked IF modes; past when either is.
struct Watched<'r, 'm, 'a> {
    model: &'m CompiledDae<'a>,
    inputs: &'r [f64],
    until: Option<(&'r Condition<'m, 'a>, f64)>,
    modes: Option<&'r mut ModeWatch>,
    key: Key,
}

impl Crossing for Watched<'_, '_, '_> {
    fn classify(&mut self, t: f64, y: &[f64]) -> (bool, f64) {
        let mut past = false;
        let mut g = 0.0;
        if let Some((c, g_a)) = self.until {
            let (p, gu) = until_past(c, t, y, self.inputs, g_a);
            past |= p;
            if let Key::Until = self.key {
                g = gu;
            }
        }
        if let Some(w) = self.modes.as_mut() {
            let k = match self.key {
                Key::Mode(k) => Some(k),
                Key::Until => None,
            };
            let (p, gk) = w.classify(self.model, k, t, y, self.inputs);
            past |= p;
            if k.is_some() {
                g = gk;
            }
        }
        (past, g)
    }

    fn has_switch(&self) -> bool {
        match self.key {
            Key::Until => self.until.is_some_and(|(c, _)| c.has_switch()),
            Key::Mode(_) => true,
        }
    }
}

/// The switching functions of a monitoring interval for [`crate::events::StepScan`]: the switched IF modes'
/// `a - b`, then the comparisons of the CONTINUE UNTIL condition; past where a mode differs
/// from its locked value or the condition holds (`=`: its function changed sign in the step).
struct Monitored<'r, 'm, 'a> {
    model: &'m CompiledDae<'a>,
    inputs: &'r [f64],
    until: Option<&'r Condition<'m, 'a>>,
    modes: Option<&'r mut ModeWatch>,
}

impl Monitored<'_, '_, '_> {
    fn n_modes(&self) -> usize {
        self.modes.as_ref().map_or(0, |w| w.n_switched())
    }
}

impl Switching for Monitored<'_, '_, '_> {
    fn len(&self) -> usize {
        self.n_modes() + self.until.map_or(0, |c| c.comparisons.len())
    }

    fn values(&mut self, t: f64, y: &[f64], out: &mut [f64]) {
        let m = self.n_modes();
        if let Some(w) = self.modes.as_mut() {
            w.switched_values(self.model, t, y, self.inputs, &mut out[..m]);
        }
        if let Some(c) = self.until {
            c.comparison_values(t, y, self.inputs, &mut out[m..]);
        }
    }

    fn past(&mut self, t: f64, y: &[f64], start: &[f64], now: &[f64]) -> bool {
        let m = self.n_modes();
        let modes = self.modes.as_mut().is_some_and(|w| w.last_differs());
        // `=` is a top-level comparison: the first of the condition's functions.
        let until = self.until.is_some_and(|c| {
            c.holds(t, y, self.inputs) || (c.is_equality() && start[m] * now[m] <= 0.0)
        });
        modes || until
    }
}

/// Whether `c` is past its root at `(t, y)` (an `=` condition: its switching function changed
/// sign from `g_a`), and the switching value there.
fn until_past(c: &Condition<'_, '_>, t: f64, y: &[f64], u: &[f64], g_a: f64) -> (bool, f64) {
    let g = c.switch(t, y, u);
    (c.holds(t, y, u) || (c.is_equality() && g_a * g <= 0.0), g)
}

impl<'m, 'a> Runner<'m, 'a> {
    /// Integrate to `target`, or to the root of `until` when it comes first (then `Ok(true)`):
    /// the loop of the module docs. Without a condition, IF modes to watch or an off-grid
    /// start, this is one advance per controller sample, as cheap as a plain integration.
    pub(super) fn integrate(
        &mut self,
        target: f64,
        until: Option<&Condition<'m, 'a>>,
        span: Span,
        outcome: &mut RunOutcome,
        observer: &mut dyn FnMut(RunEvent<'_>),
    ) -> Result<bool, RunError> {
        let fail = |error| RunError::Simulation {
            error: Box::new(error),
            task: Some(span),
        };
        let watching = until.is_some() || self.watch.is_some();
        let sample_tol = 1e-9 * target.abs().max(1.0);
        loop {
            let t_a = self.sim.time();
            let start = if watching {
                let y_a = self.sim.state();
                if until.is_some_and(|c| c.holds(t_a, &y_a, &self.inputs)) {
                    return Ok(true);
                }
                Some(y_a)
            } else {
                None
            };
            if target - t_a <= 1e-14 * t_a.abs().max(1.0) {
                return Ok(false);
            }
            // A sample exactly at `target` is left to the next task, so that a RESET at that
            // time comes first.
            let due = self
                .hook
                .as_ref()
                .and_then(|h| h.next_sample())
                .filter(|&ts| ts < target - sample_tol);
            if due.is_some_and(|ts| ts <= t_a) {
                // A sample at the start of a task (ACTIVATE, after a RESET or the previous
                // task's end): an instant already recorded, so its move is recorded too.
                self.take_sample(span, outcome, true)?;
                continue;
            }
            let grid = self.next_grid_point(t_a);
            let mut t_b = due.map_or(target, |ts| ts.min(target));
            if watching || !self.aligned {
                t_b = t_b.min(grid);
            }
            let at_sample = Some(t_b) == due;
            // A controller sample is a reporting point only on the grid (module docs).
            let reporting = t_b == target || self.on_grid(t_b);
            let (advanced, crossing) = match &start {
                Some(y_a) => self.advance_watching(until, t_a, y_a, t_b),
                None => (self.sim.advance_to(t_b), None),
            };
            if let Err(e) = advanced {
                self.collect(outcome, f64::INFINITY);
                return Err(fail(e));
            }
            if let Some((lo, hi)) = crossing {
                // The crossing lies after the last step without one, before the first point
                // found past it.
                self.collect(outcome, t_a);
                let done = self.cross(until, lo, hi, span, outcome)?;
                observer(RunEvent::Progress(self.sim.time()));
                if done {
                    return Ok(true);
                }
                continue;
            }
            if reporting {
                self.collect(outcome, f64::INFINITY);
            } else if at_sample {
                // The grid rows passed on the way; the row at the sample waits for its move
                // (kept only when the move switches IF branches, or the sample fails).
                self.collect_all_but_last(outcome);
            } else {
                // A stop for `MaxStep` only: not a reporting point.
                self.copied = self.sim.trajectory().len();
            }
            observer(RunEvent::Progress(t_b));
            if !watching && !self.aligned && t_b == grid {
                let y = self.sim.state();
                self.restart(outcome, t_b, &y, true, false).map_err(fail)?;
            }
            if at_sample {
                self.take_sample(span, outcome, reporting)?;
            }
        }
    }

    /// Advance from `(t_a, y_a)` towards `t_b`, checking every accepted step for a crossing of
    /// the IF modes or of `until` ([`crate::events::StepScan`]): the advance stops at the first step with one.
    /// Returns the advance's result and, after a crossing, its bracket: the last step end
    /// without one (with the condition's switching value there) and the first point found past
    /// it (a step end, or an interior point with the interpolated state).
    fn advance_watching(
        &mut self,
        until: Option<&Condition<'m, 'a>>,
        t_a: f64,
        y_a: &[f64],
        t_b: f64,
    ) -> (Result<(), SimError>, Option<(BracketEnd, Point)>) {
        let inputs = &self.inputs;
        let mut fns = Monitored {
            model: self.model,
            inputs,
            until,
            modes: self.watch.as_mut(),
        };
        let scan = &mut self.scan;
        scan.begin(t_a, y_a, &mut fns);
        let mut last = (t_a, y_a.to_vec());
        let mut hit: Option<Point> = None;
        let r = self
            .sim
            .advance_watched(t_b, &mut |step: &mut AcceptedStep<'_>| match scan
                .check(step, &mut fns)
            {
                None => {
                    last.0 = step.t1;
                    last.1.copy_from_slice(step.y);
                    false
                }
                Some(t) => {
                    let y = if t == step.t1 { step.y } else { scan.point() };
                    hit = Some((t, y.to_vec()));
                    true
                }
            });
        let bracket = hit.map(|hi| {
            let g = until.map_or(0.0, |c| c.switch(last.0, &last.1, inputs));
            ((last.0, last.1, g), hi)
        });
        (r, bracket)
    }

    /// A crossing of `until` or of an IF mode in `(t_a, t_b]` (the simulator is at `t_b`, the
    /// rows up to `t_a` are kept): locate its first point, continue from there — with the IF
    /// branches switched when a mode crossed — and say whether `until` is reached.
    fn cross(
        &mut self,
        until: Option<&Condition<'m, 'a>>,
        (t_a, y_a, g_a): (f64, Vec<f64>, f64),
        (t_b, y_b): (f64, Vec<f64>),
        span: Span,
        outcome: &mut RunOutcome,
    ) -> Result<bool, RunError> {
        let model = self.model;
        let mut inputs = self.inputs.clone();
        let mut watch = self.watch.take();
        let located = locate_first(
            model,
            &self.settings.simulation,
            &inputs,
            until,
            watch.as_mut(),
            (t_a, y_a, g_a),
            (t_b, y_b),
            outcome,
        );
        let (t_r, y_r) = match located {
            Ok(p) => p,
            Err(e) => {
                self.watch = watch;
                return Err(simulation_error(e, span));
            }
        };
        let reached = until.is_some_and(|c| until_past(c, t_r, &y_r, &inputs, g_a).0);
        let switched = watch
            .as_mut()
            .is_some_and(|w| w.differs(model, t_r, &y_r, &inputs));
        let result = if switched {
            // The point before the switch, then (first row of the new simulator) after it.
            outcome.trajectory.push_parts(t_r, &[&y_r, &inputs]);
            let window = chatter_window(self.settings.reporting_interval, t_r);
            let w = watch.as_mut().map(|w| {
                w.settle(
                    model,
                    &self.settings.simulation,
                    t_r,
                    &y_r,
                    &mut inputs,
                    window,
                )
            });
            match w {
                Some(Ok(sim)) => {
                    // A SWITCH TO changed a selector (an input).
                    self.inputs = inputs;
                    self.install(outcome, sim, false, true);
                    Ok(reached)
                }
                Some(Err(e)) => Err(switch_error(e, span)),
                None => Ok(reached),
            }
        } else {
            self.restart(outcome, t_r, &y_r, false, true)
                .map(|()| reached)
                .map_err(|e| simulation_error(e, span))
        };
        self.watch = watch;
        result
    }

    /// After a RESET or a controller move: switch the IF branches whose comparison the new
    /// inputs changed (re-initialising in the new branches; the row of the old branches after
    /// the input change is dropped, the rows before it are kept). `Ok(true)` when branches
    /// switched: the instant is then an event, recorded on both sides.
    pub(super) fn switch_after_input_change(
        &mut self,
        span: Span,
        outcome: &mut RunOutcome,
    ) -> Result<bool, RunError> {
        let Some(mut watch) = self.watch.take() else {
            return Ok(false);
        };
        let (t, y) = (self.sim.time(), self.sim.state());
        let mut result = Ok(false);
        if watch.differs(self.model, t, &y, &self.inputs) {
            let window = chatter_window(self.settings.reporting_interval, t);
            match watch.settle(
                self.model,
                &self.settings.simulation,
                t,
                &y,
                &mut self.inputs,
                window,
            ) {
                Ok(sim) => {
                    self.collect_all_but_last(outcome);
                    self.install(outcome, sim, false, true);
                    result = Ok(true);
                }
                Err(e) => result = Err(switch_error(e, span)),
            }
        }
        self.watch = Some(watch);
        result
    }
}

/// Locate the first crossing of `until` or of a locked mode in `(lo, hi]`, guided by the
/// switching function whose linear interpolation crosses first.
#[allow(clippy::too_many_arguments)]
fn locate_first<'m, 'a>(
    model: &'m CompiledDae<'a>,
    options: &crate::SimulationOptions,
    inputs: &[f64],
    until: Option<&Condition<'m, 'a>>,
    mut modes: Option<&mut ModeWatch>,
    (t_a, y_a, g_a): (f64, Vec<f64>, f64),
    (t_b, y_b): (f64, Vec<f64>),
    outcome: &mut RunOutcome,
) -> Result<(f64, Vec<f64>), SimError> {
    let mut key: Option<(Key, f64)> = None;
    if let Some(c) = until {
        let (past, g_b) = until_past(c, t_b, &y_b, inputs, g_a);
        if past {
            let estimate = if c.has_switch() && g_a * g_b < 0.0 {
                (t_a * g_b - t_b * g_a) / (g_b - g_a)
            } else {
                t_b
            };
            key = Some((Key::Until, estimate));
        }
    }
    if let Some(w) = modes.as_mut() {
        let g_lo = w.switches(model, t_a, &y_a, inputs);
        if let Some((k, estimate)) = w.earliest(model, (t_a, &g_lo), (t_b, &y_b), inputs)
            && key.is_none_or(|(_, e)| estimate < e)
        {
            key = Some((Key::Mode(k), estimate));
        }
    }
    let key = key.map_or(Key::Until, |(k, _)| k);
    let mut watched = Watched {
        model,
        inputs,
        until: until.map(|c| (c, g_a)),
        modes,
        key,
    };
    let lo: BracketEnd = {
        let g = watched.classify(t_a, &y_a).1;
        (t_a, y_a, g)
    };
    let hi: BracketEnd = {
        let g = watched.classify(t_b, &y_b).1;
        (t_b, y_b, g)
    };
    locate(
        model,
        options,
        inputs,
        lo,
        hi,
        &mut watched,
        &mut outcome.statistics,
    )
}

fn simulation_error(error: SimError, span: Span) -> RunError {
    RunError::Simulation {
        error: Box::new(error),
        task: Some(span),
    }
}

fn switch_error(e: SwitchFailure, span: Span) -> RunError {
    match e {
        SwitchFailure::Simulation(error) => simulation_error(error, span),
        SwitchFailure::Chattering {
            condition,
            time,
            switches,
            window,
        } => RunError::Chattering {
            condition,
            time,
            switches,
            window,
            span,
        },
    }
}
