//! End to end from source: `examples/flowsheet.gpm` compiled to a DAE, linearised through
//! `Linearizer::for_dae` at a point made consistent by the linearizer's own Newton, with the
//! kept-state sets of `language.md` (last section) for two choices of U and Y, checked against
//! central differences of a residual-only consistent-point solve for the first choice.

use gmpc_compiler::dae::DaeSystem;
use gmpc_compiler::expr::VarId;
use gmpc_compiler::linearize::{DaeOutput, DropReason, LinearizeOptions, Linearizer, guess_point};
use gmpc_compiler::tape::{SlotId, SlotKind, SlotLayout, Tape};
use gmpc_compiler::{Library, compile};
use nalgebra::{DMatrix, DVector};

fn residual_tape(dae: &DaeSystem, layout: &SlotLayout) -> Tape {
    let roots: Vec<_> = dae.equations.iter().map(|e| e.residual).collect();
    Tape::compile(&dae.arena, &roots, layout).unwrap()
}

/// Residual-only reference: Newton on (x', z) with a dense finite-difference Jacobian.
fn consistent_by_residuals(tape: &Tape, unknowns: &[SlotId], point: &mut [f64]) {
    let n = unknowns.len();
    let mut ws = tape.workspace::<f64>();
    let (mut f, mut fp) = (vec![0.0; n], vec![0.0; n]);
    for _ in 0..50 {
        tape.eval(point, &mut ws, &mut f).unwrap();
        let mut jac = DMatrix::zeros(n, n);
        for (j, s) in unknowns.iter().enumerate() {
            let s = s.index();
            let (keep, h) = (point[s], 1e-7 * point[s].abs().max(1.0));
            point[s] = keep + h;
            tape.eval(point, &mut ws, &mut fp).unwrap();
            point[s] = keep;
            for i in 0..n {
                jac[(i, j)] = (fp[i] - f[i]) / h;
            }
        }
        let step = jac.lu().solve(&DVector::from_vec(f.clone())).unwrap();
        for (j, s) in unknowns.iter().enumerate() {
            point[s.index()] -= step[j];
        }
        let scale = unknowns
            .iter()
            .fold(1.0f64, |m, s| m.max(point[s.index()].abs()));
        if step.amax() <= 1e-15 * scale {
            return;
        }
    }
    panic!("reference Newton did not converge");
}

fn plant() -> DaeSystem {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/flowsheet.gpm");
    let text = std::fs::read_to_string(path).unwrap();
    let library = Library::single("flowsheet.gpm", text);
    match compile(&library, Some("PlantSim")) {
        Ok(p) => p.dae,
        Err(diags) => panic!("flowsheet.gpm does not compile: {diags:?}"),
    }
}

fn var(dae: &DaeSystem, name: &str) -> VarId {
    let k = dae.vars.iter().position(|v| v.name == name);
    VarId(k.unwrap_or_else(|| panic!("no variable {name}")) as u32)
}

fn names(
    dae: &DaeSystem,
    lin: &Linearizer,
    layout: &gmpc_compiler::tape::SlotLayout,
) -> Vec<String> {
    lin.state_subset()
        .kept
        .iter()
        .map(|&s| match layout.leaf(s) {
            gmpc_compiler::expr::Leaf::Var(v) => dae.var(v).name.clone(),
            other => panic!("state slot holds {other:?}"),
        })
        .collect()
}

#[test]
fn flowsheet_kept_states_match_the_design_example() {
    let dae = plant();
    assert_eq!(dae.states.len(), 5);
    let tc = var(&dae, "P.R101.Tc");
    let t = var(&dae, "P.R101.T");
    let (lin, layout) = Linearizer::for_dae(
        &dae,
        &[tc],
        &[DaeOutput::Var(t)],
        LinearizeOptions::default(),
    )
    .unwrap();
    assert_eq!(names(&dae, &lin, &layout), ["P.R101.NA", "P.R101.T"]);
    let reasons: Vec<(String, DropReason)> = lin
        .state_subset()
        .dropped
        .iter()
        .map(|d| match layout.leaf(d.state) {
            gmpc_compiler::expr::Leaf::Var(v) => (dae.var(v).name.clone(), d.reason),
            other => panic!("{other:?}"),
        })
        .collect();
    assert!(
        reasons.contains(&("P.R101.N".into(), DropReason::NotMovedByInputs)),
        "{reasons:?}"
    );
    let drum: Vec<_> = reasons
        .iter()
        .filter(|(n, _)| n.starts_with("P.V201."))
        .collect();
    assert_eq!(drum.len(), 2, "{reasons:?}");
    assert!(
        drum.iter().all(|(_, r)| *r == DropReason::NotSeenByOutputs),
        "{reasons:?}"
    );
    assert_eq!(reasons.len(), 3);

    // Y = vapour purity keeps the drum states too.
    let xa = var(&dae, "P.V201.Vap.xA");
    let (lin, layout) = Linearizer::for_dae(
        &dae,
        &[tc],
        &[DaeOutput::Var(xa)],
        LinearizeOptions::default(),
    )
    .unwrap();
    assert_eq!(
        names(&dae, &lin, &layout),
        ["P.R101.NA", "P.R101.T", "P.V201.ML", "P.V201.NA"]
    );
}

#[test]
fn flowsheet_linearisation_matches_finite_differences_of_residuals() {
    let dae = plant();
    let tc = var(&dae, "P.R101.Tc");
    let t = var(&dae, "P.R101.T");
    let (mut lin, layout) = Linearizer::for_dae(
        &dae,
        &[tc],
        &[DaeOutput::Var(t)],
        LinearizeOptions::default(),
    )
    .unwrap();
    // Linearise at the defaults (made consistent by Newton): the reactor loop is stable there.
    let point = guess_point(&dae, &layout, 0.0);
    let model = lin.at(&point).unwrap();
    assert_eq!(
        (model.n_states(), model.n_inputs(), model.n_outputs()),
        (2, 1, 1)
    );
    assert!(model.a.col_iter().all(|c| c.iter().all(|v| v.is_finite())));
    // C selects T; Tc moves only T' directly (through Q in the energy balance).
    assert_eq!((model.c[(0, 0)], model.c[(0, 1)]), (0.0, 1.0));
    assert_eq!(model.b[(0, 0)], 0.0);
    assert!(model.b[(1, 0)] > 0.0);
    let model = model.clone();

    // Against central differences of x'(x_K, u) from residual evaluations only.
    let tape = residual_tape(&dae, &layout);
    let unknowns = layout.slots_of_kind(&[SlotKind::Derivative, SlotKind::Algebraic]);
    let consistent = lin.consistent_point().to_vec();
    let xdot_of = |p: &[f64]| -> Vec<f64> {
        let mut p = p.to_vec();
        consistent_by_residuals(&tape, &unknowns, &mut p);
        lin.state_subset()
            .kept
            .iter()
            .map(|&x| {
                let (_, d) = lin.states().find(|(s, _)| *s == x).unwrap();
                p[d.index()]
            })
            .collect()
    };
    let columns: Vec<SlotId> = lin
        .state_subset()
        .kept
        .iter()
        .chain(lin.inputs())
        .copied()
        .collect();
    for (j, c) in columns.iter().enumerate() {
        let h = 1e-6 * consistent[c.index()].abs().max(1.0);
        let (mut plus, mut minus) = (consistent.clone(), consistent.clone());
        plus[c.index()] += h;
        minus[c.index()] -= h;
        let (fp, fm) = (xdot_of(&plus), xdot_of(&minus));
        for i in 0..2 {
            let fd = (fp[i] - fm[i]) / (2.0 * h);
            let ad = if j < 2 {
                model.a[(i, j)]
            } else {
                model.b[(i, j - 2)]
            };
            assert!(
                (ad - fd).abs() <= 1e-6 * fd.abs().max(1e-6),
                "d x'_{i} / d column {j}: AD {ad:e}, FD {fd:e}"
            );
        }
    }
    for (got, want) in model.xdot.iter().zip(xdot_of(&consistent)) {
        assert!(
            (got - want).abs() <= 1e-9 * want.abs().max(1e-6),
            "xdot {got} vs {want}"
        );
    }
}
