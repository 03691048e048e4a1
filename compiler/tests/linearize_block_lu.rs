//! The block-triangular LU of `J` (`linearize/block_lu.rs`: BLT blocks, a sparse LU per
//! non-scalar block, pruned sensitivity solve) against a dense reference: A, B, C, D from
//! `S = −J⁻¹ F_v` with `J` and `F_v` as dense matrices from separately prepared sparse
//! Jacobians and nalgebra's dense partial-pivoting LU. Two models: the flash of
//! `examples/flash.gpm` (one 112- and one 81-unknown block among 91) and the reactor chain
//! (ten 3-unknown algebraic loops).

use gmpc_compiler::ad::SparseJacobian;
use gmpc_compiler::expr::{ExprId, VarId};
use gmpc_compiler::linearize::{
    DaeOutput, LinearModel, LinearizeOptions, Linearizer, LinearizerSpec, Output, StateSelection,
};
use gmpc_compiler::tape::{SlotId, SlotKind, SlotLayout, Tape};
use nalgebra::DMatrix;

#[path = "models/flash.rs"]
mod flash_model;
use flash_model::{flash_dae, steady_point};

#[path = "models/reactor_chain.rs"]
mod reactor_chain;
use reactor_chain::reactor_chain;

/// Options that build the model at exactly the given point (no Jacobian reuse).
fn exact(states: StateSelection) -> LinearizeOptions {
    LinearizeOptions {
        states,
        jacobian_reuse_tolerance: 0.0,
        ..LinearizeOptions::default()
    }
}

/// A, B, C, D at the consistent `point` by dense LU: `w` = derivatives then algebraic slots,
/// `v` = the kept states then the inputs; only slot outputs.
fn dense_reference(
    tape: &Tape,
    layout: &SlotLayout,
    lin: &Linearizer,
    point: &[f64],
) -> [DMatrix<f64>; 4] {
    let unknowns = layout.slots_of_kind(&[SlotKind::Derivative, SlotKind::Algebraic]);
    let kept = &lin.state_subset().kept;
    let v: Vec<SlotId> = kept.iter().chain(lin.inputs()).copied().collect();
    let dense = |wrt: &[SlotId]| {
        let mut jac = SparseJacobian::<4>::new(tape, wrt).unwrap();
        jac.evaluate(tape, point).unwrap();
        DMatrix::from_fn(tape.n_outputs(), wrt.len(), |i, j| jac.get(i, j))
    };
    let j = dense(&unknowns);
    let fv = dense(&v);
    let s = -j.lu().solve(&fv).expect("J is nonsingular");
    let row_of = |slot: SlotId| unknowns.iter().position(|&w| w == slot);
    let derivative = |x: SlotId| lin.states().find(|&(s, _)| s == x).unwrap().1;
    let (nx, nu) = (kept.len(), lin.inputs().len());
    let a = DMatrix::from_fn(nx, nx, |i, c| s[(row_of(derivative(kept[i])).unwrap(), c)]);
    let b = DMatrix::from_fn(nx, nu, |i, c| {
        s[(row_of(derivative(kept[i])).unwrap(), nx + c)]
    });
    let output_row = |k: usize, c: usize| match lin.outputs()[k] {
        Output::Slot(slot) => match row_of(slot) {
            Some(r) => s[(r, c)],
            None => f64::from(u8::from(v[c] == slot)),
        },
        Output::Expression(_) => panic!("slot outputs only"),
    };
    let ny = lin.outputs().len();
    let cm = DMatrix::from_fn(ny, nx, output_row);
    let d = DMatrix::from_fn(ny, nu, |k, c| output_row(k, nx + c));
    [a, b, cm, d]
}

/// Checks A, B, C, D against the reference: max |difference| ≤ 1e-12 · the largest entry of
/// the row block (`[A B]` for A and B, `[C D]` for C and D), so that a structurally zero D, which
/// the dense LU gives as rounding noise of the size of eps · |C|, compares as equal.
fn assert_matches(model: &LinearModel, reference: &[DMatrix<f64>; 4]) {
    let got = [&model.a, &model.b, &model.c, &model.d];
    let max_abs = |r: &DMatrix<f64>| r.iter().fold(0.0f64, |s, v| s.max(v.abs()));
    let state_scale = max_abs(&reference[0]).max(max_abs(&reference[1]));
    let output_scale = max_abs(&reference[2]).max(max_abs(&reference[3]));
    for (k, ((name, m), r)) in ["A", "B", "C", "D"]
        .iter()
        .zip(got)
        .zip(reference)
        .enumerate()
    {
        assert_eq!((m.nrows(), m.ncols()), r.shape(), "{name}");
        let scale = if k < 2 { state_scale } else { output_scale };
        let mut worst = 0.0f64;
        for i in 0..r.nrows() {
            for j in 0..r.ncols() {
                worst = worst.max((m[(i, j)] - r[(i, j)]).abs());
            }
        }
        assert!(
            worst <= 1e-12 * scale.max(1e-300),
            "{name}: max difference {worst:e} against max entry {scale:e}"
        );
    }
}

#[test]
fn reactor_chain_block_lu_matches_a_dense_lu() {
    let (arena, residuals, layout, inputs, outputs, guess) = reactor_chain(10);
    let tape = Tape::compile(&arena, &residuals, &layout).unwrap();
    let mut lin = Linearizer::new(LinearizerSpec {
        residuals: &tape,
        layout: &layout,
        inputs: &inputs,
        outputs: &outputs,
        output_tape: None,
        options: exact(StateSelection::All),
    })
    .unwrap();
    let (large, n_blocks) = lin.jacobian_blocks();
    assert_eq!(large, vec![3; 10], "one algebraic loop T-k-r per unit");
    assert!(n_blocks > 10);
    lin.at(&guess).unwrap();
    let mut point = lin.consistent_point().to_vec();
    // A second, different point: states moved, then consistent again.
    for (i, (x, _)) in lin.states().enumerate() {
        point[x.index()] *= 1.0 + 0.03 * ((i % 3) as f64 - 1.0);
    }
    for p in [lin.consistent_point().to_vec(), point] {
        lin.at(&p).unwrap();
        let consistent = lin.consistent_point().to_vec();
        let model = lin.at(&consistent).unwrap().clone();
        assert_eq!(lin.newton_iterations(), 0);
        assert_matches(&model, &dense_reference(&tape, &layout, &lin, &consistent));
    }
}

#[test]
fn flash_block_lu_matches_a_dense_lu() {
    let dae = flash_dae();
    let var = |name: &str| VarId(dae.vars.iter().position(|v| v.name == name).expect(name) as u32);
    let inputs = [var("F.V1.stem"), var("F.V2.stem")];
    let outputs = [
        DaeOutput::Var(var("F.Drum.P")),
        DaeOutput::Var(var("F.Drum.level")),
    ];
    let (mut lin, layout) =
        Linearizer::for_dae(&dae, &inputs, &outputs, exact(StateSelection::Observable)).unwrap();
    let (large, n_blocks) = lin.jacobian_blocks();
    assert!(large.iter().any(|&m| m > 100), "{large:?}");
    assert!(n_blocks > 50, "{n_blocks}");
    let roots: Vec<ExprId> = dae.equations.iter().map(|e| e.residual).collect();
    let tape = Tape::compile(&dae.arena, &roots, &layout).unwrap();
    let mut point = steady_point(&dae, &layout);
    lin.at(&point).unwrap();
    let steady = lin.consistent_point().to_vec();
    // The steady state, and a transient point: states moved 1 %, (x', z) made consistent.
    for (x, _) in lin.states() {
        point[x.index()] = steady[x.index()] * 1.01;
    }
    for p in [steady, point] {
        lin.at(&p).unwrap();
        let consistent = lin.consistent_point().to_vec();
        let model = lin.at(&consistent).unwrap().clone();
        assert_eq!(lin.newton_iterations(), 0);
        assert_eq!(model.n_states(), 9);
        assert_matches(&model, &dense_reference(&tape, &layout, &lin, &consistent));
    }
    // The drum block's pivot order (Markowitz with threshold): faer's COLAMD order with partial
    // pivoting made 1 424 factor entries off the diagonal for its 380.
    let sizes = lin.jacobian_factor_sizes();
    let &(n, nnz, factors) = sizes.iter().find(|s| s.0 > 100).unwrap();
    assert!(
        factors < 2 * (nnz - n),
        "{n} unknowns, {nnz} entries: {factors} in L and U"
    );
}
