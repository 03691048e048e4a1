//! The compiler's DAE through `CompiledDae` against the hand-written semi-explicit form of the
//! same problem: the cost of the derivatives-as-unknowns bridge (`y = [x; x'; z]`).
//!
//! `cargo bench -p gmpc-runtime --bench compiled`

#[path = "../tests/common/mod.rs"]
mod common;

use gmpc_compiler::{Library, compile};
use gmpc_runtime::{CompiledDae, InitSpec, SimulationOptions, Simulator};

fn main() {
    divan::main();
}

fn options() -> SimulationOptions {
    SimulationOptions {
        rtol: 1e-6,
        atol: 1e-10,
        ..Default::default()
    }
}

/// Robertson from `tests/cases/robertson.gpm`, t = 0 … 4e10, rtol 1e-6 / atol 1e-10.
#[divan::bench]
fn robertson_gpm(bencher: divan::Bencher) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/cases/robertson.gpm");
    let mut lib = Library::new();
    lib.add(path.to_string(), std::fs::read_to_string(path).unwrap());
    let p = compile(&lib, None).unwrap();
    let model = CompiledDae::new(&p.dae).unwrap();
    // y = [y1, y2, $y1, $y2, y3], consistent at t = 0.
    let y0 = [1.0, 0.0, -0.04, 0.04, 0.0];
    bencher.bench_local(|| {
        let mut sim =
            Simulator::new(&model, 0.0, &y0, &[], &InitSpec::fixed(2), None, options()).unwrap();
        sim.advance_to(4e10).unwrap();
        let s = sim.statistics();
        (sim.state()[0], s.steps)
    });
}

/// The same problem written by hand in semi-explicit form (runtime/tests/common).
#[divan::bench]
fn robertson_hand_written() -> f64 {
    let model = common::Robertson;
    let mut sim = Simulator::new(
        &model,
        0.0,
        &[1.0, 0.0, 0.0],
        &[],
        &InitSpec::fixed(2),
        None,
        options(),
    )
    .unwrap();
    sim.advance_to(4e10).unwrap();
    sim.state()[0]
}
