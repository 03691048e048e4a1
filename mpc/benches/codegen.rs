//! Generated C controller against the Rust CDAL, per closed-loop step (200 warm-started steps
//! of AFTI-16 with a set-point change, and of a 3-mass chain). Before the divan benches of the
//! Rust side, `main` generates the C for the same problems, builds it with `gcc -O2` together
//! with a small timing main (fed the same 200 states over stdin), prints the C time per step
//! and the `size` of the compiled controller object. Needs gcc (and binutils' `size`); without
//! them only the Rust side runs.

use gmpc_mpc::MpcProblem;
use gmpc_mpc::MpcSolver;
use gmpc_mpc::cdal::{Cdal, Settings};
use gmpc_mpc::codegen::{ControllerSpec, generate};
use gmpc_mpc::test_problems::{afti16, mass_spring_chain, next_sample};

#[path = "common/c_timing.rs"]
mod c_timing;
use c_timing::time_generated_c;

const STEPS: usize = 200;

fn afti() -> MpcProblem {
    afti16(10)
}

fn chain() -> MpcProblem {
    let mut p = mass_spring_chain(3, 10, 3);
    p.dr = vec![0.2, -0.1, 0.0];
    p
}

/// The 200 closed-loop problems of the Rust loop (the plant is the model).
fn closed_loop(p0: &MpcProblem) -> Vec<MpcProblem> {
    let mut solver = Cdal::new(p0, Settings::default());
    let mut p = p0.clone();
    let mut out = Vec::with_capacity(STEPS);
    for t in 0..STEPS {
        if t == STEPS / 2 {
            p.dr.iter_mut().for_each(|r| *r *= -0.5);
        }
        out.push(p.clone());
        let du0 = solver.solve(&p).du[..p.nu()].to_vec();
        p = next_sample(&p, &du0);
    }
    out
}

fn c_side(name: &str, p: &MpcProblem, loop_problems: &[MpcProblem]) -> Option<()> {
    let dir = tempfile::tempdir().ok()?;
    let code = generate(&ControllerSpec::new(name, p.clone(), Settings::default())).ok()?;
    std::fs::write(dir.path().join(&code.header_name), &code.header).ok()?;
    std::fs::write(dir.path().join(&code.source_name), &code.source).ok()?;
    let records: Vec<Vec<f64>> = loop_problems
        .iter()
        .map(|q| q.x0.iter().chain(&q.u_prev).chain(&q.dr).copied().collect())
        .collect();
    time_generated_c(dir.path(), name, &records)
}

fn main() {
    for (name, p) in [("afti16", afti()), ("chain3", chain())] {
        if c_side(name, &p, &closed_loop(&p)).is_none() {
            println!("{name}: C side skipped (gcc, size or the generator failed)");
        }
    }
    divan::main();
}

fn rust_loop(bencher: divan::Bencher, p: MpcProblem) {
    let problems = closed_loop(&p);
    let mut solver = Cdal::new(&p, Settings::default());
    bencher
        .counter(divan::counter::ItemsCount::new(STEPS))
        .bench_local(|| {
            solver.reset_warm_start();
            let mut sink = 0.0;
            for q in &problems {
                sink += solver.solve(q).du[0];
            }
            sink
        });
}

/// Rust CDAL on the 200 AFTI-16 closed-loop problems (warm started), per loop.
#[divan::bench(sample_count = 5, sample_size = 1)]
fn rust_cdal_afti16(bencher: divan::Bencher) {
    rust_loop(bencher, afti());
}

/// Rust CDAL on the 200 chain closed-loop problems, per loop.
#[divan::bench(sample_count = 5, sample_size = 1)]
fn rust_cdal_chain3(bencher: divan::Bencher) {
    rust_loop(bencher, chain());
}
