//! The integrator kept alive across controller samples: one diffsol solver per run, its state
//! rewritten at every input change (`Simulator::set_inputs`). A wrong reuse — stale inputs in
//! the equations, a state write the solver does not see, a step size or Newton matrix carried
//! across the move wrongly — shows up against the analytic solution of a linear DAE with
//! piecewise-constant inputs, and against one continuous run when the "moves" change nothing.
//!
//! The DAE: `x' = -k x + u`, `0 = z - (2 x + u)`. On a sample `[t_i, t_i + T]` with input
//! `u_i`: `x(t) = u_i/k + (x_i - u_i/k) e^{-k (t - t_i)}`, `z = 2 x + u_i`.

use gmpc_runtime::{
    InitSpec, LinearSolverKind, Method, SemiExplicitDae, SimulationOptions, Simulator,
};

const K: f64 = 3.0;
const SAMPLE: f64 = 0.02;
const SAMPLES: usize = 200;

struct Lag;

impl SemiExplicitDae for Lag {
    fn n_differential(&self) -> usize {
        1
    }
    fn n_algebraic(&self) -> usize {
        1
    }
    fn n_inputs(&self) -> usize {
        1
    }
    fn residual(&self, _t: f64, y: &[f64], u: &[f64], out: &mut [f64]) {
        out[0] = -K * y[0] + u[0];
        out[1] = y[1] - (2.0 * y[0] + u[0]);
    }
    fn jacobian_pattern(&self) -> Vec<(usize, usize)> {
        vec![(0, 0), (1, 0), (1, 1)]
    }
    fn jacobian_values(&self, _t: f64, _y: &[f64], _u: &[f64], values: &mut [f64]) {
        values.copy_from_slice(&[-K, -2.0, 1.0]);
    }
}

/// The input of sample `i`: a move at every sample, of varying size and sign.
fn input(i: usize) -> f64 {
    1.0 + 0.5 * (0.3 * i as f64).sin()
}

fn options(method: Method, linear_solver: LinearSolverKind) -> SimulationOptions {
    SimulationOptions {
        method,
        linear_solver,
        ..SimulationOptions::default()
    }
}

fn simulator(dae: &Lag, x0: f64, u0: f64, o: SimulationOptions) -> Simulator<'_> {
    let y0 = [x0, 2.0 * x0 + u0];
    Simulator::new(dae, 0.0, &y0, &[u0], &InitSpec::fixed(1), None, o).expect("initialises")
}

const CONFIGURATIONS: [(Method, LinearSolverKind); 4] = [
    (Method::Esdirk34, LinearSolverKind::Sparse),
    (Method::Esdirk34, LinearSolverKind::Dense),
    (Method::Bdf, LinearSolverKind::Sparse),
    (Method::TrBdf2, LinearSolverKind::Dense),
];

/// A move at every sample: `x` and `z` follow the analytic solution at every sample instant
/// (to 20·rtol relative: the local errors of 200 restarted intervals add up), and every move
/// counted as a restart.
#[test]
fn a_move_at_every_sample_follows_the_analytic_solution() {
    let dae = Lag;
    for (method, ls) in CONFIGURATIONS {
        let o = options(method, ls);
        let rtol = o.rtol;
        let mut sim = simulator(&dae, 0.2, input(0), o);
        let mut x_exact = 0.2;
        let mut y = [0.0; 2];
        for i in 0..SAMPLES {
            let u = input(i);
            if i > 0 {
                sim.set_inputs(&[u]).expect("restarts");
            }
            let t_end = (i + 1) as f64 * SAMPLE;
            sim.advance_to(t_end).expect("integrates");
            x_exact = u / K + (x_exact - u / K) * (-K * SAMPLE).exp();
            sim.state_into(&mut y);
            let z_exact = 2.0 * x_exact + u;
            let ex = (y[0] - x_exact).abs() / x_exact.abs();
            let ez = (y[1] - z_exact).abs() / z_exact.abs();
            assert!(
                ex < 20.0 * rtol && ez < 20.0 * rtol,
                "{method:?}/{ls:?} sample {i}: x {} vs {x_exact} ({ex:.1e}), z {} vs {z_exact} ({ez:.1e})",
                y[0],
                y[1]
            );
            assert!((sim.time() - t_end).abs() <= 1e-12);
        }
        assert_eq!(sim.statistics().restarts, SAMPLES - 1, "{method:?}/{ls:?}");
    }
}

/// Restarting at every sample with unchanged inputs ends where one continuous run ends, to
/// the integrator's tolerance: the restart writes the solver's own state back, so it must
/// leave the solution alone.
#[test]
fn restarts_without_a_change_match_one_continuous_run() {
    let dae = Lag;
    let u = 1.7;
    for (method, ls) in CONFIGURATIONS {
        let o = options(method, ls);
        let rtol = o.rtol;
        let mut continuous = simulator(&dae, 0.1, u, o.clone());
        let t_end = SAMPLES as f64 * SAMPLE;
        continuous.advance_to(t_end).expect("integrates");
        let mut restarted = simulator(&dae, 0.1, u, o);
        for i in 0..SAMPLES {
            if i > 0 {
                restarted.set_inputs(&[u]).expect("restarts");
            }
            restarted
                .advance_to((i + 1) as f64 * SAMPLE)
                .expect("integrates");
        }
        let (a, b) = (continuous.state(), restarted.state());
        let x_exact = u / K + (0.1 - u / K) * (-K * t_end).exp();
        for (name, v) in [("continuous", a[0]), ("restarted", b[0])] {
            let e = (v - x_exact).abs() / x_exact;
            assert!(
                e < 20.0 * rtol,
                "{method:?}/{ls:?} {name}: {v} vs {x_exact} ({e:.1e})"
            );
        }
        for k in 0..2 {
            let d = (a[k] - b[k]).abs() / a[k].abs();
            assert!(
                d < 20.0 * rtol,
                "{method:?}/{ls:?} y[{k}]: {} vs {} ({d:.1e})",
                a[k],
                b[k]
            );
        }
    }
}
