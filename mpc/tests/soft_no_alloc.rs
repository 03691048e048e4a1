//! Soft output bounds keep `solve` allocation-free on the condensed and CDAL paths: the
//! slack-extended QP and the kinked coordinate update live in the workspaces built by `new`.
//! Counted under an instrumented global allocator on the infeasible AFTI-16 L1-QP (relaxed) and
//! its next closed-loop samples, warm started. One test in this file, and — as in `cdal_no_alloc.rs` —
//! each measurement is repeated and the least count must be zero, because faer's worker
//! threads may allocate at any moment; an allocation inside `solve` shows in every repetition.
//! It runs without libtest's harness (`harness = false` in Cargo.toml), on the main thread
//! with faer sequential, so neither libtest's runner thread nor rayon's idle workers can
//! allocate while the count is taken.

use gmpc_mpc::cdal::{Cdal, Settings as CdalSettings};
use gmpc_mpc::condensed::{CondensedSolver, Settings};
use gmpc_mpc::problem::SoftOutputs;
use gmpc_mpc::test_problems::{afti16, next_sample};
use gmpc_mpc::{MpcProblem, MpcSolver, SolveStatus};
use stats_alloc::{INSTRUMENTED_SYSTEM, Region, StatsAlloc};
use std::alloc::System;

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

fn least_allocations(solver: &mut dyn MpcSolver, problems: &[MpcProblem]) -> usize {
    (0..5)
        .map(|_| {
            solver.reset_warm_start();
            let region = Region::new(GLOBAL);
            for p in problems {
                let status = solver.solve(p).status;
                assert!(
                    matches!(
                        status,
                        SolveStatus::Relaxed | SolveStatus::Solved | SolveStatus::MaxIterations
                    ),
                    "{status:?}"
                );
            }
            let stats = region.change();
            stats.allocations + stats.reallocations
        })
        .min()
        .unwrap()
}

fn soft_solves_do_not_allocate() {
    let mut first = afti16(10);
    first.x0 = vec![0.0, 5.0, 0.0, 0.0];
    first.soft = Some(SoftOutputs::uniform(2, 1e3, 1e-2));
    let mut problems = vec![first.clone()];
    let mut reference = CondensedSolver::new(&first, Settings::default()).unwrap();
    for _ in 0..3 {
        let last = problems.last().unwrap();
        let du0 = reference.solve(last).du[..2].to_vec();
        problems.push(next_sample(last, &du0));
    }
    assert_eq!(reference.solve(&first).status, SolveStatus::Relaxed);
    let mut condensed = CondensedSolver::new(&first, Settings::default()).unwrap();
    assert_eq!(least_allocations(&mut condensed, &problems), 0, "condensed");
    let settings = CdalSettings {
        max_iter: 300,
        ..CdalSettings::default()
    };
    let mut cdal = Cdal::new(&first, settings);
    assert_eq!(least_allocations(&mut cdal, &problems), 0, "cdal");
}

/// Without libtest's harness: the one check of this file, on the main thread.
fn main() {
    faer::set_global_parallelism(faer::Par::Seq);
    soft_solves_do_not_allocate();
    println!("soft_no_alloc.rs: soft_solves_do_not_allocate ok");
}
