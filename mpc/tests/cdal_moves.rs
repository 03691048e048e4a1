//! The two convergence aids of CDAL against independent references: the dynamics-consistent
//! moves (`Settings::dynamics_moves`) and the cost-weighted preconditioner
//! (`Settings::cost_weight`). Each must leave the solution where clarabel and the condensed
//! active set put it and must cut the sweep count on the problem it was made for (AFTI-16 at
//! the §2.3 weights for the moves, at the harness's Wy = 100·I for the preconditioner).

mod reference;
use gmpc_mpc::cdal::{Cdal, Settings};
use gmpc_mpc::condensed::CondensedSolver;
use gmpc_mpc::problem::SoftOutputs;
use gmpc_mpc::test_problems::{afti16, mass_spring_chain, next_sample};
use gmpc_mpc::{MpcProblem, MpcSolver, SolveStatus};
use reference::{clarabel, rel_err};

/// A warm-started closed loop of `samples` QPs driven by clarabel's first move; returns the
/// total sweeps and the worst relative move difference to clarabel (every QP must be solved).
fn closed_loop(mut p: MpcProblem, samples: usize, settings: Settings) -> (usize, f64) {
    let mut solver = Cdal::new(&p, settings);
    let (mut sweeps, mut worst) = (0, 0.0f64);
    for k in 0..samples {
        let sol = solver.solve(&p).clone();
        assert_eq!(
            sol.status,
            SolveStatus::Solved,
            "sample {k}: {:?}",
            sol.info
        );
        let reference = clarabel(&p);
        worst = worst.max(rel_err(&sol.du, &reference.du));
        sweeps += sol.info.inner_iterations;
        p = next_sample(&p, &reference.du[..p.nu()]);
    }
    (sweeps, worst)
}

#[test]
fn dynamics_moves_cut_the_sweeps_on_afti16_and_keep_the_solution() {
    // The moves were made for the Nesterov multiplier step (the default); with Anderson
    // acceleration (`Settings::anderson()`) they cut the sweeps only 15 658 → 11 912.
    // Measured at the fixed ρ = 1 they were made for; with the automatic penalty (ρ ≈ 0.6
    // here) they cut the sweeps 121 365 → 46 443.
    let settings = |dynamics_moves| Settings {
        dynamics_moves,
        auto_rho: 0.0,
        rho: 1.0,
        ..Settings::default()
    };
    let (off, err_off) = closed_loop(afti16(10), 60, settings(false));
    let (on, err_on) = closed_loop(afti16(10), 60, settings(true));
    // Measured: 33 574 vs 175 918 sweeps over the 60 samples (set-point step and settling).
    assert!(3 * on < off, "sweeps with moves {on}, without {off}");
    assert!(err_on < 1e-3 && err_off < 1e-3, "{err_on:e} {err_off:e}");
}

#[test]
fn dynamics_moves_reach_clarabel_at_tight_tolerance() {
    let tight = Settings {
        dynamics_moves: true,
        eps_primal: 1e-9,
        eps_dual: 1e-9,
        max_iter: 200_000,
        ..Settings::default()
    };
    for p in [afti16(10), afti16(20), mass_spring_chain(3, 10, 3)] {
        let sol = Cdal::new(&p, tight).solve(&p).clone();
        assert_eq!(sol.status, SolveStatus::Solved, "{:?}", sol.info);
        let reference = clarabel(&p);
        let d = rel_err(&sol.du, &reference.du);
        assert!(d < 1e-6, "moves differ from clarabel by {d:e}");
    }
}

#[test]
fn dynamics_moves_respect_soft_output_pieces() {
    // The infeasible L1-QP of `mpc.md` §5.1 (α = 5 against |α| ≤ 0.5): relaxed, with the
    // moves clipped at the kinks of the soft penalty; the condensed active set is the referee.
    let mut p = afti16(10);
    p.x0 = vec![0.0, 5.0, 0.0, 0.0];
    p.soft = Some(SoftOutputs::uniform(2, 1e3, 1e-2));
    let settings = Settings {
        dynamics_moves: true,
        eps_primal: 1e-10,
        eps_dual: 1e-10,
        max_iter: 200_000,
        ..Settings::default()
    };
    let c = Cdal::new(&p, settings).solve(&p).clone();
    let a = CondensedSolver::new(&p, Default::default())
        .unwrap()
        .solve(&p)
        .clone();
    assert_eq!(c.status, SolveStatus::Relaxed, "{:?}", c.info);
    let d = rel_err(&c.du, &a.du);
    assert!(d < 1e-6, "CDAL vs condensed moves differ by {d:e}");
}

#[test]
fn cost_weighted_preconditioner_cuts_the_sweeps_at_heavy_output_weights() {
    // The harness's AFTI-16 weights (Wy = 100·I, WΔu = 0.1·I): the rows of the weighted outputs
    // get the larger penalty; measured median sweeps per QP 1 838 → 395 on its closed loop.
    let mut p = afti16(10);
    p.Wy = faer::Mat::from_fn(2, 2, |i, j| if i == j { 100.0 } else { 0.0 });
    let settings = |cost_weight| Settings {
        cost_weight,
        ..Settings::default()
    };
    let (plain, err_plain) = closed_loop(p.clone(), 25, settings(0.0));
    let (weighted, err_weighted) = closed_loop(p, 25, settings(1.0));
    assert!(
        2 * weighted < plain,
        "sweeps weighted {weighted}, plain {plain}"
    );
    assert!(err_plain < 1e-3 && err_weighted < 1e-3);
}
