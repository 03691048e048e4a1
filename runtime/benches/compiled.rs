//! The compiler's DAE through `CompiledDae` against the hand-written semi-explicit form of the
//! same problem: the cost of the derivatives-as-unknowns bridge (`y = [x; x'; z]`).
//!
//! Also the MPC restart pattern on the flash flowsheet (`flash_100_samples`).
//!
//! `cargo bench -p gmpc-runtime --bench compiled`

#[path = "../tests/common/mod.rs"]
mod common;

use gmpc_compiler::{Library, compile};
use gmpc_runtime::{
    CompiledDae, InitOptions, InitSpec, InitialSystem, Method, SemiExplicitDae, SimulationOptions,
    Simulator, initialise,
};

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

/// The MPC integration pattern on the flash flowsheet (12 states, 290 unknowns, general sparse
/// Newton matrix): 100 samples of 0.02 s, each an input change of both valve stems (±0.01
/// around the steady state) then an advance — re-initialisation, restart, carried Jacobian and
/// LU, refactorisation over fixed pivots. `examples/flash.gpm`, process FlashSLMPC's plant.
#[divan::bench(args = [Method::Bdf, Method::Esdirk34], sample_count = 10)]
fn flash_100_samples(bencher: divan::Bencher, method: Method) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/flash.gpm");
    let mut lib = Library::new();
    lib.add(path.to_string(), std::fs::read_to_string(path).unwrap());
    let p = compile(&lib, Some("FlashSLMPC")).unwrap();
    let model = CompiledDae::new(&p.dae).unwrap();
    let system = InitialSystem::new(&model).unwrap();
    let mut y = model.default_guess();
    let u0 = p.dae.input_values.clone();
    let blocks = system.blocks();
    initialise(
        &system,
        0.0,
        &mut y,
        &u0,
        &InitSpec::fixed(0),
        blocks.as_deref(),
        &InitOptions::default(),
    )
    .unwrap();
    let stems: Vec<usize> = (0..model.n_inputs())
        .filter(|&i| model.input_name(i).ends_with(".stem"))
        .collect();
    assert_eq!(stems.len(), 2, "the two valve stems");
    let nx = model.n_differential();
    let opts = SimulationOptions {
        method,
        ..Default::default()
    };
    bencher.bench_local(|| {
        let mut sim = Simulator::new(
            &model,
            0.0,
            &y,
            &u0,
            &InitSpec::fixed(nx),
            None,
            opts.clone(),
        )
        .unwrap();
        let mut u = u0.clone();
        for k in 0..100 {
            let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
            for &i in &stems {
                u[i] = u0[i] + 0.01 * sign;
            }
            sim.set_inputs(&u).unwrap();
            sim.advance_to(0.02 * (k + 1) as f64).unwrap();
        }
        sim.statistics().steps
    });
}
