//! The condensed MPC path end to end: condensing against a naive construction, the published
//! AFTI-16 check values (`mpc.md` §2.3), the unconstrained solution against −Hc⁻¹hc, the
//! closed loop with and without warm start, SL-MPC-style model changes, infeasibility and bad
//! input.

// Reference code indexes matrices explicitly: clearer than iterator chains here.
#![allow(clippy::needless_range_loop)]

mod condensed_common;

use condensed_common::*;
use gmpc_mpc::condensed::{ActiveSetSettings, CondensedQp, CondensedSolver, Settings};
use gmpc_mpc::{MpcError, MpcProblem, MpcSolver, SolveStatus};

fn assert_close(a: f64, b: f64, rel: f64, what: &str) {
    assert!(
        (a - b).abs() <= rel * (1.0 + b.abs()),
        "{what}: {a} vs {b} (diff {:e})",
        (a - b).abs()
    );
}

fn check_against_naive(p: &MpcProblem) {
    let mut qp = CondensedQp::new(p);
    assert!(qp.fits(p));
    assert!(qp.update(p), "first update builds the matrices");
    let (h, g, gamma, free) = naive_condense(p);
    let (n, nu, ny, t) = (qp.n, p.nu(), p.ny(), p.horizon);
    let hscale = h.iter().flatten().fold(0.0, |m: f64, v| m.max(v.abs()));
    for i in 0..n {
        for j in 0..n {
            assert!(
                (qp.h[j * n + i] - h[i][j]).abs() <= 1e-10 * hscale,
                "Hc[{i},{j}] {} vs {}",
                qp.h[j * n + i],
                h[i][j]
            );
        }
        assert_close(qp.g[i], g[i], 1e-10 * hscale.max(1.0), "hc");
    }
    // Output rows = Γ, and their bounds are the output bounds minus the free response.
    for s in 0..t {
        for r in 0..ny {
            let row = t * nu + s * ny + r;
            for j in 0..n {
                assert_close(qp.a[row * n + j], gamma[s * ny + r][j], 1e-12, "Γ");
            }
            assert_close(qp.lba[row], p.y_min[r] - free[s * ny + r], 1e-12, "lbA");
            assert_close(qp.uba[row], p.y_max[r] - free[s * ny + r], 1e-12, "ubA");
        }
    }
    // ½z'Hz + h'z + c is the MPC cost of the crate's own simulation-based objective.
    let mut rng = Rng::new(9);
    for _ in 0..5 {
        let z: Vec<f64> = (0..n).map(|_| rng.range(-1.0, 1.0)).collect();
        let j = p.objective(&z);
        assert_close(qp.objective(&z), j, 1e-10, "objective");
        assert_close(qp.cost(p, &z), j, 1e-12, "simulated cost");
        // Cumulative-input rows against simulation of δU.
        for s in 0..t {
            for c in 0..nu {
                let row = s * nu + c;
                let lz: f64 = (0..n).map(|k| qp.a[row * n + k] * z[k]).sum();
                let du_sum: f64 = (0..=s).map(|k| z[k * nu + c]).sum();
                assert_close(lz, du_sum, 1e-12, "L z");
            }
        }
    }
    // Same model: vectors only.
    assert!(
        !qp.update(p),
        "unchanged model must not rebuild the matrices"
    );
}

#[test]
fn condensing_matches_naive_unit_move_simulation() {
    check_against_naive(&afti16(10));
    check_against_naive(&mass_spring(3, 6, 1));
    for seed in 0..6 {
        let (nx, nu, ny) = (1 + seed % 4, 1 + seed % 3, 1 + (seed + 1) % 3);
        check_against_naive(&random_problem(nx, nu, ny, 3 + seed, seed as u64));
    }
}

fn solve_first_move(p: &MpcProblem) -> (SolveStatus, Vec<f64>, CondensedSolver) {
    let mut solver = CondensedSolver::new(p, Settings::default()).expect("valid problem");
    let sol = solver.solve(p);
    let (status, du0) = (sol.status, sol.first_move(p.nu()).to_vec());
    (status, du0, solver)
}

#[test]
fn afti16_published_constrained_first_moves() {
    for (t, expected) in [(10, [-19.130074, 25.0]), (20, [-19.959325, 25.0])] {
        let p = afti16(t);
        let (status, du0, solver) = solve_first_move(&p);
        assert_eq!(status, SolveStatus::Solved, "T = {t}");
        for (a, b) in du0.iter().zip(expected) {
            assert!(
                (a - b).abs() < 2e-6,
                "T = {t}: Δu0 = {du0:?}, published {expected:?}"
            );
        }
        let sol_iters = solver.active_set().iterations();
        assert!(sol_iters > 0 && solver.active_set().dual_residual() < 1e-6);
        if t == 10 {
            // DAQP reports 18 active constraints at the optimum (mpc.md §2.3).
            assert_eq!(solver.active_set().working_set_size(), 18);
        }
    }
}

#[test]
fn afti16_published_unconstrained_first_moves_equal_the_newton_step() {
    for (t, expected) in [(10, [-41.814373, 39.379900]), (20, [-42.200755, 39.781058])] {
        let p = afti16_unconstrained(t);
        let (status, du0, solver) = solve_first_move(&p);
        assert_eq!(status, SolveStatus::Solved);
        for (a, b) in du0.iter().zip(expected) {
            assert!(
                (a - b).abs() < 2e-6,
                "T = {t}: Δu0 = {du0:?}, published {expected:?}"
            );
        }
        // −Hc⁻¹hc from the naive condensing, by an independent dense solve.
        let (h, g, _, _) = naive_condense(&p);
        let newton = solve_dense(&h, &g.iter().map(|v| -v).collect::<Vec<_>>());
        let du = &solver.active_set().x();
        for (a, b) in du.iter().zip(&newton) {
            assert_close(*a, *b, 1e-7, "−Hc⁻¹hc");
        }
    }
}

/// AFTI-16, T = 10, r = (0, 10) for 50 samples then (0, 0) for 50 (mpc.md §2.3 check 4).
fn closed_loop(settings: Settings) -> (Vec<Vec<f64>>, usize, Vec<f64>) {
    let mut p = afti16(10);
    let mut solver = CondensedSolver::new(&p, settings).expect("valid");
    let mut moves = Vec::new();
    let mut iterations = 0;
    for k in 0..100 {
        p.dr = if k < 50 {
            vec![0.0, 10.0]
        } else {
            vec![0.0, 0.0]
        };
        let sol = solver.solve(&p);
        assert_eq!(sol.status, SolveStatus::Solved, "sample {k}");
        iterations += sol.info.iterations;
        let du0 = sol.first_move(2).to_vec();
        next_sample(&mut p, &du0);
        moves.push(du0);
    }
    let y = vec![p.x0[1], p.x0[3]];
    (moves, iterations, y)
}

#[test]
fn afti16_closed_loop_warm_start_reduces_iterations() {
    let (warm_moves, warm_iters, y_end) = closed_loop(Settings::default());
    let (cold_moves, cold_iters, _) = closed_loop(Settings {
        cold_start: true,
        ..Default::default()
    });
    for (k, (a, b)) in warm_moves.iter().zip(&cold_moves).enumerate() {
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() <= 1e-7 * (1.0 + y.abs()), "sample {k}");
        }
    }
    assert!(
        3 * warm_iters < cold_iters,
        "warm {warm_iters} vs cold {cold_iters} working-set changes"
    );
    // The published closed-loop end point is y ≈ (−0.003, 0.002) (mpc.md §2.3 check 4).
    assert!(
        (y_end[0] + 0.003).abs() < 5e-4 && (y_end[1] - 0.002).abs() < 5e-4,
        "final y {y_end:?}"
    );
}

#[test]
fn changing_model_every_sample_refactorises_and_matches_cold_solves() {
    // SL-MPC-like: the model is perturbed each sample; the warm solver refactorises and re-adds
    // its working set, the cold one starts from scratch; both must agree.
    let base = random_problem(4, 2, 2, 8, 11);
    let mut warm = CondensedSolver::new(&base, Settings::default()).unwrap();
    let mut rng = Rng::new(3);
    let mut p = base.clone();
    for k in 0..15 {
        for i in 0..4 {
            for j in 0..4 {
                p.Ad[(i, j)] = base.Ad[(i, j)] * (1.0 + 0.05 * rng.range(-1.0, 1.0));
            }
        }
        let mut cold = CondensedSolver::new(&p, Settings::default()).unwrap();
        let a = warm.solve(&p).clone();
        let b = cold.solve(&p);
        assert_eq!(a.status, SolveStatus::Solved, "sample {k}");
        assert_eq!(b.status, SolveStatus::Solved);
        for (x, y) in a.du.iter().zip(&b.du) {
            assert!((x - y).abs() <= 1e-8 * (1.0 + y.abs()), "sample {k}");
        }
        assert_close(a.objective, p.objective(&a.du), 1e-10, "objective");
        let du0 = a.du[..2].to_vec();
        next_sample(&mut p, &du0);
    }
}

#[test]
fn infeasible_output_bounds_are_reported_and_moves_stay_in_input_bounds() {
    let mut p = afti16(10);
    // α must reach at least 5° at every stage, with |Δu| ≤ 0.1 and |u| ≤ 0.5: impossible.
    p.y_min = vec![5.0, -100.0];
    p.y_max = vec![6.0, 100.0];
    p.du_min = vec![-0.1; 2];
    p.du_max = vec![0.1; 2];
    p.u_min = vec![-0.5; 2];
    p.u_max = vec![0.5; 2];
    let mut solver = CondensedSolver::new(&p, Settings::default()).unwrap();
    let sol = solver.solve(&p);
    assert_eq!(sol.status, SolveStatus::Infeasible);
    let mut u = p.u_prev.clone();
    for t in 0..p.horizon {
        for c in 0..2 {
            let du = sol.du[t * 2 + c];
            assert!((-0.1..=0.1).contains(&du));
            u[c] += du;
            assert!((-0.5 - 1e-12..=0.5 + 1e-12).contains(&u[c]));
        }
    }
}

#[test]
fn iteration_budget_is_a_status_and_the_moves_respect_the_input_bounds() {
    let p = afti16(20);
    let settings = Settings {
        active_set: ActiveSetSettings {
            max_iterations: 3,
            ..Default::default()
        },
        ..Default::default()
    };
    let mut solver = CondensedSolver::new(&p, settings).unwrap();
    let sol = solver.solve(&p);
    assert_eq!(sol.status, SolveStatus::MaxIterations);
    let mut u = [0.0; 2];
    for t in 0..p.horizon {
        for c in 0..2 {
            u[c] += sol.du[t * 2 + c];
            assert!(u[c].abs() <= 25.0 + 1e-9, "u = {u:?} at stage {t}");
        }
    }
}

#[test]
fn bad_input_is_an_error_or_a_status_never_a_panic() {
    let mut p = afti16(5);
    p.u_min[0] = 30.0;
    assert!(matches!(
        CondensedSolver::new(&p, Settings::default()),
        Err(MpcError::BoundOrder { field: "u", .. })
    ));
    let good = afti16(5);
    let mut solver = CondensedSolver::new(&good, Settings::default()).unwrap();
    let other = afti16(6);
    assert_eq!(solver.solve(&other).status, SolveStatus::NumericalError);
    // The workspace still works afterwards.
    assert_eq!(solver.solve(&good).status, SolveStatus::Solved);
}
