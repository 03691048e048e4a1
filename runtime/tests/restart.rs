//! The MPC restart path on the flash flowsheet (12 states, 290 unknowns, general sparse Newton
//! matrix): an input change re-solves the algebraic variables by a chord iteration on the
//! integrator's carried Jacobian (bounded Newton as fallback), and the integration continues
//! over carried Jacobian and LU. References: the full bounded Newton of `initialise` at the
//! same differential state, and the same samples integrated with the dense LU.

use gmpc_compiler::{Library, compile};
use gmpc_runtime::{
    CompiledDae, InitOptions, InitSpec, LinearSolverKind, Method, RunSettings, SemiExplicitDae,
    SimulationOptions, Simulator, initialise,
};

mod flash_common;
use flash_common::{flash, steady};

fn stems(model: &CompiledDae<'_>) -> Vec<usize> {
    (0..model.n_inputs())
        .filter(|&i| model.input_name(i).ends_with(".stem"))
        .collect()
}

/// Largest relative difference of the algebraic variables (`w` and `z`).
fn algebraic_difference(a: &[f64], b: &[f64], nx: usize) -> f64 {
    a[nx..]
        .iter()
        .zip(&b[nx..])
        .map(|(x, y)| (x - y).abs() / y.abs().max(1e-3))
        .fold(0.0, f64::max)
}

/// After a small and a large valve move, the re-initialised point (the unknowns downstream of
/// the stems re-solved, the others kept) is as consistent as the integrator left it and within
/// its tolerance of the bounded Newton's solution at the same states, and the states did not
/// move.
#[test]
fn reinitialisation_after_input_changes_matches_the_bounded_newton() {
    let p = flash();
    let model = CompiledDae::new(&p.dae).unwrap();
    let (y0, u0) = steady(&model);
    let nx = model.n_differential();
    let options = SimulationOptions {
        method: Method::Esdirk34,
        ..Default::default()
    };
    let mut sim =
        Simulator::new(&model, 0.0, &y0, &u0, &InitSpec::fixed(nx), None, options).unwrap();
    sim.set_partial_reinitialisation(true);
    let mut u = u0.clone();
    let mut previous = u0.clone();
    for (k, step) in [0.01, 0.2].into_iter().enumerate() {
        sim.advance_to(0.02 * (k + 1) as f64).unwrap();
        let before = sim.state();
        for &i in &stems(&model) {
            u[i] = u0[i] + step;
        }
        sim.set_inputs(&u).unwrap();
        let after = sim.state();
        assert_eq!(&after[..nx], &before[..nx], "the states are held");
        let mut reference = before.clone();
        initialise(
            &model,
            sim.time(),
            &mut reference,
            &u,
            &InitSpec::fixed(nx),
            None,
            &InitOptions::default(),
        )
        .unwrap();
        // The unknowns the move reaches are re-solved (to 10⁻³ of the integrator's tolerance),
        // the others keep the integrator's values bit for bit: the point is as consistent as
        // the integrator left it (its Newton iterations stop at 0.2 of rtol = 1e-6 in its
        // weighted norm), which is also how far it is from the bounded Newton's solution.
        assert!(
            (nx..after.len()).any(|i| after[i] != before[i]),
            "move {step}: something re-solved"
        );
        let d = algebraic_difference(&after, &reference, nx);
        assert!(d < 1e-6, "move {step}: relative difference {d:e}");
        let worst_row = |y: &[f64], u: &[f64]| {
            let mut r = vec![0.0; y.len()];
            model.residual(sim.time(), y, u, &mut r);
            r[nx..].iter().fold(0.0f64, |m, v| m.max(v.abs()))
        };
        let (now, left) = (worst_row(&after, &u), worst_row(&before, &previous));
        assert!(
            now <= 10.0 * left + 1e-12,
            "move {step}: residual {now:e} against {left:e} left by the integrator"
        );
        previous.copy_from_slice(&u);
    }
}

/// Twenty samples of alternating moves with the sparse path (carried Jacobian and LU, chord
/// re-initialisation, static-pivot refactorisation) against the dense LU: same trajectory
/// within the integration tolerance, and the carried Jacobian means far fewer evaluations than
/// samples (one per sample before).
#[test]
fn sparse_restart_path_matches_the_dense_lu() {
    let p = flash();
    let model = CompiledDae::new(&p.dae).unwrap();
    let (y0, u0) = steady(&model);
    let nx = model.n_differential();
    let run = |linear_solver| {
        let options = SimulationOptions {
            method: Method::Esdirk34,
            linear_solver,
            ..Default::default()
        };
        let mut sim =
            Simulator::new(&model, 0.0, &y0, &u0, &InitSpec::fixed(nx), None, options).unwrap();
        // diffsol's consistent initialisation in `Simulator::new` evaluates its own Jacobians.
        let at_start = sim.statistics().jacobian_evaluations;
        let mut u = u0.clone();
        for k in 0..20 {
            let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
            for &i in &stems(&model) {
                u[i] = u0[i] + 0.01 * sign;
            }
            sim.set_inputs(&u).unwrap();
            sim.advance_to(0.02 * (k + 1) as f64).unwrap();
        }
        let stats = sim.statistics();
        (sim.state(), stats, stats.jacobian_evaluations - at_start)
    };
    let (sparse, stats, sampled) = run(LinearSolverKind::Sparse);
    let (dense, _, _) = run(LinearSolverKind::Dense);
    let worst = sparse[..nx]
        .iter()
        .zip(&dense[..nx])
        .map(|(a, b)| (a - b).abs() / b.abs().max(1.0))
        .fold(0.0, f64::max);
    assert!(worst < 1e-5, "states differ by {worst:e}");
    assert!(sampled <= 3, "{sampled} Jacobians in 20 samples: {stats:?}");
    assert_eq!(stats.restarts, 20, "{stats:?}");
}

/// Runs with a CONTROLLER integrate with ESDIRK34 unless `Solver` says otherwise.
#[test]
fn controlled_runs_default_to_esdirk34() {
    let p = flash();
    let s = RunSettings::from_procedure(&p.procedure).unwrap();
    assert_eq!(s.simulation.method, Method::Esdirk34);
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/flash.gpm");
    let text = std::fs::read_to_string(path).unwrap().replace(
        "ReportingInterval := 0.1 ;",
        "ReportingInterval := 0.1 ; Solver := \"bdf\" ;",
    );
    let mut lib = Library::new();
    lib.add("flash_bdf.gpm".to_string(), text);
    let bdf = compile(&lib, Some("FlashSLMPC")).unwrap();
    let s = RunSettings::from_procedure(&bdf.procedure).unwrap();
    assert_eq!(s.simulation.method, Method::Bdf);
    // Without controllers BDF stays the default.
    let mut lib = Library::new();
    lib.add(path.to_string(), std::fs::read_to_string(path).unwrap());
    let pi = compile(&lib, Some("FlashPIScenario")).unwrap();
    assert!(pi.procedure.controllers.is_empty());
    let s = RunSettings::from_procedure(&pi.procedure).unwrap();
    assert_eq!(s.simulation.method, Method::Bdf);
}
