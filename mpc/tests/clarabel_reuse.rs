//! The clarabel reference path keeps one set-up solver per sparsity pattern and refreshes its
//! data in place (re-equilibrated as a fresh setup does): a closed loop must get exactly the
//! answers of a fresh setup per QP, set up only when the pattern changes, and agree with the
//! condensed active set (an independent solver) on the same QPs.

#![allow(non_snake_case)]

mod condensed_common;

use condensed_common::{INF, Rng, afti16, mass_spring, next_sample};
use gmpc_mpc::clarabel::{ClarabelMpc, ClarabelSettings};
use gmpc_mpc::condensed::{CondensedSolver, Settings};
use gmpc_mpc::{MpcProblem, MpcSolver, Solution, SolveStatus};

fn fresh(p: &MpcProblem) -> Solution {
    ClarabelMpc::new(p, ClarabelSettings::default())
        .solve(p)
        .clone()
}

/// The resident solver's answer is the fresh setup's, bit for bit (same data after the
/// re-equilibration, same interior-point iterates, same polish). Moves alone would not show a
/// difference of iterates (the polish often lands on the same point), the residuals do.
fn assert_same_as_fresh(reused: &Solution, p: &MpcProblem, what: &str) {
    let f = fresh(p);
    assert_eq!(reused.status, f.status, "{what}: status");
    assert_eq!(
        reused.info.iterations, f.info.iterations,
        "{what}: iterations"
    );
    // The interior-point residuals, untouched by the polish: the iterates themselves agree.
    assert_eq!(
        reused.info.primal_residual.to_bits(),
        f.info.primal_residual.to_bits(),
        "{what}: primal residual"
    );
    assert_eq!(
        reused.info.dual_residual.to_bits(),
        f.info.dual_residual.to_bits(),
        "{what}: dual residual"
    );
    for (k, (a, b)) in reused.du.iter().zip(&f.du).enumerate() {
        assert_eq!(
            a.to_bits(),
            b.to_bits(),
            "{what}: du[{k}] = {a:e} vs fresh {b:e}"
        );
    }
    assert_eq!(
        reused.objective.to_bits(),
        f.objective.to_bits(),
        "{what}: objective"
    );
}

/// Max |Δu − Δu_as| / max(1, ‖Δu_as‖∞) against the condensed active set (cold, exact optimum).
fn error_vs_active_set(sol: &Solution, p: &MpcProblem) -> f64 {
    let mut ours = CondensedSolver::new(p, Settings::default()).expect("valid problem");
    let a = ours.solve(p);
    assert_eq!(a.status, SolveStatus::Solved);
    let scale = a.du.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    sol.du
        .iter()
        .zip(&a.du)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

#[test]
fn a_linear_mpc_loop_sets_up_once_and_matches_fresh_setups() {
    // AFTI-16: reference step, then back to zero; the output and rate bounds become active.
    let mut p = afti16(10);
    let mut solver = ClarabelMpc::new(&p, ClarabelSettings::default());
    let mut worst = 0.0f64;
    for k in 0..40 {
        p.dr = if k < 20 {
            vec![0.0, 10.0]
        } else {
            vec![0.0; 2]
        };
        let sol = solver.solve(&p).clone();
        assert_eq!(sol.status, SolveStatus::Solved, "sample {k}");
        assert_same_as_fresh(&sol, &p, &format!("AFTI-16 sample {k}"));
        worst = worst.max(error_vs_active_set(&sol, &p));
        let nu = p.nu();
        next_sample(&mut p, &sol.du[..nu]);
    }
    assert_eq!(solver.setups(), 1, "the pattern never changed");
    assert!(worst < 1e-6, "moves vs the active set: {worst:e}");
}

#[test]
fn an_sl_mpc_loop_with_a_new_model_every_sample_sets_up_once() {
    let base = mass_spring(3, 8, 11);
    let mut p = base.clone();
    let mut solver = ClarabelMpc::new(&p, ClarabelSettings::default());
    let mut rng = Rng::new(3);
    let mut worst = 0.0f64;
    for k in 0..25 {
        // A new linearisation: every non-zero of (Ad, Bd, Cd) moves by up to 1e-2 relative.
        for m in [&mut p.Ad, &mut p.Bd, &mut p.Cd] {
            for i in 0..m.nrows() {
                for j in 0..m.ncols() {
                    m[(i, j)] *= 1.0 + rng.range(-1e-2, 1e-2);
                }
            }
        }
        if k % 5 == 0 {
            for v in &mut p.x0 {
                *v += rng.range(-0.1, 0.1);
            }
        }
        let sol = solver.solve(&p).clone();
        assert_eq!(sol.status, SolveStatus::Solved, "sample {k}");
        assert_same_as_fresh(&sol, &p, &format!("chain sample {k}"));
        worst = worst.max(error_vs_active_set(&sol, &p));
        let nu = p.nu();
        next_sample(&mut p, &sol.du[..nu]);
    }
    assert_eq!(solver.setups(), 1, "same sparsity every sample");
    assert!(worst < 1e-6, "moves vs the active set: {worst:e}");
}

#[test]
fn a_changed_pattern_sets_up_anew_and_still_matches() {
    let base = afti16(8);
    let mut solver = ClarabelMpc::new(&base, ClarabelSettings::default());
    let mut setups = Vec::new();
    // 0: base; 1: one output bound dropped (fewer rows); 2: base again; 3: an Ad entry exactly
    // zero (one triplet fewer); 4: a bound clarabel's presolve removes (1e30).
    for case in 0..5 {
        let mut p = base.clone();
        match case {
            1 => p.y_max[0] = INF,
            3 => {
                let (i, j) = (0..p.nx())
                    .flat_map(|i| (0..p.nx()).map(move |j| (i, j)))
                    .find(|&(i, j)| p.Ad[(i, j)] != 0.0)
                    .expect("a non-zero");
                p.Ad[(i, j)] = 0.0;
            }
            4 => p.y_max[1] = 1e30,
            _ => {}
        }
        let sol = solver.solve(&p).clone();
        assert_eq!(sol.status, SolveStatus::Solved, "case {case}");
        assert_same_as_fresh(&sol, &p, &format!("case {case}"));
        assert!(error_vs_active_set(&sol, &p) < 1e-6, "case {case}");
        setups.push(solver.setups());
    }
    assert_eq!(setups, [1, 2, 3, 4, 5], "every case changes the pattern");
    // Same problem twice in a row: no setup.
    let sol = solver.solve(&base).clone();
    let again = solver.solve(&base).clone();
    assert_eq!(solver.setups(), 6);
    assert_eq!(sol.du, again.du);
}

#[test]
fn soft_bounds_and_move_blocking_reuse_the_solver() {
    use gmpc_mpc::problem::SoftOutputs;
    let mut p = afti16(10);
    p.y_max = vec![0.3, 5.0];
    p.y_min = vec![-0.3, -5.0];
    // Output 0 soft (L1 1e3, quadratic 1), output 1 hard (no slack).
    p.soft = Some(SoftOutputs {
        l1: vec![1e3, 0.0],
        quadratic: vec![1.0, 0.0],
    });
    p.control_horizon = Some(4);
    let mut solver = ClarabelMpc::new(&p, ClarabelSettings::default());
    for k in 0..15 {
        p.dr = if k < 8 { vec![0.0, 10.0] } else { vec![0.0; 2] };
        let sol = solver.solve(&p).clone();
        assert!(
            matches!(sol.status, SolveStatus::Solved | SolveStatus::Relaxed),
            "sample {k}: {:?}",
            sol.status
        );
        assert_same_as_fresh(&sol, &p, &format!("soft/blocked sample {k}"));
        let nu = p.nu();
        next_sample(&mut p, &sol.du[..nu]);
    }
    assert_eq!(solver.setups(), 1);
}
