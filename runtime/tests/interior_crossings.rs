//! Zero crossings that cross and re-cross within one integrator step (the step scan of
//! `runtime/src/events.rs`), against analytic event times: an IF on `SIN(w TIME) > c` whose
//! period is shorter than the steps the integrator takes with the branch locked, an IF and a
//! CONTINUE UNTIL on a state that touches its threshold only inside one step.

mod gpm;

use gmpc_runtime::RunOutcome;
use gpm::column;

fn simulate(text: &str) -> RunOutcome {
    gpm::simulate(&gpm::compiled("model.gpm", text))
}

/// Rows whose time repeats: the (before, after) pairs of events.
fn repeated_times(o: &RunOutcome) -> Vec<f64> {
    let t = o.trajectory.times();
    t.windows(2)
        .filter(|w| w[0] == w[1])
        .map(|w| w[0])
        .collect()
}

const PULSE: &str = r#"
# x counts the time SIN(w TIME) spends above c: windows of 0.2838 / w every period 2 pi / w.
# w = 100: a period of 0.063, windows of 0.0028.
TYPE
  Duration = 0.0 : -1E6 : 1E6 UNIT = "s"
  Fraction = 0.0 : -1E6 : 1E6
END
MODEL Pulse
  PARAMETER
    w AS REAL DEFAULT 100.0 UNIT = "1/s"
    c AS REAL DEFAULT 0.99
  VARIABLE
    x AS Duration
    F AS Fraction
  EQUATION
    $x = F ;
    IF SIN(w * TIME) > c THEN
      F = 1 ;
    ELSE
      F = 0 ;
    END
END
PROCESS Pulses
  UNIT P AS Pulse
  INITIAL P.x = 0 ;
  SOLUTIONPARAMETERS
    RelTol := 1E-8 ;  AbsTol := 1E-10 ;  ReportingInterval := 5 ;  EndTime := 20 ;
END
"#;

/// The switch times of `SIN(w t) > c` in `(0, end)`: on at `asin(c)`, off at `pi - asin(c)`
/// (phases of `w t` modulo `2 pi`).
fn sine_switches(w: f64, c: f64, end: f64) -> Vec<f64> {
    let (on, off) = (c.asin(), std::f64::consts::PI - c.asin());
    let period = std::f64::consts::TAU;
    let mut out = Vec::new();
    for k in 0.. {
        let base = k as f64 * period;
        if (base + on) / w >= end {
            break;
        }
        out.push((base + on) / w);
        if (base + off) / w < end {
            out.push((base + off) / w);
        }
    }
    out
}

#[test]
fn the_locked_branch_lets_the_integrator_step_over_whole_periods() {
    // The premise of the next test: with c above the sine's reach nothing switches, and the
    // integrator takes fewer steps than the run has periods of SIN(10 TIME).
    let o = simulate(&PULSE.replace("DEFAULT 0.99", "DEFAULT 2.0"));
    assert!(o.error.is_none(), "{:?}", o.error);
    assert!(repeated_times(&o).is_empty());
    let periods = 20.0 * 100.0 / std::f64::consts::TAU;
    assert!(
        (o.statistics.steps as f64) < periods,
        "{} steps for {periods:.1} periods",
        o.statistics.steps
    );
}

#[test]
fn an_if_on_a_sine_shorter_than_the_steps_switches_at_every_window() {
    let o = simulate(PULSE);
    assert!(o.error.is_none(), "{:?}", o.error);
    let expected = sine_switches(100.0, 0.99, 20.0);
    let events = repeated_times(&o);
    assert_eq!(
        events.len(),
        expected.len(),
        "events {events:?}, expected {expected:?}"
    );
    for (e, x) in events.iter().zip(&expected) {
        assert!((e - x).abs() < 1e-8, "switch at {e}, analytic {x}");
    }
    assert_eq!(o.switches, expected.len());
    // x(20): the time spent in the windows.
    let on_time: f64 = expected.chunks(2).map(|p| p[1] - p[0]).sum();
    let x = column(&o, "P.x");
    assert!(
        (x[x.len() - 1] - on_time).abs() < 1e-7,
        "x(20) = {}, analytic {on_time}",
        x[x.len() - 1]
    );
}

const PARABOLA: &str = r#"
# x = TIME (2 - TIME) peaks at 1 at TIME = 1: above 1 - d^2 only within 1 +- d (d = 0.01).
TYPE
  Height = 0.0 : -1E6 : 1E6
  Duration = 0.0 : -1E6 : 1E6 UNIT = "s"
END
MODEL Arc
  PARAMETER
    a AS REAL DEFAULT 2.0 UNIT = "1/s"
    b AS REAL DEFAULT 2.0 UNIT = "1/s2"
  VARIABLE
    x AS Height
    y AS Duration
    F AS Height
  EQUATION
    $x = a - b * TIME ;
    $y = F ;
    IF x > 0.9999 THEN
      F = 1 ;
    ELSE
      F = 0 ;
    END
END
PROCESS Fly
  UNIT P AS Arc
  INITIAL
    P.x = 0 ;
    P.y = 0 ;
  SOLUTIONPARAMETERS
    RelTol := 1E-8 ;  AbsTol := 1E-10 ;  ReportingInterval := 10 ;  EndTime := 10 ;
END
"#;

/// x is integrated to RelTol 1e-8 and crosses 0.9999 with slope 0.02: the crossing times are
/// good to about 1e-8 / 0.02 = 5e-7 (the located point itself is exact on the integrated x).
const TIME_TOL: f64 = 1e-6;

#[test]
fn an_if_on_a_state_above_its_threshold_only_inside_one_step_switches_twice() {
    // The dense output of each integrator: BDF's history polynomial, the Runge-Kutta methods'
    // stage interpolants.
    for solver in ["bdf", "esdirk34", "trbdf2"] {
        let text = PARABOLA.replace(
            "EndTime := 10 ;",
            &format!("EndTime := 10 ;  Solver := \"{solver}\" ;"),
        );
        let o = simulate(&text);
        assert!(o.error.is_none(), "{solver}: {:?}", o.error);
        let events = repeated_times(&o);
        assert_eq!(events.len(), 2, "{solver}: events {events:?}");
        assert!(
            (events[0] - 0.99).abs() < TIME_TOL,
            "{solver}: on at {}",
            events[0]
        );
        assert!(
            (events[1] - 1.01).abs() < TIME_TOL,
            "{solver}: off at {}",
            events[1]
        );
        let (t, x) = (o.trajectory.times(), column(&o, "P.x"));
        for e in &events {
            let k = t.iter().position(|s| s == e).unwrap();
            assert!((x[k] - 0.9999).abs() < 1e-8, "{solver}: x at {e}: {}", x[k]);
        }
        let y = column(&o, "P.y");
        assert!(
            (y[y.len() - 1] - 0.02).abs() < 2.0 * TIME_TOL,
            "{solver}: y(10) = {}",
            y[y.len() - 1]
        );
    }
}

fn until(condition: &str) -> String {
    PARABOLA.replace(
        "ReportingInterval := 10 ;  EndTime := 10 ;\n",
        &format!(
            "ReportingInterval := 10 ;  EndTime := 10 ;\n  SCHEDULE\n    CONTINUE UNTIL {condition}\n"
        ),
    )
}

#[test]
fn continue_until_a_level_touched_only_inside_one_step_stops_at_its_first_crossing() {
    for condition in [
        "P.x >= 0.9999",
        "P.x = 0.9999",
        "P.x > 0.9999 AND TIME > 0.5",
    ] {
        let o = simulate(&until(condition));
        assert!(o.error.is_none(), "{condition}: {:?}", o.error);
        assert!(
            (o.time - 0.99).abs() < TIME_TOL,
            "{condition}: stopped at {}, analytic 0.99",
            o.time
        );
        let x = column(&o, "P.x");
        assert!(
            (x[x.len() - 1] - 0.9999).abs() < 1e-8,
            "{condition}: x at the stop {}",
            x[x.len() - 1]
        );
    }
}

#[test]
fn continue_until_a_level_never_reached_runs_to_end_time() {
    // The peak 1 stays below the level: no false root from the interior samples.
    let o = simulate(&until("P.x >= 1.0001"));
    assert!(o.error.is_some(), "a root was reported at {}", o.time);
    assert!((o.time - 10.0).abs() < 1e-9, "ended at {}", o.time);
}
