//! The integrator of runs with controllers (ESDIRK3(4), `RunSettings::from_procedure`) against
//! a tight reference on the flash flowsheet: 50 samples of 0.02 s, each with a move of both
//! valve stems (the restart an MPC sample causes), at the default tolerances; the reference
//! integrates the same moves with ESDIRK3(4) at RelTol 1e-9, AbsTol 1e-11 and MaxStep 0.001
//! (20 steps per sample instead of one), and BDF at half that step checks the reference.
//! TR-BDF2's error on the same moves is printed (BENCHMARKS.md, "Integrator for runs with
//! controllers", has the 300 s comparisons that decided the default).
//!
//! The error is measured in units of the run's tolerance, `|y - y_ref| / (atol + rtol |y_ref|)`
//! over every variable in the error test, at every sample before its move.

use gmpc_runtime::{
    CompiledDae, InitSpec, Method, RunSettings, SemiExplicitDae, SimulationOptions, Simulator,
};

mod flash_common;
use flash_common::{flash, steady};

const SAMPLE: f64 = 0.02;
const SAMPLES: usize = 50;

/// The move of sample `k`: a deterministic, irregular sequence of stem changes of up to 0.01
/// around the operating point (both directions, both valves, different phases).
fn stem_offset(k: usize, valve: usize) -> f64 {
    let phase = (0.7 * k as f64 + 1.9 * valve as f64).sin();
    0.01 * phase * (0.37 * k as f64).cos()
}

/// The state at every sample end (before its move) of `options` on the sampled moves.
fn run(model: &CompiledDae<'_>, options: SimulationOptions) -> Vec<Vec<f64>> {
    let (y0, u0) = steady(model);
    let nx = model.n_differential();
    let stems: Vec<usize> = (0..model.n_inputs())
        .filter(|&i| model.input_name(i).ends_with(".stem"))
        .collect();
    assert_eq!(stems.len(), 2, "the two valve stems");
    let mut sim = Simulator::new(model, 0.0, &y0, &u0, &InitSpec::fixed(nx), None, options)
        .expect("initialises");
    // As the schedule runner does it.
    sim.set_partial_reinitialisation(true);
    let mut u = u0.clone();
    let mut states = Vec::with_capacity(SAMPLES);
    for k in 0..SAMPLES {
        sim.advance_to(SAMPLE * (k + 1) as f64).expect("advances");
        states.push(sim.state());
        for (valve, &i) in stems.iter().enumerate() {
            u[i] = u0[i] + stem_offset(k, valve);
        }
        sim.set_inputs(&u).expect("moves");
    }
    states
}

/// Largest error in units of the tolerance `(rtol, atol)` over every sample and every variable
/// in the integrator's error test (the derivative copies `$x` are not: their errors are not
/// controlled and the results files do not show them).
fn weighted_error(
    model: &CompiledDae<'_>,
    a: &[Vec<f64>],
    reference: &[Vec<f64>],
    (rtol, atol): (f64, f64),
) -> f64 {
    a.iter()
        .zip(reference)
        .flat_map(|(y, r)| y.iter().zip(r).enumerate())
        .filter(|&(i, _)| model.in_error_test(i))
        .map(|(_, (y, r))| (y - r).abs() / (atol + rtol * r.abs()))
        .fold(0.0, f64::max)
}

#[test]
fn default_controller_integrator_against_a_tight_reference() {
    let p = flash();
    let model = CompiledDae::new(&p.dae).unwrap();
    let settings = RunSettings::from_procedure(&p.procedure).unwrap();
    let default = settings.simulation.clone();
    assert_eq!(
        default.method,
        Method::Esdirk34,
        "the default with controllers"
    );
    let tol = (default.rtol, default.atol);
    let tight = |method, max_step| SimulationOptions {
        method,
        rtol: 1e-9,
        atol: 1e-11,
        max_step: Some(max_step),
        ..default.clone()
    };
    let reference = run(&model, tight(Method::Esdirk34, 0.001));
    // The reference is converged: BDF at half its step agrees to a few hundredths of the
    // default tolerance (measured 0.027).
    let check = weighted_error(
        &model,
        &run(&model, tight(Method::Bdf, 0.0005)),
        &reference,
        tol,
    );
    assert!(check < 0.1, "the references differ by {check} tolerances");
    let esdirk = weighted_error(&model, &run(&model, default.clone()), &reference, tol);
    let trbdf2 = weighted_error(
        &model,
        &run(
            &model,
            SimulationOptions {
                method: Method::TrBdf2,
                ..default
            },
        ),
        &reference,
        tol,
    );
    eprintln!(
        "flash, {SAMPLES} moved samples: largest error in units of the tolerance: ESDIRK3(4) {esdirk:.3}, TR-BDF2 {trbdf2:.3}, BDF reference {check:.3}"
    );
    // Measured 11.2 for ESDIRK3(4) (14.3 for TR-BDF2): the global error of one step per sample
    // over 50 restarts, largest on the valves' pressure drops (1e-5 relative), against a local
    // error test at 1e-6.
    assert!(esdirk < 20.0, "ESDIRK3(4) error {esdirk} tolerances");
}
