//! Anderson-accelerated CDAL (`Settings::anderson()`) against independent
//! references: clarabel on seeded random feasible QPs (stable and unstable plants, state and
//! output-extended stage forms), the infeasibility verdicts of the unaccelerated path, the
//! safeguard at work on AFTI-16, and the sweep count against the Nesterov multiplier step.

mod reference;
use gmpc_mpc::cdal::{Cdal, Settings};
use gmpc_mpc::test_problems::{afti16, double_integrator, next_sample, random_system};
use gmpc_mpc::{MpcProblem, MpcSolver, SolveStatus};
use reference::{clarabel, rel_err};

fn tight(anderson_memory: usize) -> Settings {
    Settings {
        eps_primal: 1e-9,
        eps_dual: 1e-9,
        max_iter: 100_000,
        anderson_memory,
        ..Settings::anderson()
    }
}

/// The Nesterov multiplier step of the unaccelerated CDAL (the default).
fn nesterov() -> Settings {
    Settings::default()
}

/// Seeded random QPs with random initial states and set-points, so that input, rate and
/// output bounds are active in varied combinations.
fn random_feasible(seed: u64) -> MpcProblem {
    let nx = 2 + (seed % 4) as usize;
    let nu = 1 + (seed % 2) as usize;
    let radius = [0.8, 0.97, 1.1, 1.25][(seed % 4) as usize];
    let mut p = random_system(nx, nu, 2, 6 + (seed % 7) as usize, radius, 1000 + seed);
    let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut uniform = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    for x in &mut p.x0 {
        *x = 0.5 * uniform();
    }
    for r in &mut p.dr {
        *r = 2.0 * uniform();
    }
    if seed.is_multiple_of(3) {
        p.y_min = vec![-1.5; 2];
        p.y_max = vec![1.5; 2];
    }
    p
}

#[test]
fn accelerated_cdal_equals_clarabel_on_random_feasible_qps() {
    let (mut compared, mut extrapolated) = (0, 0);
    for seed in 0..24 {
        let p = random_feasible(seed);
        p.validate().unwrap();
        let reference = clarabel(&p);
        if reference.status != SolveStatus::Solved {
            // Output bounds the random start cannot meet: not a feasible QP.
            continue;
        }
        let mut solver = Cdal::new(&p, tight(20));
        let sol = solver.solve(&p).clone();
        assert_eq!(
            sol.status,
            SolveStatus::Solved,
            "seed {seed}: {:?}",
            sol.info
        );
        let e = rel_err(&sol.du, &reference.du);
        // clarabel's own accuracy at its default tolerances (1e-8) bounds the agreement.
        assert!(e <= 1e-6, "seed {seed}: CDAL vs clarabel {e:.2e}");
        compared += 1;
        extrapolated += solver.anderson_counts().0;
    }
    assert!(compared >= 18, "only {compared} feasible QPs");
    assert!(extrapolated > 0, "Anderson never extrapolated");
}

#[test]
fn infeasibility_verdicts_are_those_of_the_unaccelerated_path() {
    // No move allowed and the free response leaves the output band; and AFTI-16 with rate
    // bounds too tight for its initial attack angle.
    let mut a = double_integrator(10);
    a.x0 = vec![0.5, 1.0];
    a.du_min = vec![0.0];
    a.du_max = vec![0.0];
    a.y_max = vec![0.6];
    let mut b = afti16(10);
    b.x0 = vec![0.0, 3.0, 0.0, 0.0];
    b.du_min = vec![-0.1; 2];
    b.du_max = vec![0.1; 2];
    for (p, what) in [(a, "double integrator"), (b, "afti16")] {
        p.validate().unwrap();
        assert_eq!(clarabel(&p).status, SolveStatus::Infeasible, "{what}");
        for settings in [Settings::anderson(), nesterov()] {
            let sol = Cdal::new(&p, settings).solve(&p).clone();
            assert_eq!(sol.status, SolveStatus::Infeasible, "{what}: {settings:?}");
            assert!(sol.du.iter().all(|&v| v == 0.0), "{what}: moves applied");
        }
    }
    // A feasible neighbour (looser rate bounds) is solved, not flagged.
    let mut p = afti16(10);
    p.x0 = vec![0.0, 0.3, 0.0, 0.0];
    let sol = Cdal::new(&p, Settings::anderson()).solve(&p).clone();
    assert_eq!(sol.status, SolveStatus::Solved);
}

#[test]
fn the_safeguard_rejects_extrapolations_and_the_solution_holds() {
    // With the strict safeguard (the residual may not grow at all) the set-point step of
    // AFTI-16 has extrapolations that would raise the fixed-point residual: they are
    // rejected (the plain step taken instead) and the solve still reaches clarabel.
    let mut p = afti16(10);
    p.dr = vec![0.0, 10.0];
    let settings = Settings {
        anderson_safeguard: 1.0,
        ..tight(20)
    };
    let mut solver = Cdal::new(&p, settings);
    let sol = solver.solve(&p).clone();
    let (extrapolated, rejected) = solver.anderson_counts();
    assert!(
        rejected > 0,
        "no extrapolation rejected ({extrapolated} made)"
    );
    assert!(
        extrapolated > rejected,
        "{extrapolated} made, {rejected} rejected"
    );
    assert_eq!(sol.status, SolveStatus::Solved, "{:?}", sol.info);
    let e = rel_err(&sol.du, &clarabel(&p).du);
    assert!(e <= 1e-6, "CDAL vs clarabel {e:.2e}");
    p = next_sample(&p, &sol.du[..2]);
    // A safeguard of 0 rejects every extrapolation: plain fixed-point iteration, still correct.
    let settings = Settings {
        anderson_safeguard: 0.0,
        ..tight(20)
    };
    let mut solver = Cdal::new(&p, settings);
    let sol = solver.solve(&p).clone();
    let (extrapolated, rejected) = solver.anderson_counts();
    assert!(
        rejected > 0 && rejected + 1 >= extrapolated,
        "{extrapolated} / {rejected}"
    );
    assert_eq!(sol.status, SolveStatus::Solved, "{:?}", sol.info);
    let e = rel_err(&sol.du, &clarabel(&p).du);
    assert!(e <= 1e-6, "plain iteration vs clarabel {e:.2e}");
}

#[test]
fn anderson_cuts_the_sweeps_of_the_afti16_closed_loop() {
    // 40 samples: the set-point step (0, 10) and its settling, warm-started, driven by
    // clarabel's first move so both solvers see the same QPs.
    let run = |settings: Settings| {
        let mut p = afti16(10);
        let mut solver = Cdal::new(&p, settings);
        let (mut sweeps, mut worst) = (0, 0.0f64);
        for k in 0..40 {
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
            p = next_sample(&p, &reference.du[..2]);
        }
        (sweeps, worst)
    };
    let (plain, err_plain) = run(nesterov());
    let (accelerated, err_accelerated) = run(Settings::anderson());
    // Measured (ε = 1e-6): 118 496 sweeps with the Nesterov step, 12 228 with Anderson.
    assert!(
        4 * accelerated < plain,
        "Anderson {accelerated} sweeps, Nesterov {plain}"
    );
    assert!(err_plain < 1e-3 && err_accelerated < 1e-3);
}
