//! Zero crossings: the bracket search shared by CONTINUE UNTIL and the IF switches, and the
//! watch over the locked IF modes.
//!
//! Why here and not in the integrator: a crossing needs the model's expressions (the condition,
//! the comparisons of the IF equations), and the integrator must not meet the discontinuity at
//! all. The runner integrates with the IF branches *locked* ([`CompiledDae::lock_modes`]), so
//! the locked branch is extrapolated smoothly past its switch; after each accepted step
//! [`StepScan`] compares the live outcome of every comparison (and of a CONTINUE UNTIL
//! condition) with its locked value at the step's end and, for the switching functions within
//! reach of zero, at interior points of the integrator's dense output. A difference brackets a
//! crossing in `(t_a, t_b]`, and [`locate`] finds its first point: the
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
//!
//! CASE equations use the same watch: their branches are modes over the selector (an input),
//! and the comparisons of the active `SWITCH TO` conditions are watched alongside the IF
//! comparisons ([`Transitions`]). A crossing of one is located like an IF switch; the event
//! iteration then also fires the transitions whose condition holds (the selector input takes
//! the target state, so the CASE modes flip and the new branch is re-initialised with the
//! states held), and is settled only when no active transition holds any more. A cycle of
//! selector states at one instant, or too many switches in the chattering window, is
//! chattering as for IF.

use std::collections::VecDeque;

use crate::SimError;
use crate::compiled::CompiledDae;
use crate::simulate::{AcceptedStep, SimulationOptions, Simulator, Statistics};
use crate::transitions::Transitions;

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
    /// The SWITCH TO comparisons (watched modes past the residual ones) and their transitions.
    extra: Vec<usize>,
    transitions: Transitions,
    /// Number of residual modes (the prefix of `locked` the model is locked with).
    n_residual: usize,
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
    /// no IF condition can change during a run and there is no SWITCH TO (then nothing is
    /// locked).
    pub(crate) fn lock_at(
        model: &CompiledDae<'_>,
        t: f64,
        y: &[f64],
        u: &[f64],
    ) -> Result<Option<Self>, SimError> {
        let n_residual = model.n_modes();
        let n = model.n_watched();
        let switched: Vec<usize> = (0..n_residual)
            .filter(|&k| model.mode_is_switched(k))
            .collect();
        let mut transitions = Transitions::new(model)?;
        if switched.is_empty() && transitions.is_empty() {
            return Ok(None);
        }
        transitions.refresh(u);
        let mut watch = Self {
            switched,
            extra: (n_residual..n).collect(),
            transitions,
            n_residual,
            locked: vec![false; n],
            truth: vec![false; n],
            switch: vec![0.0; n],
            recent: VecDeque::with_capacity(CHATTER_SWITCHES),
            events: 0,
        };
        model.evaluate_modes(t, y, u, &mut watch.truth, &mut watch.switch);
        watch.locked.copy_from_slice(&watch.truth);
        model.lock_modes(&watch.locked[..n_residual])?;
        Ok(Some(watch))
    }

    /// Whether a switched mode's live outcome at `(t, y, u)` differs from its locked value, or
    /// an active SWITCH TO condition holds there.
    pub(crate) fn differs(
        &mut self,
        model: &CompiledDae<'_>,
        t: f64,
        y: &[f64],
        u: &[f64],
    ) -> bool {
        model.evaluate_modes(t, y, u, &mut self.truth, &mut self.switch);
        self.transitions.refresh(u);
        self.last_differs()
    }

    /// Number of switching functions watched during a run: the switched modes, then the
    /// SWITCH TO comparisons.
    pub(crate) fn n_switched(&self) -> usize {
        self.switched.len() + self.extra.len()
    }

    /// The switching functions of the switched modes and of the SWITCH TO comparisons at
    /// `(t, y, u)` into `out` (one each, in order; a comparison of an inactive transition reads
    /// a constant 1, which never crosses); [`Self::last_differs`] then reads their outcomes.
    pub(crate) fn switched_values(
        &mut self,
        model: &CompiledDae<'_>,
        t: f64,
        y: &[f64],
        u: &[f64],
        out: &mut [f64],
    ) {
        model.evaluate_modes(t, y, u, &mut self.truth, &mut self.switch);
        self.transitions.refresh(u);
        let (modes, extra) = out.split_at_mut(self.switched.len());
        for (o, &k) in modes.iter_mut().zip(&self.switched) {
            *o = self.switch[k];
        }
        for (o, &k) in extra.iter_mut().zip(&self.extra) {
            *o = if self.transitions.watches(k) {
                self.switch[k]
            } else {
                1.0
            };
        }
    }

    /// Whether a switched mode's outcome at the last evaluated point differs from its locked
    /// value, or an active SWITCH TO condition holds there.
    pub(crate) fn last_differs(&mut self) -> bool {
        self.switched
            .iter()
            .any(|&k| self.truth[k] != self.locked[k])
            || self.transitions.any_holds(&self.truth)
    }

    /// Whether watched mode `k` is watched now: a switched residual mode, or a comparison of an
    /// active transition.
    fn is_watched(&self, k: usize) -> bool {
        if k < self.n_residual {
            self.switched.binary_search(&k).is_ok()
        } else {
            self.transitions.watches(k)
        }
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
        self.transitions.refresh(u);
        let mut best: Option<(usize, f64)> = None;
        for (k, &a) in g_lo.iter().enumerate().take(self.locked.len()) {
            if !self.is_watched(k) || self.truth[k] == self.locked[k] {
                continue;
            }
            let b = self.switch[k];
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

    /// Flip the modes at the crossing `(t, y)` (just past it), fire the SWITCH TO transitions
    /// whose condition holds (their selectors in `u` change) and re-initialise: the event
    /// iteration of the module docs. Returns the simulator from the consistent point in the new
    /// branches (its first row is that point). `window` is [`chatter_window`].
    pub(crate) fn settle<'m>(
        &mut self,
        model: &'m CompiledDae<'_>,
        options: &SimulationOptions,
        t: f64,
        y: &[f64],
        u: &mut [f64],
        window: f64,
    ) -> Result<Simulator<'m>, SwitchFailure> {
        let n = self.n_residual;
        let before = self.locked.clone();
        let u_before = u.to_vec();
        let mut seen: Vec<(Vec<bool>, Vec<f64>)> = vec![(before[..n].to_vec(), u_before.clone())];
        let mut guess = y.to_vec();
        model.evaluate_modes(t, y, u, &mut self.truth, &mut self.switch);
        self.transitions.refresh(u);
        for iteration in 0..MAX_EVENT_ITERATIONS {
            let fired = self.transitions.fire(&self.truth, u);
            if !fired.is_empty() {
                // The selectors changed: the CASE modes follow the new inputs.
                model.evaluate_modes(t, &guess, u, &mut self.truth, &mut self.switch);
            }
            let mut next = self.locked.clone();
            for &k in self.switched.iter().chain(&self.extra) {
                next[k] = self.truth[k];
            }
            if iteration == 0 && fired.is_empty() && next[..n] == before[..n] {
                // Nothing to flip (the crossing was undone by rounding): continue as is.
                self.locked.copy_from_slice(&next);
                return Ok(probe_simulator(model, options, t, &guess, u)?);
            }
            let key = (next[..n].to_vec(), u.to_vec());
            if seen.contains(&key) {
                // The modes or selectors would return to a set already tried.
                let which: Vec<bool> = next.iter().zip(&self.locked).map(|(a, b)| a != b).collect();
                let selectors = u.iter().zip(&u_before).any(|(a, b)| a != b);
                return Err(self.chattering(model, &which, t, seen.len(), 0.0, selectors));
            }
            self.locked.copy_from_slice(&next);
            model.lock_modes(&self.locked[..n])?;
            let sim = probe_simulator(model, options, t, &guess, u)?;
            guess = sim.state();
            model.evaluate_modes(t, &guess, u, &mut self.truth, &mut self.switch);
            let settled = self
                .switched
                .iter()
                .all(|&k| self.truth[k] == self.locked[k])
                && !self.transitions.any_holds(&self.truth);
            if settled {
                // The watched comparisons of the (new) active transitions start from here.
                for &k in &self.extra {
                    self.locked[k] = self.truth[k];
                }
                let selectors = u[..] != u_before[..];
                if self.locked[..n] != before[..n] || selectors {
                    self.note_switch(model, &before, t, window, selectors)?;
                }
                return Ok(sim);
            }
            seen.push(key);
        }
        let which: Vec<bool> = self
            .locked
            .iter()
            .zip(&before)
            .map(|(a, b)| a != b)
            .collect();
        let selectors = u[..] != u_before[..];
        Err(self.chattering(model, &which, t, MAX_EVENT_ITERATIONS, 0.0, selectors))
    }

    /// Record a switch at `t`; chattering when [`CHATTER_SWITCHES`] fall within `window`.
    fn note_switch(
        &mut self,
        model: &CompiledDae<'_>,
        before: &[bool],
        t: f64,
        window: f64,
        selectors: bool,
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
                Err(self.chattering(model, &changed, t, CHATTER_SWITCHES, window, selectors))
            }
            _ => Ok(()),
        }
    }

    /// A chattering failure at `t` naming the switched modes marked in `which` (all of them
    /// when none is marked), or the SWITCH TO transitions when `selectors` changed.
    fn chattering(
        &self,
        model: &CompiledDae<'_>,
        which: &[bool],
        t: f64,
        switches: usize,
        window: f64,
        selectors: bool,
    ) -> SwitchFailure {
        let names: Vec<&str> = if selectors {
            self.transitions.texts().collect()
        } else {
            let marked: Vec<&str> = self
                .switched
                .iter()
                .filter(|&&k| which[k])
                .map(|&k| model.mode_text(k))
                .collect();
            if marked.is_empty() {
                self.switched.iter().map(|&k| model.mode_text(k)).collect()
            } else {
                marked
            }
        };
        SwitchFailure::Chattering {
            condition: names.join(", "),
            time: t,
            switches,
            window,
        }
    }
}

/// The rate of a switching function inside a step is taken to stay below this many times the
/// largest rate seen at the step's ends (its slopes there and its chord), and inside the
/// march below this many times every divided difference met so far ([`StepScan`]).
pub(crate) const RATE_SAFETY: f64 = 2.0;

/// The slope of a switching function at a step's end is a finite difference on the dense
/// output over this fraction of the step.
const SLOPE_FRACTION: f64 = 1e-3;

/// Smallest spacing of the interior samples, as a fraction of the step: the scan's resolution
/// (a crossing pair closer together than this may be missed) and its cost bound (at most
/// `1 / MIN_SAMPLE_FRACTION` samples per step).
pub(crate) const MIN_SAMPLE_FRACTION: f64 = 1e-3;

/// Most interior samples of one step (the floor's bound, with room for rounding).
const MAX_SAMPLES_PER_STEP: usize = 1100;

/// The switching functions a [`StepScan`] watches, and the test that confirms a crossing.
pub(crate) trait Switching {
    /// Number of switching functions.
    fn len(&self) -> usize;
    /// Every switching function at `(t, y)` into `out` (length [`Self::len`]).
    fn values(&mut self, t: f64, y: &[f64], out: &mut [f64]);
    /// Whether `(t, y)`, where [`Self::values`] was just evaluated (`now`), is past a crossing;
    /// `start` are the values at the start of the step.
    fn past(&mut self, t: f64, y: &[f64], start: &[f64], now: &[f64]) -> bool;
}

/// The check of every accepted step for a crossing, also one that re-crosses inside the step.
///
/// Why: comparing outcomes at the step ends only misses a switching function that crosses and
/// re-crosses within one step (a relief valve that opens and closes, a CONTINUE UNTIL level
/// touched between two steps), and steps grow long where the locked branch is smooth.
///
/// How: each function `g` has its value at both ends of the step `[t0, t1]` and its slope
/// there (a finite difference on the integrator's dense output). Ends of the same sign hide a
/// crossing pair only if `g` travels `|g(t0)| + |g(t1)|` within `h = t1 - t0`; with its rate
/// bounded by `L = RATE_SAFETY · max(|g'(t0)|, |g'(t1)|, |chord|)` (and every rate of `g` seen
/// earlier in the monitoring interval) that needs `L h ≥ |g(t0)| + |g(t1)|`. Most functions fail this *reach test* and cost nothing more. The others are
/// marched through the dense output: from a sample `τ`, `g` cannot reach zero before
/// `τ + |g(τ)| / L`, nor after `t1 − |g(t1)| / L`, so the next sample is the earliest such
/// bound over the functions still open (never closer than [`MIN_SAMPLE_FRACTION`] of the
/// step), and `L` grows with every divided difference seen. The first sample where a function
/// changed sign and [`Switching::past`] confirms a crossing ends the step's bracket there;
/// [`locate`] then searches it with probe integrations from the step's start (real states,
/// not the interpolant's).
///
/// Why a march rather than a fixed number of interior samples per step or a bound on the step:
/// fixed samples cost on every step and still miss an excursion shorter than their spacing; a
/// step bound would shorten the integrator's steps even far from every threshold. The march
/// costs one dense-output evaluation per step (the end slopes) while every function is out of
/// reach, and samples densely only where one could reach zero.
///
/// What can still be missed: a function whose rate inside the step exceeds the bound — e.g.
/// `sin(ω t)` with both ends of a step spanning several periods near its extrema, where end
/// slopes and chord all vanish (set `MaxStep` below the period), a crossing pair closer than
/// [`MIN_SAMPLE_FRACTION`] of the step, and any crossing the dense output (the integrator's
/// interpolant, accurate to its tolerance) does not show.
pub(crate) struct StepScan {
    t0: f64,
    /// Values and slopes at the step's start (slopes only when `slopes`).
    g0: Vec<f64>,
    s0: Vec<f64>,
    slopes: bool,
    /// Values and slopes at the step's end.
    g1: Vec<f64>,
    s1: Vec<f64>,
    /// Values at the current and the previous interior sample.
    g: Vec<f64>,
    g_prev: Vec<f64>,
    /// Rate bound of each open function (0: closed).
    rate: Vec<f64>,
    /// Largest rate of each function seen since [`Self::begin`] (slopes, chords, divided
    /// differences): a fast function stays suspect at a step whose ends are at its extrema.
    peak: Vec<f64>,
    /// The state at the current sample.
    y: Vec<f64>,
    /// Interior samples taken so far (dense-output evaluations besides the slopes).
    pub(crate) samples: usize,
}

impl StepScan {
    pub(crate) fn new() -> Self {
        Self {
            t0: 0.0,
            g0: Vec::new(),
            s0: Vec::new(),
            slopes: false,
            g1: Vec::new(),
            s1: Vec::new(),
            g: Vec::new(),
            g_prev: Vec::new(),
            rate: Vec::new(),
            peak: Vec::new(),
            y: Vec::new(),
            samples: 0,
        }
    }

    /// Start watching at `(t, y)` (the buffers are reused from earlier intervals).
    pub(crate) fn begin(&mut self, t: f64, y: &[f64], fns: &mut dyn Switching) {
        let m = fns.len();
        for v in [
            &mut self.g0,
            &mut self.s0,
            &mut self.g1,
            &mut self.s1,
            &mut self.g,
            &mut self.g_prev,
            &mut self.rate,
            &mut self.peak,
        ] {
            v.clear();
            v.resize(m, 0.0);
        }
        self.y.clear();
        self.y.resize(y.len(), 0.0);
        self.t0 = t;
        self.slopes = false;
        fns.values(t, y, &mut self.g0);
    }

    /// The state at the interior point [`Self::check`] returned.
    pub(crate) fn point(&self) -> &[f64] {
        &self.y
    }

    /// Check the accepted `step` (which starts where the previous one ended, or at
    /// [`Self::begin`]): the first point found past a crossing — `step.t1`, or an interior
    /// point whose (interpolated) state is [`Self::point`] — or `None`, and the scan moves on
    /// to the next step.
    pub(crate) fn check(
        &mut self,
        step: &mut AcceptedStep<'_>,
        fns: &mut dyn Switching,
    ) -> Option<f64> {
        let t1 = step.t1;
        fns.values(t1, step.y, &mut self.g1);
        let end_past = fns.past(t1, step.y, &self.g0, &self.g1);
        let h = t1 - self.t0;
        let interior = if h > 0.0 && self.end_slopes(step, fns) {
            self.march(step, fns)
        } else {
            None
        };
        let hit = interior.or(end_past.then_some(t1));
        if hit.is_none() {
            self.t0 = t1;
            std::mem::swap(&mut self.g0, &mut self.g1);
            std::mem::swap(&mut self.s0, &mut self.s1);
        }
        hit
    }

    /// Slopes at the step's end (and at its start, on the first step): finite differences on
    /// the dense output. False when the dense output is not available.
    fn end_slopes(&mut self, step: &mut AcceptedStep<'_>, fns: &mut dyn Switching) -> bool {
        let (t0, t1) = (self.t0, step.t1);
        let eps = SLOPE_FRACTION * (t1 - t0);
        let tau = t1 - eps;
        // A step too short for a difference at this time's precision has no slopes.
        if !(tau > t0 && tau < t1) || step.interpolate(tau, &mut self.y).is_err() {
            self.slopes = false;
            return false;
        }
        fns.values(tau, &self.y, &mut self.g);
        let d = t1 - tau;
        for ((s, &a), &b) in self.s1.iter_mut().zip(&self.g).zip(&self.g1) {
            *s = (b - a) / d;
        }
        if !self.slopes {
            let tau = t0 + eps;
            if step.interpolate(tau, &mut self.y).is_err() {
                return false;
            }
            fns.values(tau, &self.y, &mut self.g);
            let d = tau - t0;
            for ((s, &a), &b) in self.s0.iter_mut().zip(&self.g0).zip(&self.g) {
                *s = (b - a) / d;
            }
        }
        self.slopes = true;
        true
    }

    /// Open the functions within reach (module docs of [`StepScan`]); whether any is.
    fn open_within_reach(&mut self, h: f64) -> bool {
        let mut any = false;
        for i in 0..self.rate.len() {
            let (a, b) = (self.g0[i], self.g1[i]);
            let chord = (b - a).abs() / h;
            let seen = self.s0[i].abs().max(self.s1[i].abs()).max(chord);
            if seen.is_finite() {
                self.peak[i] = self.peak[i].max(seen);
            }
            let rate = RATE_SAFETY * self.peak[i];
            // A sign change is the end check's; a function without rate cannot move.
            let open =
                a * b > 0.0 && rate > 0.0 && rate.is_finite() && rate * h >= a.abs() + b.abs();
            self.rate[i] = if open { rate } else { 0.0 };
            any |= open;
        }
        any
    }

    /// March the open functions through the step; the first confirmed crossing.
    fn march(&mut self, step: &mut AcceptedStep<'_>, fns: &mut dyn Switching) -> Option<f64> {
        let (t0, t1) = (self.t0, step.t1);
        let h = t1 - t0;
        if !self.open_within_reach(h) {
            return None;
        }
        let floor = MIN_SAMPLE_FRACTION * h;
        let mut tau = t0;
        self.g.copy_from_slice(&self.g0);
        // The spacing floor bounds the samples; the count guards against a floor lost in
        // rounding (a step short against |t|).
        for _ in 0..MAX_SAMPLES_PER_STEP {
            let mut next = f64::INFINITY;
            for i in 0..self.rate.len() {
                let rate = self.rate[i];
                if rate == 0.0 {
                    continue;
                }
                let clear_from = tau + self.g[i].abs() / rate;
                let clear_after = t1 - self.g1[i].abs() / rate;
                if clear_from >= clear_after {
                    self.rate[i] = 0.0;
                } else {
                    next = next.min(clear_from);
                }
            }
            if !next.is_finite() {
                return None;
            }
            let t_prev = tau;
            tau = next.max(tau + floor);
            if tau <= t_prev || tau >= t1 || step.interpolate(tau, &mut self.y).is_err() {
                return None;
            }
            self.samples += 1;
            std::mem::swap(&mut self.g, &mut self.g_prev);
            fns.values(tau, &self.y, &mut self.g);
            let mut changed = false;
            for i in 0..self.rate.len() {
                if self.rate[i] == 0.0 {
                    continue;
                }
                let slope = (self.g[i] - self.g_prev[i]).abs() / (tau - t_prev);
                if slope.is_finite() {
                    self.peak[i] = self.peak[i].max(slope);
                    self.rate[i] = self.rate[i].max(RATE_SAFETY * slope);
                }
                changed |= self.g0[i] * self.g[i] <= 0.0;
            }
            if changed && fns.past(tau, &self.y, &self.g0, &self.g) {
                return Some(tau);
            }
        }
        None
    }
}

impl Default for StepScan {
    fn default() -> Self {
        Self::new()
    }
}
