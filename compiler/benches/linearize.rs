//! One prepared re-linearisation (`Linearizer::at`) of a reactor chain with 10 states and 50
//! algebraic variables (an algebraic loop per unit), 11 inputs and 2 outputs: what SL-MPC calls
//! every sample. `consistent`: the point already satisfies F = 0 (one Jacobian evaluation,
//! refactorisation and solve); `shifted_states`: the states moved by 1 %, so Newton first makes
//! (x', z) consistent starting from the previous values. `prepare` is the one-off `new`.

use divan::Bencher;

use gmpc_compiler::linearize::{LinearizeOptions, Linearizer, LinearizerSpec};
use gmpc_compiler::tape::Tape;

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
