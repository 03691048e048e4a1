//! Robertson's problem as an index-1 DAE (y3 algebraic) against reference values.
//!
//! References: t = 1e11 is the published value of the IVP test set (Mazzia & Magherini,
//! problem ROBER: y1 = 0.2083340149701255e-7, y2 = 0.8333360770334713e-13,
//! y3 = 0.9999999791665050). The intermediate times were computed independently for this test
//! with two other codes on the ODE form, scipy 1.17.1 Radau IIA (rtol 1e-13, atol 1e-22) and
//! SUNDIALS CVODES via CasADi 3.8.2 (rtol 1e-13, atol 1e-20), which agree with each other to
//! about 1e-11 relative and reproduce the published t = 1e11 value to 3e-11; the Radau values
//! are listed. (At t = 0.4 they are the textbook 0.9851721, 3.386395e-5, 0.01479402.)
#![allow(clippy::excessive_precision)] // reference values are quoted digit for digit

mod common;

use common::{ROBERTSON_REFERENCE as REFERENCE, Robertson};
use gmpc_runtime::{InitSpec, LinearSolverKind, Method, SimulationOptions, Simulator, Statistics};

fn run(options: SimulationOptions) -> (Vec<[f64; 3]>, Statistics) {
    let model = Robertson;
    // y3 deliberately inconsistent: the initialisation must correct it to 0.
    let mut sim = Simulator::new(
        &model,
        0.0,
        &[1.0, 0.0, 0.3],
        &[],
        &InitSpec::fixed(2),
        None,
        options,
    )
    .expect("initialisation");
    assert!(
        sim.state()[2].abs() < 1e-14,
        "y3 made consistent: {:?}",
        sim.state()
    );
    let mut out = Vec::new();
    for &(t, _) in &REFERENCE {
        sim.advance_to(t).expect("integration");
        assert_eq!(sim.time(), t, "stops exactly at the requested time");
        let y = sim.state();
        out.push([y[0], y[1], y[2]]);
    }
    (out, sim.statistics())
}

fn max_relative_error(values: &[[f64; 3]]) -> f64 {
    let mut worst: f64 = 0.0;
    for ((t, r), v) in REFERENCE.iter().zip(values) {
        for c in 0..3 {
            let e = (v[c] - r[c]).abs() / r[c].abs();
            assert!(e.is_finite(), "t = {t}: y{} = {}", c + 1, v[c]);
            worst = worst.max(e);
        }
    }
    worst
}

fn tight() -> SimulationOptions {
    SimulationOptions {
        rtol: 1e-10,
        atol: 1e-15,
        ..Default::default()
    }
}

#[test]
fn bdf_tight_tolerance_matches_reference_to_1e_6() {
    let (values, stats) = run(tight());
    let err = max_relative_error(&values);
    assert!(err < 1e-6, "max relative error {err:e}");
    // Work pinned (measured 2026-12-15): a slowdown or a change of behaviour shows up here.
    // 3425 steps, 305 LU, 77 Jacobians, 4250 residuals; atol below 1e-15 makes diffsol's
    // Newton fail in the first step (see BENCHMARKS.md).
    assert!((3000..3900).contains(&stats.steps), "{stats:?}");
    assert!(stats.lu_factorisations < 360, "{stats:?}");
    assert!(stats.jacobian_evaluations < 95, "{stats:?}");
    assert!(stats.residual_evaluations < 5000, "{stats:?}");
}

#[test]
fn bdf_sparse_path_gives_the_same_solution() {
    let (dense, _) = run(tight());
    let (sparse, _) = run(SimulationOptions {
        linear_solver: LinearSolverKind::Sparse,
        ..tight()
    });
    for (d, s) in dense.iter().zip(&sparse) {
        for c in 0..3 {
            assert!((d[c] - s[c]).abs() <= 1e-9 * d[c].abs(), "{d:?} vs {s:?}");
        }
    }
}

#[test]
fn bdf_standard_tolerance_statistics() {
    let (values, stats) = run(SimulationOptions {
        rtol: 1e-6,
        atol: 1e-10,
        ..Default::default()
    });
    let err = max_relative_error(&values);
    assert!(err < 1e-2, "max relative error {err:e}");
    // Measured: 713 steps, 25 Jacobians, ~106 LU factorisations.
    assert!((620..820).contains(&stats.steps), "{stats:?}");
    assert!(stats.lu_factorisations < 130, "{stats:?}");
    assert!(stats.jacobian_evaluations < 30, "{stats:?}");
}

#[test]
fn sdirk_methods_solve_the_dae() {
    for method in [Method::TrBdf2, Method::Esdirk34] {
        let (values, stats) = run(SimulationOptions {
            method,
            rtol: 1e-8,
            atol: 1e-16,
            ..Default::default()
        });
        let err = max_relative_error(&values);
        assert!(
            err < 1e-3,
            "{method:?}: max relative error {err:e}, {stats:?}"
        );
        assert!(stats.steps > 100, "{method:?}: {stats:?}");
    }
}
