//! IF equations switching at their zero crossings (mode locking, event location,
//! re-initialisation) and CONTINUE UNTIL with a controller's zero-order-hold moves, against
//! analytic solutions.

mod gpm;

use gmpc_runtime::{CompiledDae, RunError, RunOutcome, RunSettings, SampleHook, run_with_hook};
use gpm::{column, compiled, simulate};

fn case(name: &str) -> String {
    let path = format!("{}/../tests/cases/{name}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// Rows whose time repeats: the (before, after) pairs of events.
fn repeated_times(o: &RunOutcome) -> Vec<f64> {
    let t = o.trajectory.times();
    t.windows(2)
        .filter(|w| w[0] == w[1])
        .map(|w| w[0])
        .collect()
}

/// The weir tank of `tests/cases/tank_weir.gpm`.
mod weir {
    pub const A: f64 = 2.0;
    pub const K: f64 = 0.5;
    pub const HW: f64 = 1.0;
    pub const H0: f64 = 0.45;
    pub const FIN: f64 = 0.3;
    pub const T_C: f64 = (HW - H0) * A / FIN;

    pub fn h(t: f64) -> f64 {
        if t <= T_C {
            H0 + FIN * t / A
        } else {
            HW + FIN / K * (1.0 - (-K * (t - T_C) / A).exp())
        }
    }
}

#[test]
fn weir_overflow_starts_at_the_analytic_crossing_and_follows_the_solution() {
    let p = compiled("tank_weir.gpm", &case("tank_weir.gpm"));
    let o = simulate(&p);
    assert!(o.error.is_none(), "{:?}", o.error);
    let (t, h, fout) = (
        o.trajectory.times().to_vec(),
        column(&o, "T.h"),
        column(&o, "T.Fout"),
    );
    // Two events: the crest at t_c (located), the RESET at 8 (an input switching the IF).
    let events = repeated_times(&o);
    assert_eq!(events.len(), 2, "event rows at {events:?}");
    assert!(
        (events[0] - weir::T_C).abs() < 1e-9,
        "crossing at {} (analytic {})",
        events[0],
        weir::T_C
    );
    assert_eq!(events[1], 8.0);
    assert_eq!(o.switches, 2);
    let csv = o.trajectory.to_csv();
    let at_event = format!("\n{},", events[0]);
    assert_eq!(
        csv.matches(&at_event).count(),
        2,
        "two CSV rows at the crossing"
    );
    let k = t.iter().position(|&s| s == events[0]).unwrap();
    assert!(
        (h[k] - weir::HW).abs() < 1e-9,
        "h at the crossing: {}",
        h[k]
    );
    assert_eq!(fout[k], 0.0, "before the switch: below the crest");
    assert!(
        fout[k + 1].abs() < 1e-9,
        "after: k (h - hw) = 0 at the crest"
    );
    let mut worst: f64 = 0.0;
    let reset = t.iter().position(|&s| s == 8.0).unwrap();
    for (i, (&ti, &hi)) in t.iter().zip(&h).enumerate() {
        if i <= reset {
            worst = worst.max((hi - weir::h(ti)).abs());
            let expected = if ti > weir::T_C || (ti == weir::T_C && i > k) {
                weir::K * (weir::h(ti) - weir::HW)
            } else {
                0.0
            };
            assert!(
                (fout[i] - expected).abs() < 1e-6,
                "Fout({ti}) = {}",
                fout[i]
            );
        }
    }
    assert!(worst < 1e-6, "max |h - analytic| = {worst:e}");
    // The grid stays anchored after the off-grid event.
    for g in [4.0, 4.5, 7.5] {
        assert!(t.contains(&g), "grid row {g} missing: {t:?}");
    }
    // After the RESET Fin = 0: the weir is off (Fin > 0 is false), h is held.
    let h8 = weir::h(8.0);
    let last = h.len() - 1;
    assert_eq!(t[last], 10.0);
    assert!(
        (h[last] - h8).abs() < 1e-6,
        "h(10) = {}, h(8) = {h8}",
        h[last]
    );
    assert_eq!(fout[last], 0.0);
}

#[test]
fn without_the_switch_the_locked_branch_would_be_extrapolated() {
    // A crest above the run's reach: the mode never flips, and no event row appears.
    let text =
        case("tank_weir.gpm").replace("DEFAULT 1.0 UNIT = \"m\"", "DEFAULT 50.0 UNIT = \"m\"");
    let o = simulate(&compiled("tank_high_weir.gpm", &text));
    assert!(o.error.is_none(), "{:?}", o.error);
    assert_eq!(repeated_times(&o), vec![8.0], "only the RESET row pair");
    assert_eq!(o.switches, 1, "Fin > 0 turns false at the RESET");
    let h = column(&o, "T.h");
    let t = o.trajectory.times();
    let k = t.iter().position(|&s| s == 8.0).unwrap();
    assert!((h[k] - (weir::H0 + weir::FIN * 8.0 / weir::A)).abs() < 1e-7);
}

const RELAY: &str = r#"
# A relay oscillator x'' = -a sgn(x): the force jumps at every zero crossing of x.
TYPE
  Position = 0.0 : -1E6 : 1E6 UNIT = "m"
  Velocity = 0.0 : -1E6 : 1E6 UNIT = "m/s"
  Acceleration = 0.0 : -1E6 : 1E6 UNIT = "m/s2"
END
MODEL Relay
  PARAMETER
    a AS REAL DEFAULT 2.0 UNIT = "m/s2"
  VARIABLE
    x AS Position
    v AS Velocity
    F AS Acceleration
  EQUATION
    $x = v ;
    $v = F ;
    IF NOT (x <= 0) THEN
      F = -a ;
    ELSE
      F = a ;
    END
END
PROCESS Oscillate
  UNIT R AS Relay
  INITIAL
    R.x = 1.3 ;
    R.v = 0 ;
  SOLUTIONPARAMETERS
    RelTol := 1E-10 ;  AbsTol := 1E-12 ;  ReportingInterval := 0.25 ;  EndTime := 10 ;
END
"#;

/// x(t) of the relay oscillator from x = A, v = 0 (a quarter period `q = sqrt(2 A / a)`).
fn relay_x(t: f64, amplitude: f64, a: f64) -> f64 {
    let q = (2.0 * amplitude / a).sqrt();
    // Phase within the period 4q: the parabola around each extremum.
    let s = t.rem_euclid(4.0 * q);
    if s <= q {
        amplitude - 0.5 * a * s * s
    } else if s <= 3.0 * q {
        let d = s - 2.0 * q;
        -amplitude + 0.5 * a * d * d
    } else {
        let d = s - 4.0 * q;
        amplitude - 0.5 * a * d * d
    }
}

#[test]
fn relay_switches_at_every_zero_crossing_with_the_analytic_period() {
    let o = simulate(&compiled("relay.gpm", RELAY));
    assert!(o.error.is_none(), "{:?}", o.error);
    let (amplitude, a) = (1.3f64, 2.0f64);
    let q = (2.0 * amplitude / a).sqrt();
    let events = repeated_times(&o);
    let expected: Vec<f64> = (0..)
        .map(|i| (2 * i + 1) as f64 * q)
        .take_while(|&t| t < 10.0)
        .collect();
    assert_eq!(events.len(), expected.len(), "events {events:?}");
    for (e, x) in events.iter().zip(&expected) {
        assert!((e - x).abs() < 1e-7, "switch at {e}, analytic {x}");
    }
    assert_eq!(o.switches, expected.len());
    let (t, x, f) = (
        o.trajectory.times().to_vec(),
        column(&o, "R.x"),
        column(&o, "R.F"),
    );
    let mut worst: f64 = 0.0;
    for (&ti, &xi) in t.iter().zip(&x) {
        worst = worst.max((xi - relay_x(ti, amplitude, a)).abs());
    }
    assert!(worst < 1e-6, "max |x - analytic| = {worst:e}");
    // The force jumps between the two rows of each event.
    let k = t.iter().position(|&s| s == events[0]).unwrap();
    assert_eq!((f[k], f[k + 1]), (-2.0, 2.0));
}

#[test]
fn crossings_are_watched_at_every_step_not_only_at_reporting_points() {
    // A reporting interval of 5 holds two switches (the half period is 2.28): a check at the
    // reporting points only would see x > 0 at t = 5 as before and miss both.
    let text = RELAY.replace("ReportingInterval := 0.25", "ReportingInterval := 5");
    let o = simulate(&compiled("relay_coarse.gpm", &text));
    assert!(o.error.is_none(), "{:?}", o.error);
    let q = (2.0f64 * 1.3 / 2.0).sqrt();
    let events = repeated_times(&o);
    assert_eq!(events.len(), 4, "{events:?}");
    for (i, e) in events.iter().enumerate() {
        let expected = (2 * i + 1) as f64 * q;
        assert!(
            (e - expected).abs() < 1e-7,
            "switch {i} at {e}, analytic {expected}"
        );
    }
    let x = column(&o, "R.x");
    let t = o.trajectory.times();
    let k = t.iter().position(|&s| s == 10.0).unwrap();
    assert!(
        (x[k] - relay_x(10.0, 1.3, 2.0)).abs() < 1e-6,
        "x(10) = {}",
        x[k]
    );
}

const WEIR_ARRAY: &str = r#"
# Three weir tanks in a FOR loop, crests at hw0 + dh i: one IF (one mode) per element.
TYPE
  Level = 0.5 : 0.0 : 100.0 UNIT = "m"
  VolFlow = 0.0 : -100.0 : 100.0 UNIT = "m3/s"
END
MODEL Weirs
  PARAMETER
    A AS REAL DEFAULT 2.0 UNIT = "m2"
    k AS REAL DEFAULT 0.5 UNIT = "m2/s"
    hw0 AS REAL DEFAULT 0.6 UNIT = "m"
    dh AS REAL DEFAULT 0.25 UNIT = "m"
    Fin AS REAL DEFAULT 0.3 UNIT = "m3/s"
  VARIABLE
    h AS ARRAY(3) OF Level
    Fout AS ARRAY(3) OF VolFlow
  EQUATION
    FOR i := 1 TO 3 DO
      A * $h(i) = Fin - Fout(i) ;
      IF h(i) > hw0 + dh * i THEN
        Fout(i) = k * (h(i) - hw0 - dh * i) ;
      ELSE
        Fout(i) = 0 * k * h(i) ;
      END
    END
END
PROCESS Fill
  UNIT W AS Weirs
  INITIAL
    FOR i := 1 TO 3 DO
      W.h(i) = 0.45 ;
    END
  SOLUTIONPARAMETERS
    RelTol := 1E-10 ;  AbsTol := 1E-12 ;  ReportingInterval := 1 ;  EndTime := 12 ;
END
"#;

#[test]
fn if_equations_inside_for_loops_switch_element_by_element() {
    let o = simulate(&compiled("weirs.gpm", WEIR_ARRAY));
    assert!(o.error.is_none(), "{:?}", o.error);
    let events = repeated_times(&o);
    let (a, fin, h0) = (2.0, 0.3, 0.45);
    let expected: Vec<f64> = (1..=3)
        .map(|i| (0.6 + 0.25 * i as f64 - h0) * a / fin)
        .collect();
    assert_eq!(events.len(), 3, "{events:?}");
    for (e, x) in events.iter().zip(&expected) {
        assert!((e - x).abs() < 1e-8, "switch at {e}, analytic {x}");
    }
    assert_eq!(o.switches, 3);
}

const CHATTER: &str = r#"
TYPE
  Position = 0.0 : -1E6 : 1E6 UNIT = "m"
  Velocity = 0.0 : -1E6 : 1E6 UNIT = "m/s"
END
MODEL Chatter
  PARAMETER
    r AS REAL DEFAULT 1.0 UNIT = "m/s"
  VARIABLE
    x AS Position
    F AS Velocity
  EQUATION
    $x = F ;
    IF x > 0 THEN
      F = -r ;
    ELSE
      F = r ;
    END
END
PROCESS Run
  UNIT C AS Chatter
  INITIAL C.x = 1 ;
  SOLUTIONPARAMETERS
    ReportingInterval := 0.5 ;  EndTime := 5 ;
END
"#;

#[test]
fn a_relay_without_hysteresis_on_an_integrator_is_a_clear_chattering_error() {
    let o = simulate(&compiled("chatter.gpm", CHATTER));
    let Some(
        e @ RunError::Chattering {
            time, condition, ..
        },
    ) = &o.error
    else {
        panic!("expected Chattering, got {:?}", o.error)
    };
    assert!((time - 1.0).abs() < 1e-6, "at t = {time}");
    assert!(condition.contains("C.x > 0"), "{condition}");
    let message = e.to_string();
    assert!(message.contains("chatters"), "{message}");
    assert!(e.hint().unwrap().contains("hysteresis"));
    assert!(e.span().is_some());
    // The rows up to the chattering are kept.
    assert!(o.trajectory.times().contains(&0.5));
}

/// A proportional level controller with zero-order hold, sampling every `period` from t = 0:
/// `Fin = bias + gain (set_point - h)`, `h` the first state.
struct LevelController {
    period: f64,
    gain: f64,
    bias: f64,
    set_point: f64,
    next: f64,
    samples: Vec<f64>,
}

impl SampleHook for LevelController {
    fn activate(&mut self, _index: u32, _t: f64) -> Result<(), String> {
        Ok(())
    }
    fn deactivate(&mut self, _index: u32, _t: f64) {}
    fn set_target(&mut self, _: u32, _: u32, _: f64) -> Result<(), String> {
        Ok(())
    }
    fn next_sample(&self) -> Option<f64> {
        Some(self.next)
    }
    fn sample(&mut self, t: f64, y: &[f64], inputs: &mut [f64]) -> Result<(), String> {
        self.samples.push(t);
        inputs[0] = self.bias + self.gain * (self.set_point - y[0]);
        self.next = self.period * (self.samples.len() as f64);
        Ok(())
    }
}

/// The tank of `tests/cases/tank_reset.gpm` under the level controller, with a CONTINUE UNTIL.
fn controlled_tank(level: f64) -> String {
    case("tank_reset.gpm").replace(
        "    SEQUENCE\n      CONTINUE FOR 5\n      RESET T.Fin := OLD(T.Fin) + 0.5 ; END\n      MESSAGE \"inflow stepped\"\n      CONTINUE UNTIL T.h > 2.5\n",
        &format!("    SEQUENCE\n      CONTINUE UNTIL T.h > {level}\n"),
    )
}

#[test]
fn continue_until_with_an_active_controller_stops_at_the_root_between_two_samples() {
    let (a, k, period, gain, bias, set_point, level) = (2.0, 0.5, 0.3, 1.5, 1.0, 2.0, 1.9);
    let text = controlled_tank(level);
    assert!(text.contains("CONTINUE UNTIL T.h > 1.9"), "{text}");
    let p = compiled("tank_controlled.gpm", &text);
    let model = CompiledDae::new(&p.dae).unwrap();
    let settings = RunSettings::from_procedure(&p.procedure).unwrap();
    let mut hook = LevelController {
        period,
        gain,
        bias,
        set_point,
        next: 0.0,
        samples: Vec::new(),
    };
    let o = run_with_hook(
        &model,
        &p.procedure,
        &settings,
        &mut |_| {},
        Some(&mut hook),
    );
    assert!(o.error.is_none(), "{:?}", o.error);
    // Reference: the tank's exact solution between samples, input held.
    let (mut t_j, mut h_j) = (0.0f64, 1.0f64);
    let root = loop {
        let fin = bias + gain * (set_point - h_j);
        let h_ss = fin / k;
        let h_next = h_ss + (h_j - h_ss) * (-k * period / a).exp();
        if h_next > level {
            break t_j + (a / k) * ((h_j - h_ss) / (level - h_ss)).ln();
        }
        (t_j, h_j) = (t_j + period, h_next);
        assert!(t_j < 100.0, "the reference never reaches the level");
    };
    let phase = (root / period).fract();
    assert!(
        (0.05..0.95).contains(&phase),
        "the root {root} should fall between samples"
    );
    // The run: UNTIL stopped at the root, then CONTINUE FOR 2 (STOP ends the run).
    let times = o.trajectory.times();
    let stop = times
        .iter()
        .copied()
        .find(|&t| (t - root).abs() < 1e-3)
        .unwrap_or_else(|| panic!("no row near the root {root}: {times:?}"));
    assert!(
        (stop - root).abs() < 1e-6,
        "stopped at {stop}, analytic root {root}"
    );
    assert!((o.time - (root + 2.0)).abs() < 1e-9, "ended at {}", o.time);
    // The samples: every `period` from 0, none skipped or repeated across the stop.
    for (i, &ts) in hook.samples.iter().enumerate() {
        assert!(
            (ts - period * i as f64).abs() < 1e-9,
            "sample {i} at {ts}: {:?}",
            hook.samples
        );
    }
    assert_eq!(
        hook.samples.len(),
        ((root + 2.0) / period).ceil() as usize,
        "{:?}",
        hook.samples
    );
    let h = column(&o, "T.h");
    let k_stop = times.iter().position(|&t| t == stop).unwrap();
    assert!(
        (h[k_stop] - level).abs() < 1e-7,
        "h at the stop: {}",
        h[k_stop]
    );
}

#[test]
fn locked_modes_fix_the_branch_of_residual_and_jacobian() {
    use gmpc_runtime::SemiExplicitDae;
    let p = compiled("tank_weir.gpm", &case("tank_weir.gpm"));
    let model = CompiledDae::new(&p.dae).unwrap();
    // `h > hw AND Fin > 0`: two modes, both reading variables or inputs.
    assert_eq!(model.n_modes(), 2);
    assert!((0..2).all(|k| model.mode_is_switched(k)));
    let texts: Vec<&str> = (0..2).map(|k| model.mode_text(k)).collect();
    assert!(texts.contains(&"T.h > T.hw"), "{texts:?}");
    assert_eq!(model.system().states.len(), 1, "y = [h; $h; Fout]");
    // Above the crest with Fout = 0.1: live, the weir branch Fout = k (h - hw) = 0.25 holds.
    let (t, y, u) = (0.0, [1.5, 0.0, 0.1], [0.3]);
    let mut truth = [false; 2];
    let mut switch = [0.0; 2];
    model.evaluate_modes(t, &y, &u, &mut truth, &mut switch);
    assert_eq!(truth, [true, true]);
    let hw_k = texts.iter().position(|s| *s == "T.h > T.hw").unwrap();
    assert!(
        (switch[hw_k] - 0.5).abs() < 1e-15,
        "h - hw = {}",
        switch[hw_k]
    );
    let n = model.n_differential() + model.n_algebraic();
    let mut live = vec![0.0; n];
    model.residual(t, &y, &u, &mut live);
    // Locked below the crest, the residual is that of Fout = 0 at the same point.
    let mut below = [true; 2];
    below[hw_k] = false;
    model.lock_modes(&below).unwrap();
    assert_eq!(model.locked_modes(), Some(below.to_vec()));
    let mut locked = vec![0.0; n];
    model.residual(t, &y, &u, &mut locked);
    let fout_row = (0..n)
        .find(|&r| (live[r] - locked[r]).abs() > 1e-12)
        .expect("the IF row differs");
    assert!(
        (live[fout_row].abs() - 0.15).abs() < 1e-12 && (locked[fout_row].abs() - 0.1).abs() < 1e-12,
        "live {live:?}, locked {locked:?}"
    );
    // The Jacobian follows the lock: ∂/∂h of the IF row is -k live, 0 locked (0·k·h).
    let pattern = model.jacobian_pattern();
    let mut values = vec![0.0; pattern.len()];
    model.jacobian_values(t, &y, &u, &mut values);
    let entry = pattern
        .iter()
        .position(|&(r, c)| r == fout_row && c == 0)
        .expect("∂F/∂h in the pattern");
    assert_eq!(values[entry], 0.0);
    model.unlock_modes();
    assert_eq!(model.locked_modes(), None);
    model.jacobian_values(t, &y, &u, &mut values);
    assert!(
        (values[entry].abs() - 0.5).abs() < 1e-15,
        "{}",
        values[entry]
    );
    // A wrong mode count is refused.
    assert!(model.lock_modes(&[true]).is_err());
}

const NO_CONSISTENT_BRANCH: &str = r#"
# At x = 0 the ELSE branch sets z = 1, which makes the OR true, whose THEN branch sets z = -1,
# which makes it false again: no branch is consistent at that instant.
TYPE
  Position = 0.0 : -1E6 : 1E6 UNIT = "m"
END
MODEL Flip
  PARAMETER
    r AS REAL DEFAULT 1.0 UNIT = "m/s"
    one AS REAL DEFAULT 1.0 UNIT = "m"
  VARIABLE
    x, z AS Position
  EQUATION
    $x = -r ;
    IF x > 0 * one OR z > 0 * one THEN
      z = -one ;
    ELSE
      z = one ;
    END
END
PROCESS Run
  UNIT F AS Flip
  INITIAL F.x = 1 ;
  SOLUTIONPARAMETERS
    ReportingInterval := 0.25 ;  EndTime := 3 ;
END
"#;

#[test]
fn branches_without_a_consistent_choice_at_the_switch_are_an_error_at_that_instant() {
    let o = simulate(&compiled("flip.gpm", NO_CONSISTENT_BRANCH));
    let Some(
        e @ RunError::Chattering {
            time,
            condition,
            window,
            ..
        },
    ) = &o.error
    else {
        panic!("expected Chattering, got {:?}", o.error)
    };
    assert!((time - 1.0).abs() < 1e-9, "at t = {time}");
    assert_eq!(*window, 0.0, "at one instant");
    assert!(condition.contains("F.z > "), "{condition}");
    assert!(e.to_string().contains("no consistent branch"), "{e}");
    assert!(
        o.trajectory.times().contains(&0.75),
        "rows before the switch kept"
    );
}
