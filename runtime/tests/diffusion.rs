//! Method-of-lines heat equation against its exact solutions: the eigen solution of the
//! semi-discrete system (exact up to the integrator's error) and the continuous Fourier series
//! (exact up to the O(dx²) spatial error).
mod common;

use std::f64::consts::PI;

use common::Diffusion;
use gmpc_runtime::{InitSpec, LinearSolverKind, SimulationOptions, Simulator};

const N: usize = 60;
const D: f64 = 1.0;

/// `u(x, 0) = sin(πx) + 0.5 sin(3πx)` with zero boundary values.
fn modes() -> [(f64, f64); 2] {
    [(1.0, 1.0), (3.0, 0.5)]
}

fn discrete_solution(model: &Diffusion, i: usize, t: f64) -> f64 {
    let dx = model.dx();
    let x = (i as f64 + 1.0) * dx;
    modes()
        .iter()
        .map(|&(k, a)| {
            let lambda = 4.0 * D / (dx * dx) * (k * PI * dx / 2.0).sin().powi(2);
            a * (k * PI * x).sin() * (-lambda * t).exp()
        })
        .sum()
}

fn continuous_solution(x: f64, t: f64) -> f64 {
    modes()
        .iter()
        .map(|&(k, a)| a * (k * PI * x).sin() * (-(k * PI).powi(2) * D * t).exp())
        .sum()
}

fn simulate(kind: LinearSolverKind) -> (Diffusion, Vec<(f64, Vec<f64>)>, gmpc_runtime::Statistics) {
    let model = Diffusion { n: N, d: D };
    let mut y0: Vec<f64> = (0..N).map(|i| discrete_solution(&model, i, 0.0)).collect();
    // Inconsistent guesses for the algebraic variables (boundaries, heat content).
    y0.extend([0.7, -0.2, 0.0]);
    let options = SimulationOptions {
        rtol: 1e-9,
        atol: 1e-12,
        linear_solver: kind,
        ..Default::default()
    };
    let mut sim = Simulator::new(
        &model,
        0.0,
        &y0,
        &[0.0, 0.0],
        &InitSpec::fixed(N),
        None,
        options,
    )
    .unwrap();
    let y = sim.state();
    assert_eq!(y[N], 0.0);
    assert_eq!(y[N + 1], 0.0);
    let heat: f64 = model.dx() * y[..N].iter().sum::<f64>();
    assert!(
        (y[N + 2] - heat).abs() < 1e-14,
        "heat content made consistent"
    );
    let mut out = Vec::new();
    for t in [0.005, 0.02, 0.05, 0.1] {
        sim.advance_to(t).unwrap();
        out.push((t, sim.state()));
    }
    let stats = sim.statistics();
    drop(sim);
    (model, out, stats)
}

#[test]
fn matches_the_semi_discrete_eigen_solution() {
    for kind in [LinearSolverKind::Sparse, LinearSolverKind::Dense] {
        let (model, out, stats) = simulate(kind);
        for (t, y) in &out {
            let mut err: f64 = 0.0;
            for (i, yi) in y.iter().take(N).enumerate() {
                err = err.max((yi - discrete_solution(&model, i, *t)).abs());
            }
            assert!(err < 2e-8, "{kind:?} t = {t}: max error {err:e}");
            // Heat content: the algebraic variable follows the states.
            let heat: f64 = (0..N)
                .map(|i| discrete_solution(&model, i, *t))
                .sum::<f64>()
                * model.dx();
            assert!(
                (y[N + 2] - heat).abs() < 2e-8,
                "{kind:?} t = {t}: heat {}",
                y[N + 2]
            );
        }
        assert!((100..600).contains(&stats.steps), "{kind:?}: {stats:?}");
        assert!(stats.lu_factorisations < 120, "{kind:?}: {stats:?}");
    }
}

#[test]
fn matches_the_continuous_solution_to_discretisation_accuracy() {
    let (model, out, _) = simulate(LinearSolverKind::Auto);
    for (t, y) in &out {
        let scale = continuous_solution(0.5, *t).abs();
        for (i, yi) in y.iter().take(N).enumerate() {
            let x = (i as f64 + 1.0) * model.dx();
            let e = (yi - continuous_solution(x, *t)).abs();
            // Second-order central differences: the mode-3 term dominates, ≈ (3π dx)²/12 · t-decay.
            assert!(e < 3e-3 * scale.max(1e-3), "t = {t}, x = {x}: error {e:e}");
        }
    }
}

/// Fisher–KPP on 400 cells (the benchmark problem, tridiagonal): the banded LU path of the
/// sparse solver must agree with the dense LU path.
#[test]
fn banded_sparse_path_agrees_with_dense() {
    use common::DiffReac;
    let model = DiffReac { n: 400 };
    let y0 = model.initial();
    let run = |kind| {
        let options = SimulationOptions {
            rtol: 1e-8,
            atol: 1e-10,
            linear_solver: kind,
            ..Default::default()
        };
        let mut sim =
            Simulator::new(&model, 0.0, &y0, &[], &InitSpec::fixed(400), None, options).unwrap();
        sim.advance_to(0.5).unwrap();
        (sim.state(), sim.statistics())
    };
    let (banded, s1) = run(LinearSolverKind::Sparse);
    let (dense, s2) = run(LinearSolverKind::Dense);
    for (a, b) in banded.iter().zip(&dense) {
        assert!((a - b).abs() < 1e-9, "{a} vs {b}");
    }
    assert_eq!(
        s1.steps, s2.steps,
        "same linear algebra up to rounding: {s1:?} {s2:?}"
    );
}
