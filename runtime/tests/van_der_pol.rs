//! Van der Pol with μ = 1000 (stiff relaxation oscillation) against the IVP test set.
//!
//! The test set's VDPOL problem (Mazzia & Magherini) is `ε y1'' = (1 - y1²) y1' - y1` with
//! ε = 1e-6, y(0) = (2, 0), on τ ∈ [0, 2], reference y(2) = (1.706167732170483,
//! -0.8928097010247975). With τ = t/μ and ε = 1/μ² that is exactly our μ = 1000 equation on
//! t ∈ [0, 2000]: x(2000) = y1(2), x'(2000) = y2(2)/μ. The published value is therefore an
//! independent reference for the unscaled problem.
#![allow(clippy::excessive_precision)] // reference values are quoted digit for digit

mod common;

use common::VanDerPol;
use gmpc_runtime::{InitSpec, Method, SimulationOptions, Simulator, Statistics};

const X_REF: f64 = 1.706167732170483;
const V_REF: f64 = -0.8928097010247975e-3;

fn run(options: SimulationOptions) -> ([f64; 2], Statistics) {
    let model = VanDerPol { mu: 1000.0 };
    let mut sim = Simulator::new(
        &model,
        0.0,
        &[2.0, 0.0],
        &[],
        &InitSpec::fixed(2),
        None,
        options,
    )
    .unwrap();
    sim.advance_to(2000.0).unwrap();
    let y = sim.state();
    ([y[0], y[1]], sim.statistics())
}

#[test]
fn bdf_matches_the_published_value_at_t_2000() {
    let (y, stats) = run(SimulationOptions {
        rtol: 1e-10,
        atol: 1e-12,
        ..Default::default()
    });
    let ex = (y[0] - X_REF).abs() / X_REF;
    let ev = (y[1] - V_REF).abs() / V_REF.abs();
    assert!(
        ex < 1e-6 && ev < 1e-5,
        "x {} ({ex:e}), v {} ({ev:e}); {stats:?}",
        y[0],
        y[1]
    );
    // Measured: 4904 steps, 99 Jacobians.
    assert!((4300..5600).contains(&stats.steps), "{stats:?}");
    assert!(stats.jacobian_evaluations < 120, "{stats:?}");
}

#[test]
fn bdf_standard_tolerance_and_statistics() {
    let (y, stats) = run(SimulationOptions {
        rtol: 1e-6,
        atol: 1e-8,
        ..Default::default()
    });
    let ex = (y[0] - X_REF).abs() / X_REF;
    assert!(ex < 1e-3, "x {} ({ex:e}); {stats:?}", y[0]);
    // Measured: 1156 steps, 26 Jacobians.
    assert!((1000..1350).contains(&stats.steps), "{stats:?}");
    assert!(stats.jacobian_evaluations < 32, "{stats:?}");
    assert!(stats.lu_factorisations < 800, "{stats:?}");
}

#[test]
fn esdirk34_agrees() {
    let (y, stats) = run(SimulationOptions {
        method: Method::Esdirk34,
        rtol: 1e-8,
        atol: 1e-10,
        ..Default::default()
    });
    let ex = (y[0] - X_REF).abs() / X_REF;
    assert!(ex < 1e-4, "x {} ({ex:e}); {stats:?}", y[0]);
}
