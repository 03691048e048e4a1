//! One prepared re-linearisation (`Linearizer::at`) of a reactor chain with 10 states and 50
//! algebraic variables (an algebraic loop per unit), 11 inputs and 2 outputs: what SL-MPC calls
//! every sample. `consistent`: the point already satisfies F = 0 (one Jacobian evaluation,
//! refactorisation and solve); `shifted_states`: the states moved by 1 %, so Newton first makes
//! (x', z) consistent starting from the previous values. `prepare` is the one-off `new`.
//!
//! `flash_*`: the flash drum of `examples/flash.gpm` (process `FlashSLMPC`, 283 unknowns, 12
//! states, U = the two valve stems, Y = drum pressure and level, observable states as the
//! controller uses them) — what the SL-MPC loop calls every 0.02 s sample. `flash_consistent`
//! is the steady state; `flash_integrator_point` moves the states by 1e-4 relative and x', z
//! to within 1e-7 of consistency, as the integrator hands them over.

use divan::Bencher;

use gmpc_compiler::expr::VarId;
use gmpc_compiler::linearize::{
    DaeOutput, LinearizeOptions, Linearizer, LinearizerSpec, StateSelection,
};
use gmpc_compiler::tape::{SlotId, SlotKind, Tape};

fn main() {
    divan::main();
}

#[path = "../tests/models/reactor_chain.rs"]
mod reactor_chain;
use reactor_chain::reactor_chain;

struct Prepared {
    lin: Linearizer,
    consistent: Vec<f64>,
    shifted: Vec<f64>,
}

fn prepared() -> Prepared {
    let (arena, residuals, layout, inputs, outputs, guess) = reactor_chain(10);
    let tape = Tape::compile(&arena, &residuals, &layout).unwrap();
    let mut lin = Linearizer::new(LinearizerSpec {
        residuals: &tape,
        layout: &layout,
        inputs: &inputs,
        outputs: &outputs,
        output_tape: None,
        options: LinearizeOptions::default(),
    })
    .unwrap();
    lin.at(&guess).unwrap();
    let consistent = lin.consistent_point().to_vec();
    let mut shifted = consistent.clone();
    for (x, _) in lin.states() {
        shifted[x.index()] *= 1.01;
    }
    Prepared {
        lin,
        consistent,
        shifted,
    }
}

#[divan::bench(sample_count = 200)]
fn consistent(bencher: Bencher) {
    let mut p = prepared();
    bencher.bench_local(|| {
        let model = p.lin.at(divan::black_box(&p.consistent)).unwrap();
        divan::black_box(model.a[(0, 0)]);
    });
}

#[divan::bench(sample_count = 200)]
fn shifted_states(bencher: Bencher) {
    let mut p = prepared();
    bencher.bench_local(|| {
        let model = p.lin.at(divan::black_box(&p.shifted)).unwrap();
        divan::black_box(model.a[(0, 0)]);
    });
}

#[divan::bench(sample_count = 50)]
fn prepare(bencher: Bencher) {
    let (arena, residuals, layout, inputs, outputs, _) = reactor_chain(10);
    let tape = Tape::compile(&arena, &residuals, &layout).unwrap();
    bencher.bench_local(|| {
        Linearizer::new(LinearizerSpec {
            residuals: &tape,
            layout: &layout,
            inputs: &inputs,
            outputs: &outputs,
            output_tape: None,
            options: LinearizeOptions::default(),
        })
        .unwrap()
    });
}

/// The flash linearizer prepared as the SL-MPC controller prepares it, and two points.
fn flash() -> Prepared {
    let dae = flash_model::flash_dae();
    let var = |name: &str| VarId(dae.vars.iter().position(|v| v.name == name).expect(name) as u32);
    let inputs = [var("F.V1.stem"), var("F.V2.stem")];
    let outputs = [
        DaeOutput::Var(var("F.Drum.P")),
        DaeOutput::Var(var("F.Drum.level")),
    ];
    let options = LinearizeOptions {
        states: StateSelection::Observable,
        ..LinearizeOptions::default()
    };
    let (mut lin, layout) = Linearizer::for_dae(&dae, &inputs, &outputs, options).unwrap();
    let point = flash_model::steady_point(&dae, &layout);
    lin.at(&point).unwrap();
    let consistent = lin.consistent_point().to_vec();
    // The integrator's point: states moved, then (x', z) consistent to the integrator's
    // tolerance rather than the linearizer's (a perturbation of 1e-7 relative).
    let mut moved = consistent.clone();
    for (x, _) in lin.states() {
        moved[x.index()] *= 1.0 + 1e-4;
    }
    lin.at(&moved).unwrap();
    let mut shifted = lin.consistent_point().to_vec();
    for (s, v) in shifted.iter_mut().enumerate() {
        let kind = layout.kind(SlotId(s as u32));
        if matches!(kind, SlotKind::Derivative | SlotKind::Algebraic) {
            *v += 1e-7 * (v.abs() + 1e-3);
        }
    }
    Prepared {
        lin,
        consistent,
        shifted,
    }
}

#[divan::bench(sample_count = 100)]
fn flash_consistent(bencher: Bencher) {
    let mut p = flash();
    bencher.bench_local(|| {
        let model = p.lin.at(divan::black_box(&p.consistent)).unwrap();
        divan::black_box(model.a[(0, 0)]);
    });
}

#[divan::bench(sample_count = 100)]
fn flash_integrator_point(bencher: Bencher) {
    let mut p = flash();
    bencher.bench_local(|| {
        let model = p.lin.at(divan::black_box(&p.shifted)).unwrap();
        divan::black_box(model.a[(0, 0)]);
    });
}

#[path = "../tests/models/flash.rs"]
mod flash_model;
