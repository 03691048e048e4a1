//! Flattening semantics on the valid corpus: parameter binding precedence (PROCESS SET over
//! model SET over own SET over DEFAULT, EXTENDS SET of inherited defaults), unit arrays and
//! dotted names, FOR unrolling, structural IF, switched IF, topology equalities, and the
//! resolved procedure (controllers, schedule) — checked on the flat model and its dump.

use gmpc_compiler::dae::VarKind;
use gmpc_compiler::flat::{FlatModel, FlatTask, ResetTarget};
use gmpc_compiler::{Library, compile, emit, flatten::flatten};

fn load(name: &str) -> Library {
    let path = format!("{}/tests/corpus/valid/{name}", env!("CARGO_MANIFEST_DIR"));
    Library::single(name, std::fs::read_to_string(path).expect("corpus file"))
}

fn flat(lib: &Library) -> FlatModel {
    flatten(lib, None).unwrap_or_else(|d| panic!("{d:#?}"))
}

fn param(model: &FlatModel, name: &str) -> f64 {
    model
        .params
        .iter()
        .find(|p| p.name == name)
        .unwrap_or_else(|| panic!("no parameter {name}"))
        .value
}

#[test]
fn parameter_binding_follows_set_precedence() {
    let lib = load("extends_sets.gpm");
    let m = flat(&lib);
    // EXTENDS: GravityTank's own SET overrides the inherited DEFAULT 2.0.
    assert_eq!(param(&m, "L.T1.A"), 3.0);
    // Line's SET gives 0.5; the PROCESS SET overrides it for T2 only.
    assert_eq!(param(&m, "L.T1.c"), 0.5);
    assert_eq!(param(&m, "L.T2.c"), 0.8);
    // PRESET replaces the initial guess.
    let h1 = m.var_by_name("L.T1.h").expect("L.T1.h");
    assert_eq!(m.var(h1).default, 0.64);
}

#[test]
fn inheritance_and_topology_give_the_expected_equations() {
    let lib = load("extends_sets.gpm");
    let c = compile(&lib, None).unwrap_or_else(|d| panic!("{d:#?}"));
    // Tanks: h, In.F, Out.F each (3 x 2) + source Out.F = 7 variables; per tank 2 equations
    // (inherited balance + own outflow), 2 connections.
    assert_eq!(c.dae.vars.len(), 7);
    assert_eq!(c.dae.equations.len(), 6);
    let states: Vec<&str> = c
        .dae
        .states
        .iter()
        .map(|&v| c.dae.var(v).name.as_str())
        .collect();
    assert_eq!(states, ["L.T1.h", "L.T2.h"]);
    let text = emit::flat(&flatten(&lib, None).expect("flat"), lib.sources());
    assert!(text.contains("L.T1.In.F - L.S.Out.F = 0"), "{text}");
    assert!(text.contains("L.T2.In.F - L.T1.Out.F = 0"), "{text}");
}

#[test]
fn the_procedure_is_resolved_to_flat_ids() {
    let lib = load("extends_sets.gpm");
    let c = compile(&lib, None).unwrap_or_else(|d| panic!("{d:#?}"));
    let p = &c.procedure;
    assert_eq!(p.controllers.len(), 1);
    let ctl = &p.controllers[0];
    assert_eq!(
        (ctl.sample, ctl.prediction, ctl.control),
        (Some(1.0), Some(20), Some(4))
    );
    let mv = &ctl.variables[0];
    assert_eq!(c.dae.var(mv.var).name, "L.S.Out.F");
    assert_eq!(c.dae.kind(mv.var), VarKind::Input);
    assert_eq!(
        (mv.lower, mv.upper, mv.rate),
        (Some(0.0), Some(2.0), Some(0.1))
    );
    let cv = &ctl.variables[1];
    assert_eq!(
        cv.target.as_ref().map(|t| (t.name.as_str(), t.value)),
        Some(("hsp", 0.5))
    );
    let Some(FlatTask::Sequence(tasks)) = &p.schedule else {
        panic!("a sequence")
    };
    assert_eq!(tasks.len(), 6);
    assert!(matches!(tasks[1], FlatTask::Activate(0, _)));
    match &tasks[2] {
        FlatTask::Reset(specs, _) => assert_eq!(
            specs[0].target,
            ResetTarget::ControllerTarget {
                controller: 0,
                variable: 1
            }
        ),
        other => panic!("{other:?}"),
    }
    match &tasks[4] {
        FlatTask::Linearise(l, _) => {
            assert_eq!(l.inputs, [mv.var]);
            assert_eq!(l.outputs, [cv.var]);
        }
        other => panic!("{other:?}"),
    }
    let keys: Vec<&str> = p.solution_parameters.iter().map(|s| s.key).collect();
    assert_eq!(keys, ["ReportingInterval", "Solver"]);
}

#[test]
fn arrays_loops_and_switched_ifs_unroll_to_scalar_equations() {
    let lib = load("arrays_loops.gpm");
    let m = flat(&lib);
    // 4 tanks x (M, Fin, Fout, z) + x(4) + Total + Feed.
    assert_eq!(m.vars.len(), 22);
    // 4 x 2 tank equations, 1 + 3 links, 4 x(i), 1 Total, 4 switched z (the IF on the
    // LOGICAL parameter is decided at compile time and adds nothing).
    assert_eq!(m.eqs.len(), 21);
    assert_eq!(param(&m, "Plant.T(3).k"), 0.25);
    assert_eq!(param(&m, "Plant.T(4).k"), 0.5);
    let text = emit::flat(&m, lib.sources());
    for expected in [
        "Plant.T(4).Fin - Plant.T(3).Fout = 0",
        "Plant.x(3) - 0.25 = 0",
        "Plant.x(4) - 0.75 = 0",
        "Plant.T(2).M > 2",
    ] {
        assert!(text.contains(expected), "missing `{expected}` in\n{text}");
    }
    let c = compile(&lib, None).unwrap_or_else(|d| panic!("{d:#?}"));
    assert_eq!(c.dae.states.len(), 4);
    assert_eq!(c.dae.inputs.len(), 1);
    assert!(c.structure.report.is_nonsingular());
}
