//! A first-order tank with input steps, against the analytic solution: the schedule's RESET
//! and the MPC loop's sample-by-sample input changes (stop exactly, change, re-initialise the
//! algebraic variables, continue).
mod common;

use common::Tank;
use gmpc_runtime::{InitSpec, Method, SimError, SimulationOptions, Simulator};

const AREA: f64 = 2.0;
const K: f64 = 0.5;

/// Level after time `dt` from `h0` with constant inflow `q`.
fn level(h0: f64, q: f64, dt: f64) -> f64 {
    let hss = q / K;
    hss + (h0 - hss) * (-K * dt / AREA).exp()
}

fn tank() -> Tank {
    Tank {
        area: AREA,
        k: K,
        h_min: 0.0,
    }
}

#[test]
fn step_at_a_known_time_matches_the_analytic_solution() {
    for method in [Method::Bdf, Method::TrBdf2, Method::Esdirk34] {
        let model = tank();
        let options = SimulationOptions {
            method,
            rtol: 1e-9,
            atol: 1e-11,
            reporting_interval: Some(0.5),
            ..Default::default()
        };
        // STEADY_STATE from poor guesses: h = 2, q_out = 1, net = 0.
        let mut sim = Simulator::new(
            &model,
            0.0,
            &[0.3, 0.0, 5.0],
            &[1.0],
            &InitSpec::steady_state(1),
            None,
            options,
        )
        .unwrap();
        let y = sim.state();
        assert!((y[0] - 2.0).abs() < 1e-10 && (y[1] - 1.0).abs() < 1e-10 && y[2].abs() < 1e-10);
        sim.advance_to(5.0).unwrap();
        sim.set_inputs(&[2.0]).unwrap();
        sim.advance_to(20.0).unwrap();
        let traj = sim.trajectory();
        // Grid 0, 0.5, …, 20 plus the second row at the step time.
        assert_eq!(traj.len(), 42, "{method:?}: {:?}", traj.times());
        let h = traj.column("tank.h").unwrap();
        let q_out = traj.column("tank.q_out").unwrap();
        let net = traj.column("tank.net").unwrap();
        let q_in = traj.column("tank.q_in").unwrap();
        let mut after_step = false;
        for (k, &t) in traj.times().iter().enumerate() {
            if t == 5.0 && k > 0 && traj.times()[k - 1] == 5.0 {
                after_step = true;
            }
            let (expect_h, expect_q) = if t < 5.0 || (t == 5.0 && !after_step) {
                (2.0, 1.0)
            } else {
                (level(2.0, 2.0, t - 5.0), 2.0)
            };
            if k > 0 && traj.times()[k - 1] != 5.0 && t > 5.0 {
                assert!(after_step);
            }
            assert!(
                (h[k] - expect_h).abs() < 1e-6,
                "{method:?} t = {t}: h {} vs {expect_h}",
                h[k]
            );
            assert!(
                (q_out[k] - K * h[k]).abs() < 1e-9,
                "valve consistent at t = {t}"
            );
            assert!(
                (net[k] - (expect_q - K * h[k])).abs() < 1e-6,
                "t = {t}: net {}",
                net[k]
            );
            assert_eq!(q_in[k], expect_q);
            let t_grid = 0.5 * (t / 0.5).round();
            assert!((t - t_grid).abs() < 1e-12, "reporting grid: {t}");
        }
        // Differential state continuous across the step, the algebraic net flow jumps 0 → 1.
        let k5 = traj.times().iter().position(|&t| t == 5.0).unwrap();
        assert_eq!(h[k5], h[k5 + 1]);
        assert!(net[k5].abs() < 1e-6 && (net[k5 + 1] - 1.0).abs() < 1e-6);
        assert_eq!(sim.statistics().restarts, 1);
    }
}

#[test]
fn mpc_pattern_many_input_changes() {
    // (method, pinned step budget for 200 samples; measured 9091 for BDF, 911 for ESDIRK34)
    for (method, budget) in [(Method::Bdf, 10_000), (Method::Esdirk34, 1_100)] {
        mpc_pattern(method, budget);
    }
}

fn mpc_pattern(method: Method, budget: usize) {
    let model = tank();
    let dt = 0.1;
    let mut sim = Simulator::new(
        &model,
        0.0,
        &[2.0, 0.0, 0.0],
        &[1.0],
        &InitSpec::fixed(1),
        None,
        SimulationOptions {
            method,
            rtol: 1e-8,
            atol: 1e-10,
            ..Default::default()
        },
    )
    .unwrap();
    let mut h_exact = 2.0;
    let mut q = 1.0;
    for j in 1..=200 {
        let t = j as f64 * dt;
        sim.advance_to(t).unwrap();
        assert_eq!(sim.time(), t);
        h_exact = level(h_exact, q, dt);
        let y = sim.state();
        assert!(
            (y[0] - h_exact).abs() < 1e-6 * h_exact,
            "sample {j}: {} vs {h_exact}",
            y[0]
        );
        q = 1.0 + 0.5 * (j as f64 * 0.3).sin();
        sim.set_inputs(&[q]).unwrap();
        let y = sim.state();
        assert!(
            (y[2] - (q - K * y[0])).abs() < 1e-9,
            "algebraics re-initialised"
        );
    }
    let s = sim.statistics();
    assert_eq!(s.restarts, 200);
    // A BDF restart begins again at order 1 with a small step; pinned so a regression shows.
    eprintln!("{method:?}: {s:?}");
    assert!(s.steps < budget, "{method:?}: {s:?}");
}

#[test]
fn leaving_a_bound_is_an_error_with_time_and_variable_and_keeps_results() {
    let model = Tank {
        area: AREA,
        k: K,
        h_min: 1.5,
    };
    let mut sim = Simulator::new(
        &model,
        0.0,
        &[2.0, 1.0, 0.0],
        &[0.5],
        &InitSpec::fixed(1),
        None,
        SimulationOptions {
            reporting_interval: Some(0.25),
            ..Default::default()
        },
    )
    .unwrap();
    // h falls from 2 towards 1 and crosses 1.5 at t = (A/k) ln 2.
    let t_cross = AREA / K * 2f64.ln();
    let err = sim.advance_to(10.0).unwrap_err();
    match &err {
        SimError::BoundsViolated {
            time,
            variable,
            value,
            lower,
            ..
        } => {
            assert_eq!(variable, "tank.h");
            assert!(
                *time > t_cross && *time < t_cross + 0.5,
                "{time} vs {t_cross}"
            );
            assert!(value < lower);
        }
        other => panic!("unexpected {other}"),
    }
    let text = err.to_string();
    assert!(text.contains("tank.h") && text.contains("Hint"), "{text}");
    let traj = sim.trajectory();
    assert!(traj.len() >= 11, "partial results kept: {}", traj.len());
    assert!(*traj.times().last().unwrap() > t_cross);
    // The simulator refuses to continue after a failure.
    assert!(sim.advance_to(11.0).is_err());
}

#[test]
fn bad_arguments_are_errors_not_panics() {
    let model = tank();
    let new = |y: &[f64], u: &[f64], o: SimulationOptions| {
        Simulator::new(&model, 0.0, y, u, &InitSpec::fixed(1), None, o).err()
    };
    assert!(matches!(
        new(&[1.0], &[1.0], Default::default()),
        Some(SimError::InvalidArgument { .. })
    ));
    assert!(matches!(
        new(&[1.0, 0.0, 0.0], &[], Default::default()),
        Some(SimError::InvalidArgument { .. })
    ));
    assert!(matches!(
        new(&[1.0, 0.0, 0.0], &[f64::NAN], Default::default()),
        Some(SimError::InvalidArgument { .. })
    ));
    let bad_rtol = SimulationOptions {
        rtol: -1.0,
        ..Default::default()
    };
    assert!(matches!(
        new(&[1.0, 0.0, 0.0], &[1.0], bad_rtol),
        Some(SimError::InvalidArgument { .. })
    ));
    let mut sim = Simulator::new(
        &model,
        0.0,
        &[1.0, 0.0, 0.0],
        &[1.0],
        &InitSpec::fixed(1),
        None,
        Default::default(),
    )
    .unwrap();
    sim.advance_to(1.0).unwrap();
    assert!(matches!(
        sim.advance_to(0.5),
        Err(SimError::InvalidArgument { .. })
    ));
    assert!(matches!(
        sim.set_inputs(&[1.0, 2.0]),
        Err(SimError::InvalidArgument { .. })
    ));
    // Advancing to the current time is a no-op.
    sim.advance_to(1.0).unwrap();
}

#[test]
fn max_step_is_respected() {
    let model = tank();
    let mut sim = Simulator::new(
        &model,
        0.0,
        &[2.0, 0.0, 0.0],
        &[2.0],
        &InitSpec::fixed(1),
        None,
        SimulationOptions {
            max_step: Some(0.05),
            ..Default::default()
        },
    )
    .unwrap();
    sim.advance_to(10.0).unwrap();
    // At least 10 / 0.05 steps; without the limit this smooth problem takes far fewer.
    assert!(sim.statistics().steps >= 200, "{:?}", sim.statistics());
    assert!((sim.state()[0] - level(2.0, 2.0, 10.0)).abs() < 1e-4);
}
