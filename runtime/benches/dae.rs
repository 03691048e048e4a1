//! Integrator benchmarks (divan). The SUNDIALS side of the same problems runs through the
//! shared harness (`examples/odebench.rs`, see BENCHMARKS.md).
//!
//! `cargo bench -p gmpc-runtime --bench dae`

#[path = "../tests/common/mod.rs"]
mod common;

use common::{DiffReac, Robertson, Tank};
use gmpc_runtime::{InitSpec, LinearSolverKind, Method, SimulationOptions, Simulator};

fn main() {
    divan::main();
}

fn std_tol(kind: LinearSolverKind) -> SimulationOptions {
    SimulationOptions {
        rtol: 1e-6,
        atol: 1e-10,
        linear_solver: kind,
        ..Default::default()
    }
}

/// Robertson as an index-1 DAE, t = 0 … 4e10, rtol 1e-6 / atol 1e-10 (includes initialisation).
#[divan::bench]
fn robertson_dae() -> f64 {
    let model = Robertson;
    let mut sim = Simulator::new(
        &model,
        0.0,
        &[1.0, 0.0, 0.0],
        &[],
        &InitSpec::fixed(2),
        None,
        std_tol(LinearSolverKind::Auto),
    )
    .unwrap();
    sim.advance_to(4e10).unwrap();
    sim.state()[0]
}

/// Method of lines, Fisher–KPP on 10 000 cells (banded sparse Newton matrix), t = 0 … 1.
#[divan::bench(sample_count = 10, sample_size = 1)]
fn diffreac_10000() -> f64 {
    diffreac(10_000, LinearSolverKind::Sparse)
}

/// Dense versus sparse (banded) linear algebra by size: where `LinearSolverKind::Auto` switches.
#[divan::bench(args = [10, 25, 50, 100, 200], sample_count = 20)]
fn diffreac_dense(n: usize) -> f64 {
    diffreac(n, LinearSolverKind::Dense)
}

#[divan::bench(args = [10, 25, 50, 100, 200], sample_count = 20)]
fn diffreac_sparse(n: usize) -> f64 {
    diffreac(n, LinearSolverKind::Sparse)
}

fn diffreac(n: usize, kind: LinearSolverKind) -> f64 {
    let model = DiffReac { n };
    let y0 = model.initial();
    let mut sim = Simulator::new(
        &model,
        0.0,
        &y0,
        &[],
        &InitSpec::fixed(n),
        None,
        std_tol(kind),
    )
    .unwrap();
    sim.advance_to(1.0).unwrap();
    sim.state()[0]
}

/// The MPC pattern: 100 samples of 0.1, an input change and re-initialisation at each.
#[divan::bench(args = [Method::Bdf, Method::Esdirk34])]
fn tank_100_samples(method: Method) -> f64 {
    let model = Tank {
        area: 2.0,
        k: 0.5,
        h_min: 0.0,
    };
    let options = SimulationOptions {
        method,
        rtol: 1e-6,
        atol: 1e-8,
        ..Default::default()
    };
    let mut sim = Simulator::new(
        &model,
        0.0,
        &[2.0, 1.0, 0.0],
        &[1.0],
        &InitSpec::fixed(1),
        None,
        options,
    )
    .unwrap();
    for j in 1..=100 {
        sim.advance_to(j as f64 * 0.1).unwrap();
        sim.set_inputs(&[1.0 + 0.5 * (j as f64 * 0.3).sin()])
            .unwrap();
    }
    sim.state()[0]
}
