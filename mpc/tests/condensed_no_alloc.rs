//! `CondensedSolver::solve` allocates nothing once the workspace exists: a closed loop (warm
//! starts, working-set changes) and a model change every sample (rebuild of Hc and the rows,
//! refactorisation, re-adding the working set), and the same for AFTI-16 at T = 50 in the
//! pre-stabilised basis (LQR gain rebuilt per sample), also soft-bounded and blocked, run under a counting global allocator. The
//! problems are prepared before the region opens. The file is its own `harness = false` test
//! binary running on the main thread: libtest's runner thread allocates now and then, which a
//! process-wide counter would see.

mod condensed_common;

use std::alloc::System;

use condensed_common::{afti16, in_form, next_sample, random_problem};
use gmpc_mpc::condensed::{CondensedSolver, Settings};
use gmpc_mpc::problem::SoftOutputs;
use gmpc_mpc::{MpcProblem, MpcSolver, SolveStatus};
use stats_alloc::{INSTRUMENTED_SYSTEM, Region, StatsAlloc};

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

fn main() {
    // faer's llt in `MpcProblem::validate` would otherwise start rayon's global pool, whose
    // idle workers allocate from time to time and pollute the process-wide count.
    faer::set_global_parallelism(faer::Par::Seq);
    solve_does_not_allocate();
    println!("condensed_no_alloc: solve allocated nothing");
}

fn solve_does_not_allocate() {
    // A closed-loop sequence of AFTI-16 problems and a sequence with a new model per sample.
    let mut p = afti16(10);
    let mut loop_problems: Vec<MpcProblem> = Vec::new();
    let mut reference = CondensedSolver::new(&p, Settings::default()).unwrap();
    for k in 0..60 {
        p.dr = if k < 30 {
            vec![0.0, 10.0]
        } else {
            vec![0.0, 0.0]
        };
        loop_problems.push(p.clone());
        let du0 = reference.solve(&p).du[..2].to_vec();
        next_sample(&mut p, &du0);
    }
    let varying: Vec<MpcProblem> = (0..10)
        .map(|s| random_problem(4, 2, 2, 8, 40 + s))
        .collect();

    // AFTI-16 at T = 50 (pre-stabilised basis), a closed loop with a model that changes every
    // sample (gain, matrices and factors rebuilt each time).
    let mut p50 = afti16(50);
    let mut long_problems: Vec<MpcProblem> = Vec::new();
    let mut reference = CondensedSolver::new(&p50, Settings::default()).unwrap();
    for k in 0..12 {
        p50.dr = if k < 6 {
            vec![0.0, 10.0]
        } else {
            vec![0.0, 0.0]
        };
        let mut q = p50.clone();
        q.Ad[(0, 0)] *= 1.0 + 1e-3 * (k % 3) as f64;
        long_problems.push(q.clone());
        let du0 = reference.solve(&q).du[..2].to_vec();
        next_sample(&mut p50, &du0);
    }
    let mut long_solver = CondensedSolver::new(&long_problems[0], Settings::default()).unwrap();
    // The same loop with soft output bounds and move blocking (CONTROL 10): slacks over v and
    // equality rows for the blocked moves, in the pre-stabilised basis.
    let extended_problems: Vec<MpcProblem> = long_problems
        .iter()
        .map(|q| {
            let mut q = q.clone();
            q.control_horizon = Some(10);
            q.soft = Some(SoftOutputs::uniform(q.ny(), 10.0, 1.0));
            q
        })
        .collect();
    let mut extended_solver =
        CondensedSolver::new(&extended_problems[0], Settings::default()).unwrap();

    let mut solver = CondensedSolver::new(&loop_problems[0], Settings::default()).unwrap();
    let mut varying_solver = CondensedSolver::new(&varying[0], Settings::default()).unwrap();
    // The AFTI-16 loop again with the working set in the range-space form (n = 20 is below the
    // default `range_form_from`; the T = 50 problems, n = 100, use it by default).
    let mut range_solver = CondensedSolver::new(&loop_problems[0], in_form(0)).unwrap();
    let mut iterations = 0;
    let region = Region::new(GLOBAL);
    for q in &loop_problems {
        let sol = solver.solve(q);
        assert_eq!(sol.status, SolveStatus::Solved);
        iterations += sol.info.iterations;
    }
    for q in &varying {
        assert_eq!(varying_solver.solve(q).status, SolveStatus::Solved);
    }
    for q in &loop_problems {
        assert_eq!(range_solver.solve(q).status, SolveStatus::Solved);
    }
    for q in &long_problems {
        assert_eq!(long_solver.solve(q).status, SolveStatus::Solved);
        assert!(long_solver.stabilised());
    }
    for q in &extended_problems {
        let status = extended_solver.solve(q).status;
        assert!(
            matches!(status, SolveStatus::Solved | SolveStatus::Relaxed),
            "{status:?}"
        );
        assert!(extended_solver.stabilised());
    }
    let stats = region.change();
    assert!(iterations > 20, "the sequence must change working sets");
    assert_eq!(
        (stats.allocations, stats.reallocations),
        (0, 0),
        "solve allocated: {stats:?}"
    );
}
