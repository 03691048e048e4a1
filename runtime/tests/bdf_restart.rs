//! A BDF restart at a RESET starts from a state consistent in every algebraic unknown, not only
//! in those the partial re-initialisation re-solves (`simulate/reinit.rs`, `RestartCheck`).
//!
//! The case: the flash PI scenario of `examples/flash.gpm` (the README's main job, BDF) cut to
//! its first two set-point RESETs, at RelTol 5e-9 / AbsTol 5e-11. The level set point reaches
//! no equation of the pressure loop, so the partial re-solve at t = 100 used to leave
//! `Drum.Fv`, `V1.W` and the valve stem at the integrator's last Newton iterate, tens of
//! tolerances off; the restarted BDF's first step counts that in its error estimate at any
//! step size and the step size collapsed at t = 100 (E401, "step size too small").
//!
//! Asserted: the run reaches its end; the row after the RESET is consistent — a Newton step
//! on the algebraic equations there (dense LU, independent of the runtime's chord
//! factorisation) is below 0.1 of the tolerances in every unknown of the error test (67 before
//! the fix, at the same point of the full scenario at RelTol 1e-8); and the level and pressure
//! at the end agree with ESDIRK3(4) run at the same tolerances (a second solver).

use gmpc_compiler::{CompiledProcess, Library, compile};
use gmpc_runtime::{
    CompiledDae, Method, RunOutcome, RunSettings, SemiExplicitDae, hoist_for_run, run,
};
use nalgebra::{DMatrix, DVector};

const RTOL: f64 = 5e-9;
const ATOL: f64 = 5e-11;

/// FlashPIScenario with the cut schedule and the tight tolerances, its parameter-only
/// equations hoisted as `gmpc simulate` does.
fn scenario() -> CompiledProcess {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/flash.gpm");
    let src = std::fs::read_to_string(path).unwrap();
    let shipped = "  SOLUTIONPARAMETERS
    ReportingInterval := 1.0 ;
  SCHEDULE
    SEQUENCE
      RESET F.LiquidControl.SP := 0.4 ; END
      CONTINUE FOR 100
      RESET F.LiquidControl.SP := 0.5 ; END
      CONTINUE FOR 100
      RESET F.LiquidControl.SP := 0.4 ; END
      CONTINUE FOR 100
    END";
    let cut = format!(
        "  SOLUTIONPARAMETERS
    ReportingInterval := 1.0 ;  RelTol := {RTOL:e} ;  AbsTol := {ATOL:e} ;
  SCHEDULE
    SEQUENCE
      RESET F.LiquidControl.SP := 0.4 ; END
      CONTINUE FOR 100
      RESET F.LiquidControl.SP := 0.5 ; END
      CONTINUE FOR 5
    END"
    );
    assert_eq!(
        src.matches(shipped).count(),
        1,
        "the scenario's schedule changed"
    );
    let mut lib = Library::new();
    lib.add(path.to_string(), src.replace(shipped, &cut));
    let mut process = compile(&lib, Some("FlashPIScenario")).expect("compiles");
    let hoisted = hoist_for_run(&process.dae, &process.structure, &process.procedure);
    process.dae = hoisted.expect("hoists").expect("hoisting is on").0;
    process
}

fn simulate(process: &CompiledProcess, model: &CompiledDae<'_>, method: Method) -> RunOutcome {
    let mut settings = RunSettings::from_procedure(&process.procedure).expect("settings");
    assert_eq!(
        settings.simulation.method,
        Method::Bdf,
        "the scenario's default"
    );
    assert_eq!(
        (settings.simulation.rtol, settings.simulation.atol),
        (RTOL, ATOL)
    );
    settings.simulation.method = method;
    run(model, &process.procedure, &settings, &mut |_| {})
}

/// The largest Newton step on `g(x, z, u) = 0` for `z` at `row` (states held), in units of
/// `RTOL·|z_j| + ATOL`, over the algebraic unknowns in the error test.
fn newton_step(model: &CompiledDae<'_>, row: &[f64]) -> (f64, String) {
    let (nx, n) = (
        model.n_differential(),
        model.n_differential() + model.n_algebraic(),
    );
    let (y, u) = row.split_at(n);
    let mut r = vec![0.0; n];
    model.residual(100.0, y, u, &mut r);
    let pattern = model.jacobian_pattern();
    let mut values = vec![0.0; pattern.len()];
    model.jacobian_values(100.0, y, u, &mut values);
    let nz = n - nx;
    let mut j = DMatrix::<f64>::zeros(nz, nz);
    for (&(i, k), v) in pattern.iter().zip(&values) {
        if i >= nx && k >= nx {
            j[(i - nx, k - nx)] += v;
        }
    }
    let step = j
        .lu()
        .solve(&DVector::from_column_slice(&r[nx..]))
        .expect("the algebraic block is regular");
    (0..nz)
        .filter(|&k| model.in_error_test(nx + k))
        .map(|k| {
            let w = step[k].abs() / (RTOL * y[nx + k].abs() + ATOL);
            (w, model.variable_name(nx + k))
        })
        .fold((0.0, String::new()), |a, b| if b.0 > a.0 { b } else { a })
}

fn last(o: &RunOutcome, name: &str) -> f64 {
    *o.trajectory.column(name).unwrap().last().unwrap()
}

#[test]
fn bdf_restarts_at_a_reset_from_a_consistent_state() {
    let process = scenario();
    let model = CompiledDae::new(&process.dae).expect("adapter");
    let bdf = simulate(&process, &model, Method::Bdf);
    assert!(bdf.error.is_none(), "BDF: {:?}", bdf.error);
    assert_eq!(bdf.time, 105.0);

    // The second of the two rows at t = 100 is the restart point after the RESET.
    let times = bdf.trajectory.times();
    let k = (1..times.len())
        .find(|&k| times[k] == 100.0 && times[k - 1] == 100.0)
        .expect("the RESET's two rows at t = 100");
    let (worst, name) = newton_step(&model, bdf.trajectory.row(k));
    assert!(
        worst <= 0.1,
        "{name} is {worst:.3e} tolerances off at the restart"
    );

    let esdirk = simulate(&process, &model, Method::Esdirk34);
    assert!(esdirk.error.is_none(), "ESDIRK3(4): {:?}", esdirk.error);
    // Measured: level 7.7e-8, pressure 3.3e-11, liquid flow 1.1e-6 relative (5 s after the
    // set-point step, its fastest transient).
    for (name, tol) in [("F.Drum.level", 1e-6), ("F.Drum.P", 1e-9), ("F.V2.W", 1e-5)] {
        let (a, b) = (last(&bdf, name), last(&esdirk, name));
        assert!(
            (a - b).abs() <= tol * b.abs(),
            "{name} at t = 105: BDF {a}, ESDIRK3(4) {b}"
        );
    }
}
