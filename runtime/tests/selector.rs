//! SELECTOR / CASE / SWITCH TO at run time: the thermostat of `examples/thermostat.gpm`
//! against its closed-form trajectory (switch times and levels to 1e-8), the hysteresis an IF
//! cannot give, INITIALSELECTOR and RESET of a selector, and chattering caught as for IF.

mod gpm;

use gmpc_compiler::CompiledProcess;
use gmpc_runtime::{RunError, RunOutcome};
use gpm::column;

const THERMOSTAT: &str = include_str!("../../examples/thermostat.gpm");

/// Closed form of the example: Off `h' = F/A`, On `h' = (F - k h)/A` (towards `F/k`).
const A: f64 = 2.0;
const F: f64 = 0.4;
const K: f64 = 0.8;
const H_HIGH: f64 = 2.0;
const H_LOW: f64 = 1.0;

/// `src` with the first `from` replaced by `to` (which must occur).
fn edit(src: &str, from: &str, to: &str) -> String {
    assert!(src.contains(from), "`{from}` not in the model");
    src.replacen(from, to, 1)
}

fn compiled(text: &str) -> CompiledProcess {
    gpm::compiled("thermostat.gpm", text)
}

fn simulate(text: &str) -> RunOutcome {
    gpm::simulate(&compiled(text))
}

/// One segment of the analytic trajectory: from `t0` at level `h0` in state `on`.
#[derive(Clone, Copy, Debug)]
struct Segment {
    t0: f64,
    h0: f64,
    on: bool,
}

impl Segment {
    fn h(self, t: f64) -> f64 {
        let s = t - self.t0;
        if self.on {
            F / K + (self.h0 - F / K) * (-K * s / A).exp()
        } else {
            self.h0 + F / A * s
        }
    }

    /// When the segment's SWITCH TO fires.
    fn end(self) -> f64 {
        if self.on {
            self.t0 + A / K * ((self.h0 - F / K) / (H_LOW - F / K)).ln()
        } else {
            self.t0 + (H_HIGH - self.h0) * A / F
        }
    }
}

/// The segments from `(t0, h0, on)` up to `t_end`.
fn segments(t0: f64, h0: f64, on: bool, t_end: f64) -> Vec<Segment> {
    let mut out = vec![Segment { t0, h0, on }];
    loop {
        let last = *out.last().unwrap();
        let t = last.end();
        if t >= t_end {
            return out;
        }
        let h = if last.on { H_LOW } else { H_HIGH };
        out.push(Segment {
            t0: t,
            h0: h,
            on: !last.on,
        });
    }
}

/// Rows whose time repeats: the (before, after) pairs of events.
fn event_times(o: &RunOutcome) -> Vec<f64> {
    let t = o.trajectory.times();
    t.windows(2)
        .filter(|w| w[0] == w[1])
        .map(|w| w[0])
        .collect()
}

/// Every row against the segments: level to `tol`, and the selector (1 Off, 2 On) of the
/// segment the row belongs to (the first row of an event pair is the old state).
fn assert_follows(o: &RunOutcome, segs: &[Segment], tol: f64) {
    let (t, h, pump) = (
        o.trajectory.times().to_vec(),
        column(o, "T.h"),
        column(o, "T.Pump"),
    );
    let mut seg = 0;
    for i in 0..t.len() {
        let after_event = i > 0 && t[i - 1] == t[i];
        if after_event {
            seg += 1;
        }
        let s = segs[seg];
        assert!(
            (h[i] - s.h(t[i])).abs() < tol,
            "row {i}: h({}) = {} vs analytic {}",
            t[i],
            h[i],
            s.h(t[i])
        );
        assert_eq!(
            pump[i],
            if s.on { 2.0 } else { 1.0 },
            "row {i} at t = {}",
            t[i]
        );
    }
    assert_eq!(seg + 1, segs.len(), "all segments seen");
}

#[test]
fn the_pump_switches_at_the_closed_form_times_and_the_level_follows_the_solution() {
    let o = simulate(THERMOSTAT);
    assert!(o.error.is_none(), "{:?}", o.error);
    let segs = segments(0.0, 0.5, false, 30.0);
    let events = event_times(&o);
    let expected: Vec<f64> = segs[1..].iter().map(|s| s.t0).collect();
    assert_eq!(events.len(), 6, "events at {events:?}");
    assert_eq!(events.len(), expected.len());
    for (e, x) in events.iter().zip(&expected) {
        assert!((e - x).abs() < 1e-8, "switch at {e}, analytic {x}");
    }
    // 7.5 s of filling, then 2.5 ln 3 s of pumping.
    assert!((expected[0] - 7.5).abs() < 1e-12);
    assert!((expected[1] - (7.5 + 2.5 * 3f64.ln())).abs() < 1e-12);
    assert_follows(&o, &segs, 1e-8);
    assert_eq!(o.switches, 6);
    // The algebraic variable of the new branch is re-solved at each event: Fout = k h in On.
    let (h, fout, pump) = (
        column(&o, "T.h"),
        column(&o, "T.Fout"),
        column(&o, "T.Pump"),
    );
    for i in 0..h.len() {
        let expected = if pump[i] == 2.0 { K * h[i] } else { 0.0 };
        assert!((fout[i] - expected).abs() < 1e-9, "row {i}");
    }
}

#[test]
fn inside_the_band_the_selector_keeps_its_state_where_an_if_would_not() {
    let o = simulate(THERMOSTAT);
    let (t, h, pump) = (
        o.trajectory.times().to_vec(),
        column(&o, "T.h"),
        column(&o, "T.Pump"),
    );
    // Rows strictly inside the band, in both states: the same level, different equations.
    let band: Vec<usize> = (0..t.len()).filter(|&i| h[i] > 1.2 && h[i] < 1.8).collect();
    let off = band.iter().filter(|&&i| pump[i] == 1.0).count();
    let on = band.iter().filter(|&&i| pump[i] == 2.0).count();
    assert!(
        off >= 3 && on >= 1,
        "{off} Off and {on} On rows in the band"
    );
    // The same model with IF on the level (switching at hHigh both ways) never pumps below
    // hHigh: the band is where the two formulations differ.
    let with_if = edit(
        &edit(
            THERMOSTAT,
            "    CASE Pump OF\n      WHEN Off :\n        Fout = 0 ;\n        SWITCH TO On IF h > hHigh ;\n      WHEN On :\n        Fout = k * h ;\n        SWITCH TO Off IF h < hLow ;\n    END",
            "    IF h > hHigh THEN\n      Fout = k * h ;\n    ELSE\n      Fout = 0 ;\n    END",
        ),
        "  SELECTOR\n    Pump AS (Off, On) DEFAULT Off\n",
        "",
    );
    let with_if = edit(&with_if, "  INITIALSELECTOR\n    T.Pump := Off ;\n", "");
    let p = simulate(&with_if);
    // With IF the level is held at the threshold by switching (chattering) or stays above it:
    // it is never pumped down into the band.
    if p.error.is_none() {
        let (t_if, h_if) = (p.trajectory.times().to_vec(), column(&p, "T.h"));
        assert!(
            t_if.iter().zip(&h_if).all(|(&t, &h)| t < 7.6 || h > 1.8),
            "an IF pumped down into the band"
        );
    } else {
        assert!(
            matches!(p.error, Some(RunError::Chattering { .. })),
            "{:?}",
            p.error
        );
    }
}

#[test]
fn initialselector_and_reset_set_the_state() {
    // Start pumping at h = 1.5: the pump stops at 2.5 ln 2 s.
    let src = edit(THERMOSTAT, "T.Pump := Off ;", "T.Pump := On ;");
    let src = edit(&src, "T.h = 0.5 ;", "T.h = 1.5 ;");
    let o = simulate(&src);
    assert!(o.error.is_none(), "{:?}", o.error);
    let segs = segments(0.0, 1.5, true, 30.0);
    assert!((segs[1].t0 - 2.5 * 2f64.ln()).abs() < 1e-12);
    assert_follows(&o, &segs, 1e-8);
    // RESET T.Pump := On at t = 3 (h = 1.1): it pumps until h = 1, 2.5 ln 1.2 s later.
    let src = edit(
        THERMOSTAT,
        "    CONTINUE FOR 30",
        "    SEQUENCE\n      CONTINUE FOR 3\n      RESET\n        T.Pump := On ;\n      END\n      CONTINUE FOR 10\n    END",
    );
    let o = simulate(&src);
    assert!(o.error.is_none(), "{:?}", o.error);
    let mut segs = vec![Segment {
        t0: 0.0,
        h0: 0.5,
        on: false,
    }];
    let reset = Segment {
        t0: 3.0,
        h0: 0.5 + F / A * 3.0,
        on: true,
    };
    segs.extend(segments(reset.t0, reset.h0, true, 13.0));
    assert!((segs[2].t0 - (3.0 + 2.5 * 1.2f64.ln())).abs() < 1e-12);
    assert_follows(&o, &segs, 1e-8);
}

#[test]
fn a_band_of_zero_width_chatters_and_the_error_names_the_transitions() {
    let src = edit(
        THERMOSTAT,
        "SWITCH TO Off IF h < hLow",
        "SWITCH TO Off IF h < hHigh",
    );
    let o = simulate(&src);
    match &o.error {
        Some(RunError::Chattering {
            condition, time, ..
        }) => {
            assert!(condition.contains("SWITCH TO"), "{condition}");
            assert!((time - 7.5).abs() < 1e-6, "chattering at {time}");
        }
        other => panic!("expected chattering, got {other:?}"),
    }
    // Both conditions true at one instant: a cycle of states, refused at the start.
    let src = edit(
        THERMOSTAT,
        "SWITCH TO On IF h > hHigh",
        "SWITCH TO On IF h > 0",
    );
    let src = edit(&src, "SWITCH TO Off IF h < hLow", "SWITCH TO Off IF h < 3");
    let o = simulate(&src);
    match &o.error {
        Some(RunError::Chattering { time, .. }) => assert_eq!(*time, 0.0),
        other => panic!("expected chattering at t = 0, got {other:?}"),
    }
}
