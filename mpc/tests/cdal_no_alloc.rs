//! CDAL's `solve` allocates nothing once the workspace exists (`mpc.md` §4): counted under an
//! instrumented global allocator, for the MPC entry point (selected and y-extended outputs) and
//! the stage-form entry point, warm and cold. One test in this file, so no other test thread
//! allocates while the count is taken; the counter is global, and faer's worker threads
//! (started by the problem generators) may allocate at any moment, so each measurement is
//! repeated and the least count must be zero — an allocation inside `solve` shows in every
//! repetition.
//! It runs without libtest's harness (`harness = false` in Cargo.toml), on the main thread
//! with faer sequential, so neither libtest's runner thread nor rayon's idle workers can
//! allocate while the count is taken.

use gmpc_mpc::MpcSolver;
use gmpc_mpc::cdal::{Cdal, Settings, StageProblem};
use gmpc_mpc::test_problems::{afti16, next_sample, random_system};
use stats_alloc::{INSTRUMENTED_SYSTEM, Region, StatsAlloc};
use std::alloc::System;

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

fn solves_do_not_allocate() {
    for dynamics_moves in [false, true] {
        let settings = Settings {
            max_iter: 300,
            dynamics_moves,
            ..Settings::default()
        };
        solves_do_not_allocate_with(settings);
    }
    // Anderson acceleration: its workspace is built with the solver.
    solves_do_not_allocate_with(Settings {
        max_iter: 300,
        ..Settings::anderson()
    });
}

fn solves_do_not_allocate_with(settings: Settings) {
    // AFTI-16: outputs select states. Random system: outputs extend the state.
    // A blocked AFTI-16 (control horizon 3): the blocked moves are skipped, not stored apart.
    let mut blocked = afti16(10);
    blocked.control_horizon = Some(3);
    for first in [afti16(10), random_system(5, 2, 2, 8, 1.1, 3), blocked] {
        let second = next_sample(&first, &[0.1; 2][..first.nu()]);
        let mut solver = Cdal::new(&first, settings);
        let counts: Vec<usize> = (0..5)
            .map(|_| {
                let region = Region::new(GLOBAL);
                solver.solve(&first);
                solver.solve(&second);
                solver.reset_warm_start();
                solver.solve(&first);
                let stats = region.change();
                stats.allocations + stats.reallocations
            })
            .collect();
        assert_eq!(counts.iter().min(), Some(&0), "{counts:?}");
    }
    let p = afti16(5);
    let ns = 6;
    let eye = |n: usize| faer::Mat::<f64>::from_fn(n, n, |i, j| f64::from(u8::from(i == j)));
    let stage = StageProblem {
        A: faer::Mat::from_fn(ns, ns, |i, j| {
            if i < 4 && j < 4 {
                p.Ad[(i, j)]
            } else if i < 4 {
                p.Bd[(i, j - 4)]
            } else {
                f64::from(u8::from(i == j))
            }
        }),
        B: faer::Mat::from_fn(ns, 2, |i, j| {
            if i < 4 {
                p.Bd[(i, j)]
            } else {
                f64::from(u8::from(i - 4 == j))
            }
        }),
        e: vec![0.0; ns],
        Q: eye(ns),
        q: vec![0.0, 0.0, 0.0, -10.0, 0.0, 0.0],
        R: eye(2),
        s0: vec![0.0; ns],
        horizon: 5,
        s_min: vec![-30.0; ns],
        s_max: vec![30.0; ns],
        v_min: vec![-5.0; 2],
        v_max: vec![5.0; 2],
    };
    let mut solver = Cdal::new_stage(&stage, settings);
    let counts: Vec<usize> = (0..5)
        .map(|_| {
            let region = Region::new(GLOBAL);
            solver.solve_stage(&stage);
            let stats = region.change();
            stats.allocations + stats.reallocations
        })
        .collect();
    assert_eq!(counts.iter().min(), Some(&0), "{counts:?}");
}

/// Without libtest's harness: the one check of this file, on the main thread.
fn main() {
    faer::set_global_parallelism(faer::Par::Seq);
    solves_do_not_allocate();
    println!("cdal_no_alloc.rs: solves_do_not_allocate ok");
}
