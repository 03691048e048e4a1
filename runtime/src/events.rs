//! Zero crossings: the bracket search shared by CONTINUE UNTIL and the IF switches, and the
//! watch over the locked IF modes.
//!
//! Why here and not in the integrator: a crossing needs the model's expressions (the condition,
//! the comparisons of the IF equations), and the integrator must not meet the discontinuity at
//! all. The runner integrates with the IF branches *locked* ([`CompiledDae::lock_modes`]), so
//! the locked branch is extrapolated smoothly past its switch; after each monitoring interval
//! [`ModeWatch::differs`] compares the live outcome of every comparison with its locked value. A
//! difference brackets a crossing in `(t_a, t_b]`, and [`locate`] finds its first point: the
//! Illinois variant of regula falsi on one switching function `a - b` (bisection when there is
//! none, or when its values do not change sign over the bracket), each trial a short probe
//! integration from the last point known to be before the crossing, with the inputs held (a
//! bracket never spans an input change: the runner stops at every sample and RESET first).
//!
//! After the crossing the runner flips the modes and re-initialises the algebraic variables
//! with the differential states held ([`ModeWatch::settle`]: an event iteration — the new
//! branches may flip further comparisons at the same instant, which are flipped in turn until
//! the live outcomes agree with the locked ones). Chattering — a mode set recurring within one
//! instant, or [`CHATTER_SWITCHES`] switches within a tiny time window — is an error naming the
//! time and the condition, not an endless loop of events.

use std::collections::VecDeque;

use crate::SimError;
use crate::compiled::CompiledDae;
use crate::simulate::{SimulationOptions, Simulator, Statistics};

/// Most trial integrations spent locating one crossing.
pub(crate) const MAX_ROOT_ITERATIONS: usize = 100;
/// Most re-initialisations at one instant before the modes are declared unsettled.
pub(crate) const MAX_EVENT_ITERATIONS: usize = 16;
/// Switches within [`chatter_window`] that make a model chattering.
pub(crate) const CHATTER_SWITCHES: usize = 10;

/// The window in which [`CHATTER_SWITCHES`] switches are chattering: a millionth of the
/// reporting interval, and never less than a thousand times the crossing tolerance at `t`.
pub(crate) fn chatter_window(reporting_interval: f64, t: f64) -> f64 {
    (1e-6 * reporting_interval).max(1e3 * crossing_tolerance(t))
}

/// Time tolerance of a located crossing near `t`.
pub(crate) fn crossing_tolerance(t: f64) -> f64 {
    1e-12 * t.abs().max(1.0)
}

/// One end of a bracket: time, state, value of the switching function that guides the search.
pub(crate) type BracketEnd = (f64, Vec<f64>, f64);

/// What [`locate`] asks at a trial point `(t, y)`: whether it lies past the crossing, and the
/// value of the guiding switching function there.
pub(crate) trait Crossing {
    fn classify(&mut self, t: f64, y: &[f64]) -> (bool, f64);
    /// Whether the guiding value is a switching function (else the search bisects).
    fn has_switch(&self) -> bool;
}

/// The first point past the crossing in `(lo, hi]` (not past at `lo`, past at `hi`) within
/// [`crossing_tolerance`]: Illinois regula falsi on the guiding function where its values at the
/// ends differ in sign, bisection otherwise, each trial a probe integration from `lo` with
/// `inputs`. Returns that point and its state.
pub(crate) fn locate(
    model: &CompiledDae<'_>,
    options: &SimulationOptions,
    inputs: &[f64],
    lo: BracketEnd,
    hi: BracketEnd,
    crossing: &mut dyn Crossing,
    statistics: &mut Statistics,
) -> Result<(f64, Vec<f64>), SimError> {
    let (mut t_lo, mut y_lo, mut g_lo) = lo;
    let (mut t_hi, mut y_hi, mut g_hi) = hi;
    let tol = crossing_tolerance(t_hi);
    let mut side = 0i8;
    for _ in 0..MAX_ROOT_ITERATIONS {
        let width = t_hi - t_lo;
        if width <= tol {
            break;
        }
        let secant = crossing.has_switch() && g_lo * g_hi <= 0.0 && g_hi != g_lo;
        let mut t_m = if secant {
            (t_lo * g_hi - t_hi * g_lo) / (g_hi - g_lo)
        } else {
            0.5 * (t_lo + t_hi)
        };
        // Safeguard: stay strictly inside the bracket.
        let margin = (1e-3 * width).max(0.5 * tol);
        if !t_m.is_finite() {
            t_m = 0.5 * (t_lo + t_hi);
        } else if t_m <= t_lo + margin {
            t_m = t_lo + margin;
        } else if t_m >= t_hi - margin {
            t_m = t_hi - margin;
        }
        let mut probe = probe_simulator(model, options, t_lo, &y_lo, inputs)?;
        let r = probe.advance_to(t_m);
        add_statistics(statistics, &probe.statistics());
        r?;
        let y_m = probe.state();
        let (past, g_m) = crossing.classify(t_m, &y_m);
        if past {
            (t_hi, y_hi, g_hi) = (t_m, y_m, g_m);
            if side == 1 {
                g_lo *= 0.5;
            }
            side = 1;
        } else {
            (t_lo, y_lo, g_lo) = (t_m, y_m, g_m);
            if side == -1 {
                g_hi *= 0.5;
            }
            side = -1;
        }
    }
    Ok((t_hi, y_hi))
}

/// A simulator from the consistent point `(t, y)` with the algebraic variables re-solved for
/// the model's current modes and no reporting grid (only its stop times are recorded).
pub(crate) fn probe_simulator<'m>(
    model: &'m CompiledDae<'_>,
    options: &SimulationOptions,
    t: f64,
    y: &[f64],
    inputs: &[f64],
) -> Result<Simulator<'m>, SimError> {
    let options = SimulationOptions {
        reporting_interval: None,
        ..options.clone()
    };
    let nx = crate::SemiExplicitDae::n_differential(model);
    Simulator::new(
        model,
        t,
        y,
        inputs,
        &crate::InitSpec::fixed(nx),
        None,
        options,
    )
}

/// Add the work of `s` to `total`.
pub(crate) fn add_statistics(total: &mut Statistics, s: &Statistics) {
    total.steps += s.steps;
    total.error_test_failures += s.error_test_failures;
    total.newton_iterations += s.newton_iterations;
    total.newton_failures += s.newton_failures;
    total.lu_factorisations += s.lu_factorisations;
    total.jacobian_evaluations += s.jacobian_evaluations;
    total.residual_evaluations += s.residual_evaluations;
    total.restarts += s.restarts;
    total.init_iterations += s.init_iterations;
    total.init_residual_evaluations += s.init_residual_evaluations;
}

/// Why the IF branches could not be switched.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum SwitchFailure {
    /// Re-initialisation in the new branches failed.
    Simulation(SimError),
    /// The modes chatter: the condition of a switching mode, the time, how many switches.
    Chattering {
        condition: String,
        time: f64,
        switches: usize,
        window: f64,
    },
}

impl From<SimError> for SwitchFailure {
    fn from(e: SimError) -> Self {
        SwitchFailure::Simulation(e)
    }
}

/// The watch over the modes of a model's IF equations; see the module docs.
pub(crate) struct ModeWatch {
    /// Modes that can change during a run.
    switched: Vec<usize>,
    locked: Vec<bool>,
    /// Scratch of [`CompiledDae::evaluate_modes`].
    truth: Vec<bool>,
    switch: Vec<f64>,
    /// Times of the latest switches (at most [`CHATTER_SWITCHES`]).
    recent: VecDeque<f64>,
    /// Number of switching events so far.
    pub(crate) events: usize,
}

impl ModeWatch {
    /// The watch over `model`'s modes, locked at their live outcome at `(t, y, u)`; `None` when
    /// no IF condition can change during a run (then nothing is locked).
    pub(crate) fn lock_at(
        model: &CompiledDae<'_>,
        t: f64,
        y: &[f64],
        u: &[f64],
    ) -> Result<Option<Self>, SimError> {
        let n = model.n_modes();
        let switched: Vec<usize> = (0..n).filter(|&k| model.mode_is_switched(k)).collect();
        if switched.is_empty() {
            return Ok(None);
        }
        let mut watch = Self {
            switched,
            locked: vec![false; n],
            truth: vec![false; n],
            switch: vec![0.0; n],
            recent: VecDeque::with_capacity(CHATTER_SWITCHES),
            events: 0,
        };
        model.evaluate_modes(t, y, u, &mut watch.truth, &mut watch.switch);
        watch.locked.copy_from_slice(&watch.truth);
        model.lock_modes(&watch.locked)?;
        Ok(Some(watch))
    }

    /// Whether a switched mode's live outcome at `(t, y, u)` differs from its locked value.
    pub(crate) fn differs(
        &mut self,
        model: &CompiledDae<'_>,
        t: f64,
        y: &[f64],
        u: &[f64],
    ) -> bool {
        model.evaluate_modes(t, y, u, &mut self.truth, &mut self.switch);
        self.switched
            .iter()
            .any(|&k| self.truth[k] != self.locked[k])
    }

    /// The switching function values of every mode at `(t, y, u)`.
    pub(crate) fn switches(
        &mut self,
        model: &CompiledDae<'_>,
        t: f64,
        y: &[f64],
        u: &[f64],
    ) -> Vec<f64> {
        model.evaluate_modes(t, y, u, &mut self.truth, &mut self.switch);
        self.switch.clone()
    }

    /// The mode whose switching function, interpolated linearly between `g_lo` (at `t_lo`) and
    /// the values at `(t_hi, y_hi)`, crosses first among those differing there, with its
    /// estimated crossing time.
    pub(crate) fn earliest(
        &mut self,
        model: &CompiledDae<'_>,
        (t_lo, g_lo): (f64, &[f64]),
        (t_hi, y_hi): (f64, &[f64]),
        u: &[f64],
    ) -> Option<(usize, f64)> {
        model.evaluate_modes(t_hi, y_hi, u, &mut self.truth, &mut self.switch);
        let mut best: Option<(usize, f64)> = None;
        for &k in &self.switched {
            if self.truth[k] == self.locked[k] {
                continue;
            }
            let (a, b) = (g_lo[k], self.switch[k]);
            let estimate = if a * b < 0.0 {
                (t_lo * b - t_hi * a) / (b - a)
            } else {
                t_hi
            };
            if best.is_none_or(|(_, e)| estimate < e) {
                best = Some((k, estimate));
            }
        }
        best
    }

    /// Switching function `k` at `(t, y, u)`, and whether any mode differs there.
    pub(crate) fn classify(
        &mut self,
        model: &CompiledDae<'_>,
        k: Option<usize>,
        t: f64,
        y: &[f64],
        u: &[f64],
    ) -> (bool, f64) {
        let past = self.differs(model, t, y, u);
        (past, k.map_or(0.0, |k| self.switch[k]))
    }

    /// Flip the modes at the crossing `(t, y)` (just past it) and re-initialise: the event
    /// iteration of the module docs. Returns the simulator from the consistent point in the new
    /// branches (its first row is that point). `window` is [`chatter_window`].
    pub(crate) fn settle<'m>(
        &mut self,
        model: &'m CompiledDae<'_>,
        options: &SimulationOptions,
        t: f64,
        y: &[f64],
        u: &[f64],
        window: f64,
    ) -> Result<Simulator<'m>, SwitchFailure> {
        let before = self.locked.clone();
        let mut seen: Vec<Vec<bool>> = vec![before.clone()];
        let mut guess = y.to_vec();
        model.evaluate_modes(t, y, u, &mut self.truth, &mut self.switch);
        for iteration in 0..MAX_EVENT_ITERATIONS {
            let mut next = self.locked.clone();
            for &k in &self.switched {
                next[k] = self.truth[k];
            }
            if iteration == 0 && next == before {
                // Nothing to flip (the crossing was undone by rounding): continue as is.
                return Ok(probe_simulator(model, options, t, &guess, u)?);
            }
            if seen.contains(&next) {
                // The modes that would flip back to a set already tried.
                let which: Vec<bool> = next.iter().zip(&self.locked).map(|(a, b)| a != b).collect();
                return Err(self.chattering(model, &which, t, seen.len(), 0.0));
            }
            self.locked.copy_from_slice(&next);
            model.lock_modes(&self.locked)?;
            let sim = probe_simulator(model, options, t, &guess, u)?;
            guess = sim.state();
            model.evaluate_modes(t, &guess, u, &mut self.truth, &mut self.switch);
            let settled = self
                .switched
                .iter()
                .all(|&k| self.truth[k] == self.locked[k]);
            if settled {
                if self.locked != before {
                    self.note_switch(model, &before, t, window)?;
                }
                return Ok(sim);
            }
            seen.push(next);
        }
        let which: Vec<bool> = self
            .locked
            .iter()
            .zip(&before)
            .map(|(a, b)| a != b)
            .collect();
        Err(self.chattering(model, &which, t, MAX_EVENT_ITERATIONS, 0.0))
    }

    /// Record a switch at `t`; chattering when [`CHATTER_SWITCHES`] fall within `window`.
    fn note_switch(
        &mut self,
        model: &CompiledDae<'_>,
        before: &[bool],
        t: f64,
        window: f64,
    ) -> Result<(), SwitchFailure> {
        self.events += 1;
        if self.recent.len() == CHATTER_SWITCHES {
            self.recent.pop_front();
        }
        self.recent.push_back(t);
        match self.recent.front() {
            Some(&first) if self.recent.len() == CHATTER_SWITCHES && t - first <= window => {
                let changed: Vec<bool> = self
                    .locked
                    .iter()
                    .zip(before)
                    .map(|(a, b)| a != b)
                    .collect();
                Err(self.chattering(model, &changed, t, CHATTER_SWITCHES, window))
            }
            _ => Ok(()),
        }
    }

    /// A chattering failure at `t` naming the switched modes marked in `which` (all of them
    /// when none is marked).
    fn chattering(
        &self,
        model: &CompiledDae<'_>,
        which: &[bool],
        t: f64,
        switches: usize,
        window: f64,
    ) -> SwitchFailure {
        let marked: Vec<&str> = self
            .switched
            .iter()
            .filter(|&&k| which[k])
            .map(|&k| model.mode_text(k))
            .collect();
        let names = if marked.is_empty() {
            self.switched.iter().map(|&k| model.mode_text(k)).collect()
        } else {
            marked
        };
        SwitchFailure::Chattering {
            condition: names.join(", "),
            time: t,
            switches,
            window,
        }
    }
}
