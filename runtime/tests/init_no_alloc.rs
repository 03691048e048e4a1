//! The initialisation's Newton iterations do not allocate, also for a large block solved with
//! faer's sparse LU: on a 1000-unknown algebraic chain (the discretised Bratu problem, one
//! strongly connected block) the allocations of a solve do not depend on how many Newton
//! iterations it takes — the same start solved to a loose and to the default tolerance
//! allocate the same (counting global allocator; one test in this file, each count the least
//! of three solves). The solution is checked against the published value of Bratu's problem
//! at λ = 1.
//! It runs without libtest's harness (`harness = false` in Cargo.toml), on the main thread
//! with faer sequential, so neither libtest's runner thread nor rayon's idle workers can
//! allocate while the count is taken.

use std::alloc::System;

#[path = "models/bratu.rs"]
mod bratu;

use bratu::Bratu;
use gmpc_runtime::{InitOptions, InitSpec, initialise};
use stats_alloc::{INSTRUMENTED_SYSTEM, Region, StatsAlloc};

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

/// Solve from the constant guess 2 to `rtol`; (allocations, Newton iterations, solution).
fn counted_solve(dae: &Bratu, rtol: f64) -> (u64, usize, Vec<f64>) {
    let mut y = vec![2.0; dae.n];
    let region = Region::new(GLOBAL);
    let report = initialise(
        dae,
        0.0,
        &mut y,
        &[],
        &InitSpec::fixed(0),
        None,
        &InitOptions {
            rtol,
            ..InitOptions::default()
        },
    )
    .expect("Bratu at λ = 1 has a solution near the guesses");
    let stats = region.change();
    (
        (stats.allocations + stats.reallocations) as u64,
        report.iterations,
        y,
    )
}

fn newton_iterations_on_a_large_sparse_block_do_not_allocate() {
    let dae = Bratu {
        n: 1000,
        lambda: 1.0,
    };
    // The counter is global: another thread (faer's workers, the test harness) may allocate
    // during a count (126 against 122 once), so each count is the least of three solves — an
    // allocation per Newton iteration shows in every repetition (as `mpc/tests/cdal_no_alloc.rs`).
    let least = |rtol: f64| {
        let runs: Vec<_> = (0..3).map(|_| counted_solve(&dae, rtol)).collect();
        let fewest = runs.iter().map(|r| r.0).min().unwrap();
        let (_, iterations, y) = runs.into_iter().next().unwrap();
        (fewest, iterations, y)
    };
    let (loose, loose_iterations, y_loose) = least(0.3);
    let (tight, tight_iterations, y) = least(1e-10);
    assert!(
        tight_iterations > loose_iterations,
        "the tight tolerance needs more iterations: {loose_iterations} vs {tight_iterations}"
    );
    assert_eq!(
        loose, tight,
        "allocations with {loose_iterations} and {tight_iterations} Newton iterations"
    );
    // Lower-branch solution of Bratu's problem at λ = 1: u(1/2) = 0.140539 (e.g. Boyd 1986;
    // the O(h²) discretisation error at n = 1000 is ~1e-7).
    let mid = 0.5 * (y[499] + y[500]);
    assert!((mid - 0.140_539).abs() < 2e-6, "u(1/2) = {mid}");
    for (a, b) in y.iter().zip(&y_loose) {
        assert!((a - b).abs() <= 0.3 * b.abs(), "{a} vs {b}");
    }
}

/// Without libtest's harness: the one check of this file, on the main thread.
fn main() {
    faer::set_global_parallelism(faer::Par::Seq);
    newton_iterations_on_a_large_sparse_block_do_not_allocate();
    println!("init_no_alloc.rs: newton_iterations_on_a_large_sparse_block_do_not_allocate ok");
}
