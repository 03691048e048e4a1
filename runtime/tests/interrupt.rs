//! [`SimulationOptions::interrupt`]: a requested stop ends the advance at the end of the next
//! accepted step, with that step's point recorded (on the tank's analytic solution) and
//! [`SimError::Interrupted`] at its time; the simulator then refuses to continue.
mod common;

use common::Tank;
use gmpc_runtime::{InitSpec, Interrupt, SimError, SimulationOptions, Simulator};

const AREA: f64 = 2.0;
const K: f64 = 0.5;

/// Level after time `t` from h = 1 with inflow 1 (steady level 2).
fn level(t: f64) -> f64 {
    2.0 - (-K * t / AREA).exp()
}

fn simulator<'t>(tank: &'t Tank, interrupt: &Interrupt) -> Simulator<'t> {
    let options = SimulationOptions {
        rtol: 1e-9,
        atol: 1e-11,
        reporting_interval: Some(0.5),
        interrupt: Some(interrupt.clone()),
        ..Default::default()
    };
    Simulator::new(
        tank,
        0.0,
        &[1.0, 0.5, 0.5],
        &[1.0],
        &InitSpec::fixed(1),
        None,
        options,
    )
    .unwrap()
}

fn tank() -> Tank {
    Tank {
        area: AREA,
        k: K,
        h_min: 0.0,
    }
}

fn interrupted_at(r: Result<(), SimError>) -> f64 {
    match r {
        Err(SimError::Interrupted { time }) => time,
        other => panic!("not interrupted: {other:?}"),
    }
}

#[test]
fn a_stop_requested_before_the_advance_ends_it_after_one_step() {
    let tank = tank();
    let interrupt = Interrupt::new();
    let mut sim = simulator(&tank, &interrupt);
    interrupt.request();
    let t = interrupted_at(sim.advance_to(100.0));
    assert!(t > 0.0 && t < 100.0, "{t}");
    assert_eq!(sim.time(), t);
    let tr = sim.trajectory();
    assert_eq!(*tr.times().last().unwrap(), t);
    // Grid rows passed by the one step come before it, in order.
    assert!(tr.times().windows(2).all(|w| w[0] < w[1]));
    let h = tr.row(tr.len() - 1)[0];
    assert!(
        (h - level(t)).abs() < 1e-7,
        "h({t}) = {h}, analytic {}",
        level(t)
    );
    assert_eq!(sim.statistics().steps, 1);
    // A failed simulator refuses to continue, with the same error.
    assert_eq!(interrupted_at(sim.advance_to(100.0)), t);
}

#[test]
fn a_stop_requested_during_the_advance_ends_it_at_the_next_step() {
    let tank = tank();
    let interrupt = Interrupt::new();
    let mut sim = simulator(&tank, &interrupt);
    // The watch runs after the step's stop check: raised at the 5th step, seen at the 6th.
    let mut ends = Vec::new();
    let r = sim.advance_watched(100.0, &mut |step| {
        ends.push(step.t1);
        if ends.len() == 5 {
            interrupt.request();
        }
        false
    });
    let t = interrupted_at(r);
    assert_eq!(ends.len(), 5);
    assert_eq!(sim.statistics().steps, 6);
    assert!(t > ends[4], "{t} after {}", ends[4]);
    let tr = sim.trajectory();
    assert_eq!(*tr.times().last().unwrap(), t);
    for k in 0..tr.len() {
        let (time, h) = (tr.times()[k], tr.row(k)[0]);
        assert!((h - level(time)).abs() < 1e-7, "h({time}) = {h}");
        // Every row but the last is the start or a point of the 0.5 grid.
        if k + 1 < tr.len() {
            assert!((time / 0.5 - (time / 0.5).round()).abs() < 1e-9, "{time}");
        }
    }
}
