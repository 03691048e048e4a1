//! The condensed active-set path against the clarabel reference adapter (an interior-point
//! method on the sparse form, with its polish step): the same moves on random stable and
//! unstable systems, AFTI-16 and a mass–spring chain, with active input, rate and output bounds.

mod condensed_common;

use condensed_common::{afti16, mass_spring, random_problem};
use gmpc_mpc::clarabel::{ClarabelMpc, ClarabelSettings};
use gmpc_mpc::condensed::{CondensedSolver, Settings};
use gmpc_mpc::{MpcProblem, MpcSolver, SolveStatus};

/// Max |Δu − Δu*| / max(1, ‖Δu*‖∞), and whether any bound was active at our solution.
fn compare(p: &MpcProblem) -> Option<(f64, bool)> {
    let mut ours = CondensedSolver::new(p, Settings::default()).expect("valid problem");
    let mut reference = ClarabelMpc::new(p, ClarabelSettings::default());
    let a = ours.solve(p).clone();
    let b = reference.solve(p);
    if b.status != SolveStatus::Solved {
        return None;
    }
    assert_eq!(a.status, SolveStatus::Solved);
    let scale = b.du.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    let err =
        a.du.iter()
            .zip(&b.du)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
            / scale;
    let rel_obj = (a.objective - b.objective).abs() / b.objective.abs().max(1.0);
    assert!(
        rel_obj < 1e-7,
        "objective {} vs {}",
        a.objective,
        b.objective
    );
    Some((err, ours.active_set().working_set_size() > 0))
}

#[test]
fn agrees_with_clarabel_on_random_systems() {
    let (mut compared, mut constrained) = (0, 0);
    for seed in 0..30u64 {
        let (nx, nu, ny) = (
            2 + seed as usize % 5,
            1 + seed as usize % 3,
            1 + seed as usize % 2,
        );
        let p = random_problem(nx, nu, ny, 5 + seed as usize % 10, 500 + seed);
        if let Some((err, active)) = compare(&p) {
            assert!(err <= 1e-6, "seed {seed}: relative move error {err:e}");
            compared += 1;
            constrained += usize::from(active);
        }
    }
    assert!(compared >= 25, "clarabel solved only {compared} of 30");
    assert!(
        constrained >= 10,
        "only {constrained} instances had active bounds"
    );
}

#[test]
fn agrees_with_clarabel_on_afti16_and_a_mass_spring_chain() {
    for p in [afti16(10), mass_spring(4, 10, 3), mass_spring(8, 15, 4)] {
        let (err, active) = compare(&p).expect("clarabel solves the benchmark problems");
        assert!(err <= 1e-6, "relative move error {err:e}");
        assert!(active, "bounds should be active");
    }
}

/// AFTI-16 at T = 50: cond(Hc) ≈ 1e15 (the unstable pole, 1.31^50), where condensed solvers
/// return visibly wrong moves. Ours must either flag the solve or return a feasible point whose
/// cost matches the sparse-form reference; the moves themselves are only weakly determined.
#[test]
fn long_unstable_horizon_is_feasible_and_cost_optimal_or_flagged() {
    let mut p = afti16(50);
    let mut ours = CondensedSolver::new(&p, Settings::default()).unwrap();
    let mut solved = 0;
    for k in 0..20 {
        p.dr = if k < 10 {
            vec![0.0, 10.0]
        } else {
            vec![0.0, 0.0]
        };
        let a = ours.solve(&p).clone();
        let mut reference = ClarabelMpc::new(&p, ClarabelSettings::default());
        let b = reference.solve(&p).clone();
        if a.status == SolveStatus::Solved && b.status == SolveStatus::Solved {
            solved += 1;
            let y = condensed_common::simulate_outputs(&p, &a.du);
            for (i, v) in y.iter().enumerate() {
                let r = i % 2;
                assert!(
                    v >= &(p.y_min[r] - 1e-6) && v <= &(p.y_max[r] + 1e-6),
                    "sample {k}: output {i} = {v} out of bounds"
                );
            }
            // Costs by simulation (independent of either solver's bookkeeping).
            let (ja, jb) = (p.objective(&a.du), p.objective(&b.du));
            assert!(
                (a.objective - ja).abs() <= 1e-9 * ja.abs().max(1.0),
                "reported cost"
            );
            let mut u = p.u_prev.clone();
            for t in 0..p.horizon {
                for (c, uc) in u.iter_mut().enumerate() {
                    *uc += a.du[t * 2 + c];
                    assert!(uc.abs() <= 25.0 + 1e-6, "sample {k}: input bound");
                }
            }
            // cond(Hc) ≈ 1e15 makes the result depend on the pivoting path: 7e-7 at worst on
            // this sequence with the current code, 1.7e-5 with a Householder variant of the
            // update, up to 2e-3 on the harness's T = 50 sequence. 1e-4 still catches a wrong
            // active set of the kind qpOASES returns here (errors of 1e-2 and more).
            let rel = (ja - jb) / jb.abs().max(1.0);
            assert!(rel < 1e-4, "sample {k}: cost {ja} vs reference {jb}");
        } else {
            assert_ne!(
                a.status,
                SolveStatus::Infeasible,
                "sample {k}: the QP is feasible"
            );
        }
        let du0 = a.du[..2].to_vec();
        condensed_common::next_sample(&mut p, &du0);
    }
    assert!(solved >= 15, "only {solved} of 20 solved");
}
