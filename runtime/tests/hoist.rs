//! Parameter-only equations solved once and fixed (`hoist_parameter_blocks`): the values
//! against the analytic solution of a hand-written chain, the flash PI scenario with hoisting
//! on and off (every column equal to 1e-8 at the initial point and to 1e-4 of its scale over the
//! run, see `assert_same_run`; the feed columns constant), the
//! `HoistParameterEquations` switch, and a hoisted solve that cannot succeed (a LOG of a
//! negative parameter combination) reported with its block and variable, not a panic.

use gmpc_compiler::{CompiledProcess, Library, compile};
use gmpc_runtime::{
    CompiledDae, InitOptions, RunError, RunOutcome, RunSettings, SimError, hoist_for_run,
    hoist_parameter_blocks, hoisting_enabled, run,
};

const CHAIN: &str = r#"
TYPE
  Value = 1.0 : -1E6 : 1E6
END
MODEL Chain
  PARAMETER
    a AS REAL DEFAULT 2.0
    b AS REAL DEFAULT 3.0
  VARIABLE
    p1, p2, p3, s, q, h, Fin, Fout, r AS Value
  EQUATION
    p1 = a * b ;
    p2 * p2 = p1 + p3 ;
    p3 = p2 - 1 ;
    IF a > 1 THEN s = p2 ; ELSE s = -p2 ; END
    Fin = q + s ;
    $h = Fin - Fout ;
    Fout = p1 * h ;
    r = p3 * Fin ;
END
PROCESS Tank
  UNIT C AS Chain
  ASSIGN C.q := 1.0 ;
  INITIAL C.h = 1.0 ;
  SOLUTIONPARAMETERS UnitCheck := "off" ; ReportingInterval := 0.5 ; EndTime := 5 ; SWITCH
END
"#;

fn compile_text(text: &str) -> CompiledProcess {
    compile(&Library::single("model.gpm", text.to_string()), None)
        .unwrap_or_else(|d| panic!("{d:#?}"))
}

fn chain(switch: &str) -> CompiledProcess {
    compile_text(&CHAIN.replace("SWITCH", switch))
}

fn run_dae(compiled: &CompiledProcess, dae: &gmpc_compiler::dae::DaeSystem) -> RunOutcome {
    let settings = RunSettings::from_procedure(&compiled.procedure).unwrap();
    let model = CompiledDae::new(dae).unwrap();
    let outcome = run(&model, &compiled.procedure, &settings, &mut |_| {});
    assert!(outcome.error.is_none(), "{:?}", outcome.error);
    outcome
}

/// `a` and `b` have the same columns and rows, and every column except the derivatives `$x`
/// (not in the CSV) agrees: to 1e-8 relative (absolute below 1) at the consistent initial
/// point (both initialisations stop within their Newton tolerance, 1e-10 on the unknowns, and
/// the hoisted one's row scales no longer hold the fixed unknowns' terms), and afterwards to `run_rtol` of the column's largest magnitude. Why not to rounding
/// all along: a run starting at a steady state takes its first step size from derivatives that
/// are round-off, so the two adaptive step sequences differ (about 1000 steps either way on the
/// flash) and the rows agree to the integration tolerance, not to the last bit.
fn assert_same_run(a: &RunOutcome, b: &RunOutcome, run_rtol: f64) {
    let (ta, tb) = (&a.trajectory, &b.trajectory);
    assert_eq!(ta.names(), tb.names());
    assert_eq!(ta.times(), tb.times());
    for (j, name) in ta.names().iter().enumerate() {
        if name.starts_with('$') {
            continue;
        }
        let (x0, y0) = (ta.row(0)[j], tb.row(0)[j]);
        assert!(
            (x0 - y0).abs() <= 1e-8 * x0.abs().max(1.0),
            "{name} at the start: {x0} (all equations) vs {y0} (hoisted)"
        );
        let scale = (0..ta.len())
            .map(|k| ta.row(k)[j].abs())
            .fold(0.0, f64::max);
        for k in 0..ta.len() {
            let (x, y) = (ta.row(k)[j], tb.row(k)[j]);
            assert!(
                (x - y).abs() <= run_rtol * scale,
                "{name} at t = {}: {x} (all equations) vs {y} (hoisted)",
                ta.times()[k]
            );
        }
    }
}

#[test]
fn the_chain_is_solved_to_its_analytic_values() {
    let c = chain("");
    let (hoisted, report) =
        hoist_parameter_blocks(&c.dae, &c.structure, &InitOptions::default()).unwrap();
    assert_eq!((report.blocks, report.unknowns), (3, 4), "{report:?}");
    assert!(
        report.iterations >= 3,
        "the loop p2² − p2 − 5 = 0 needs Newton: {report:?}"
    );
    let p2 = (1.0 + 21f64.sqrt()) / 2.0;
    for (name, expect) in [("C.p1", 6.0), ("C.p2", p2), ("C.p3", p2 - 1.0), ("C.s", p2)] {
        let v = hoisted.vars.iter().find(|v| v.name == name).unwrap();
        assert!(
            (v.default - expect).abs() <= 1e-10 * expect,
            "{name} = {} vs {expect}",
            v.default
        );
    }
    // The run: h' = 1 + p2 − 6 h from h = 1, with and without hoisting.
    let full = run_dae(&c, &c.dae);
    let fast = run_dae(&c, &hoisted);
    assert_same_run(&full, &fast, 1e-6);
    let j = fast.trajectory.column_index("C.h").unwrap();
    let last = fast.trajectory.len() - 1;
    let h_end = fast.trajectory.row(last)[j];
    let exact = (1.0 + p2) / 6.0 + (1.0 - (1.0 + p2) / 6.0) * (-6.0f64 * 5.0).exp();
    assert!((h_end - exact).abs() < 1e-4, "{h_end} vs {exact}");
}

#[test]
fn the_switch_turns_hoisting_off_and_refuses_other_values() {
    let on = chain("");
    assert!(hoisting_enabled(&on.procedure).unwrap());
    assert!(
        hoist_for_run(&on.dae, &on.structure, &on.procedure)
            .unwrap()
            .is_some()
    );
    let explicit = chain("HoistParameterEquations := TRUE ;");
    assert!(hoisting_enabled(&explicit.procedure).unwrap());
    let off = chain("HoistParameterEquations := FALSE ;");
    assert!(!hoisting_enabled(&off.procedure).unwrap());
    assert!(
        hoist_for_run(&off.dae, &off.structure, &off.procedure)
            .unwrap()
            .is_none()
    );
    let bad = chain("HoistParameterEquations := 3 ;");
    let err = hoisting_enabled(&bad.procedure).unwrap_err();
    assert!(
        matches!(&err, RunError::Settings { message, .. } if message.contains("TRUE or FALSE")),
        "{err:?}"
    );
}

#[test]
fn an_impossible_parameter_names_the_block_and_variable() {
    let text = r#"
TYPE
  Value = 1.0 : -1E6 : 1E6
END
MODEL Bad
  PARAMETER
    a AS REAL DEFAULT 1.0
    b AS REAL DEFAULT 2.0
  VARIABLE
    k, w, h AS Value
  EQUATION
    k = a + b ;
    w = LOG(a - b) ;
    $h = w - h ;
END
PROCESS P
  UNIT B AS Bad
  INITIAL B.h = 1.0 ;
  SOLUTIONPARAMETERS UnitCheck := "off" ;
END
"#;
    let c = compile_text(text);
    let err = hoist_for_run(&c.dae, &c.structure, &c.procedure).unwrap_err();
    let RunError::Simulation { error, task: None } = &err else {
        panic!("{err:?}");
    };
    let SimError::Init(init) = error.as_ref() else {
        panic!("{error:?}");
    };
    assert_eq!(init.variables, ["B.w"], "{init:?}");
    assert_eq!(init.n_blocks, 2, "{init:?}");
    let message = err.to_string();
    assert!(
        message.contains("B.w") && message.contains("block"),
        "{message}"
    );
    assert!(message.contains("LOG"), "the equation is named: {message}");
}

#[test]
fn the_flash_pi_scenario_is_the_same_with_and_without_hoisting() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/flash.gpm");
    let lib = Library::single("flash.gpm", std::fs::read_to_string(path).unwrap());
    let c = compile(&lib, Some("FlashPIScenario")).unwrap_or_else(|d| panic!("{d:?}"));
    let (hoisted, report) = hoist_for_run(&c.dae, &c.structure, &c.procedure)
        .unwrap()
        .unwrap();
    assert_eq!(report.unknowns, 136, "{report:?}");
    let full = run_dae(&c, &c.dae);
    let fast = run_dae(&c, &hoisted);
    assert!(full.trajectory.len() > 300);
    assert_same_run(&full, &fast, 1e-4);
    // The feed columns are still there, and constant.
    let feed: Vec<usize> = fast
        .trajectory
        .names()
        .iter()
        .enumerate()
        .filter(|(_, n)| n.starts_with("F.Feed."))
        .map(|(j, _)| j)
        .collect();
    assert!(feed.len() >= 120, "{}", feed.len());
    for &j in &feed {
        let first = fast.trajectory.row(0)[j];
        // The same blocks, guesses and Newton as the full initialisation: the same values.
        let reference = full.trajectory.row(0)[j];
        assert!(
            (first - reference).abs() <= 1e-12 * reference.abs(),
            "{}: {first} vs {reference}",
            fast.trajectory.names()[j]
        );
        assert!((0..fast.trajectory.len()).all(|k| fast.trajectory.row(k)[j] == first));
    }
    println!(
        "steps {} vs {}, Jacobians {} vs {}",
        full.statistics.steps,
        fast.statistics.steps,
        full.statistics.jacobian_evaluations,
        fast.statistics.jacobian_evaluations
    );
}
