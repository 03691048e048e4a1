//! Soft output bounds (exact ℓ1 slacks) on the condensed active set, CDAL and the clarabel
//! reference: the infeasible AFTI-16 L1-QP of `mpc.md` §5.1 is `Infeasible` hard and `Relaxed`
//! soft with the solvers agreeing on the moves, and softening leaves feasible problems unchanged.

// Index loops mirror the model recursion.
#![allow(clippy::needless_range_loop)]

use gmpc_mpc::cdal::{Cdal, Settings as CdalSettings};
use gmpc_mpc::clarabel::{ClarabelMpc, ClarabelSettings};
use gmpc_mpc::condensed::{CondensedSolver, Settings};
use gmpc_mpc::problem::SoftOutputs;
use gmpc_mpc::test_problems::{afti16, double_integrator};
use gmpc_mpc::{MpcError, MpcProblem, MpcSolver, Solution, SolveStatus};

fn condensed(p: &MpcProblem) -> Solution {
    CondensedSolver::new(p, Settings::default())
        .unwrap()
        .solve(p)
        .clone()
}

fn clarabel(p: &MpcProblem) -> Solution {
    ClarabelMpc::new(p, ClarabelSettings::default())
        .solve(p)
        .clone()
}

/// Largest difference relative to the largest move (the 1e-6 relative agreement).
fn rel_diff(a: &[f64], b: &[f64]) -> f64 {
    let scale = a.iter().fold(1e-12f64, |m, v| m.max(v.abs()));
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

/// The L1-QP of mpc.md §5.1: AFTI-16 started at x0 = (0, 5, 0, 0), α ∈ [−0.5, 0.5].
fn l1_qp(horizon: usize) -> MpcProblem {
    let mut p = afti16(horizon);
    p.x0 = vec![0.0, 5.0, 0.0, 0.0];
    p
}

/// Largest violation of the output bounds by the outputs that `du` predicts.
fn max_output_violation(p: &MpcProblem, du: &[f64]) -> f64 {
    let (nx, nu, ny) = (p.nx(), p.nu(), p.ny());
    let (mut x, mut u) = (p.x0.clone(), p.u_prev.clone());
    let mut worst = 0.0f64;
    for t in 0..p.horizon {
        for j in 0..nu {
            u[j] += du[t * nu + j];
        }
        x = (0..nx)
            .map(|i| {
                p.e[i]
                    + (0..nx).map(|k| p.Ad[(i, k)] * x[k]).sum::<f64>()
                    + (0..nu).map(|k| p.Bd[(i, k)] * u[k]).sum::<f64>()
            })
            .collect();
        for r in 0..ny {
            let y: f64 = (0..nx).map(|k| p.Cd[(r, k)] * x[k]).sum();
            worst = worst.max(y - p.y_max[r]).max(p.y_min[r] - y);
        }
    }
    worst
}

#[test]
fn infeasible_hard_problem_is_relaxed_when_soft() {
    let hard = l1_qp(10);
    assert_eq!(condensed(&hard).status, SolveStatus::Infeasible);
    assert_eq!(clarabel(&hard).status, SolveStatus::Infeasible);

    let mut soft = hard.clone();
    soft.soft = Some(SoftOutputs::uniform(2, 1e3, 1e-2));
    let a = condensed(&soft);
    let b = clarabel(&soft);
    assert_eq!(a.status, SolveStatus::Relaxed);
    assert_eq!(b.status, SolveStatus::Relaxed);
    let d = rel_diff(&b.du, &a.du);
    assert!(
        d < 1e-6,
        "condensed vs clarabel moves differ by {d:e} (relative)"
    );
    // The reported violation is the true one of the predicted outputs, and it is positive.
    let v = max_output_violation(&soft, &a.du);
    assert!(
        v > 1e-3,
        "a relaxed solution violates a hard bound (found {v})"
    );
    for s in [&a, &b] {
        let reported = s.info.output_violation;
        assert!(
            (reported - v).abs() <= 1e-6 * (1.0 + v),
            "reported violation {reported} vs simulated {v}"
        );
    }
    // The moves respect the (hard) input bounds.
    let mut u = soft.u_prev.clone();
    for t in 0..soft.horizon {
        for j in 0..2 {
            u[j] += a.du[t * 2 + j];
            assert!(u[j].abs() <= 25.0 + 1e-9);
        }
    }
}

#[test]
fn exact_penalty_leaves_feasible_problems_unchanged() {
    let mut cases = vec![afti16(10), double_integrator(20)];
    // (double_integrator: its long active output bound, see clarabel.rs's polish note.)
    // A feasible AFTI-16 start with the α bound active along the horizon.
    let mut active = afti16(10);
    active.x0 = vec![0.0, 0.4, 0.0, 0.0];
    cases.push(active);
    for hard in cases {
        let h = condensed(&hard);
        assert_eq!(h.status, SolveStatus::Solved);
        // An output bound is active in the hard solution (else exactness is not tested).
        let v = max_output_violation(&hard, &h.du);
        assert!(v.abs() < 1e-6, "no active output bound: {v}");
        let mut soft = hard.clone();
        soft.soft = Some(SoftOutputs::uniform(hard.ny(), 1e5, 1e-2));
        for s in [condensed(&soft), clarabel(&soft)] {
            assert_eq!(s.status, SolveStatus::Solved);
            assert!(s.info.output_violation <= 1e-8);
            let d = rel_diff(&h.du, &s.du);
            assert!(d < 1e-6, "soft vs hard moves differ by {d:e} (relative)");
        }
    }
}

#[test]
fn a_small_l1_weight_trades_violation_for_tracking() {
    // Below the largest multiplier, the penalty is no longer exact: the optimum violates a
    // bound of the feasible problem, and both solvers agree on that relaxed optimum.
    let mut p = afti16(10);
    p.soft = Some(SoftOutputs::uniform(2, 1e-3, 1e-3));
    let a = condensed(&p);
    let b = clarabel(&p);
    assert_eq!(a.status, SolveStatus::Relaxed);
    assert_eq!(b.status, SolveStatus::Relaxed);
    assert!(rel_diff(&b.du, &a.du) < 1e-6);
    assert!(a.objective < condensed(&afti16(10)).objective);
}

#[test]
fn softened_only_outputs_get_slacks() {
    // Only output 0 (α) is soft; output 1 keeps its (inactive) hard bound.
    let mut p = l1_qp(10);
    p.soft = Some(SoftOutputs {
        l1: vec![1e3, 0.0],
        quadratic: vec![1e-2, 0.0],
    });
    let a = condensed(&p);
    let b = clarabel(&p);
    assert_eq!(a.status, SolveStatus::Relaxed);
    assert!(rel_diff(&b.du, &a.du) < 1e-6);
}

#[test]
fn validate_checks_the_softening() {
    let mut p = afti16(5);
    p.soft = Some(SoftOutputs::uniform(3, 1.0, 1.0));
    assert!(matches!(
        p.validate(),
        Err(MpcError::Dimension {
            field: "soft.l1",
            ..
        })
    ));
    p.soft = Some(SoftOutputs::uniform(2, f64::NAN, 1.0));
    assert!(matches!(
        p.validate(),
        Err(MpcError::NonFinite {
            field: "soft.l1",
            ..
        })
    ));
    p.soft = Some(SoftOutputs::uniform(2, 1.0, -1.0));
    assert!(
        p.validate()
            .unwrap_err()
            .to_string()
            .contains("soft.quadratic")
    );
    p.soft = Some(SoftOutputs::uniform(2, 1.0, 0.0));
    assert!(
        p.validate()
            .unwrap_err()
            .to_string()
            .contains("must be positive")
    );
    p.soft = Some(SoftOutputs::uniform(2, 0.0, 0.0));
    assert!(p.validate().is_ok());
}

#[test]
fn condensed_workspace_rejects_a_different_softening() {
    let hard = afti16(5);
    let mut soft = hard.clone();
    soft.soft = Some(SoftOutputs::uniform(2, 1e3, 1e-2));
    let mut s = CondensedSolver::new(&hard, Settings::default()).unwrap();
    assert_eq!(s.solve(&soft).status, SolveStatus::NumericalError);
    let mut s = CondensedSolver::new(&soft, Settings::default()).unwrap();
    assert_eq!(s.solve(&hard).status, SolveStatus::NumericalError);
    assert_eq!(s.solve(&soft).status, SolveStatus::Solved);
}

/// CDAL at tight tolerances (its default 1e-6 is a closed-loop setting, not a referee's).
fn cdal(p: &MpcProblem) -> Solution {
    let settings = CdalSettings {
        eps_primal: 1e-10,
        eps_dual: 1e-10,
        max_iter: 200_000,
        ..CdalSettings::default()
    };
    Cdal::new(p, settings).solve(p).clone()
}

#[test]
fn cdal_relaxes_the_infeasible_problem_like_the_other_solvers() {
    let mut p = l1_qp(10);
    assert_eq!(cdal(&p).status, SolveStatus::Infeasible);
    p.soft = Some(SoftOutputs::uniform(2, 1e3, 1e-2));
    let c = cdal(&p);
    let a = condensed(&p);
    assert_eq!(c.status, SolveStatus::Relaxed, "{:?}", c.info);
    let d = rel_diff(&a.du, &c.du);
    assert!(
        d < 1e-6,
        "CDAL vs condensed moves differ by {d:e} (relative)"
    );
    let v = (c.info.output_violation - a.info.output_violation).abs();
    assert!(
        v < 1e-6 * (1.0 + a.info.output_violation),
        "violation differs by {v}"
    );
}

#[test]
fn cdal_exact_penalty_leaves_a_feasible_problem_unchanged() {
    let hard = afti16(10);
    let mut soft = hard.clone();
    soft.soft = Some(SoftOutputs::uniform(2, 1e5, 1e-2));
    let (h, s) = (condensed(&hard), cdal(&soft));
    assert_eq!(s.status, SolveStatus::Solved, "{:?}", s.info);
    let d = rel_diff(&h.du, &s.du);
    assert!(
        d < 1e-6,
        "CDAL soft vs hard moves differ by {d:e} (relative)"
    );
    // At the default (closed-loop) tolerance the ℓ1 kink keeps an active output exactly on its
    // bound, so a feasible problem is not reported as relaxed.
    let s = Cdal::new(&soft, CdalSettings::default())
        .solve(&soft)
        .clone();
    assert_eq!(s.status, SolveStatus::Solved, "{:?}", s.info);
}

#[test]
fn cdal_soft_bounds_on_extended_outputs() {
    // A non-selecting Cd (outputs extend the stage state) with the α bound infeasible.
    let mut p = l1_qp(10);
    for j in 0..4 {
        p.Cd[(0, j)] = [0.1, 1.0, 0.0, 0.05][j];
    }
    p.soft = Some(SoftOutputs::uniform(2, 1e3, 1e-2));
    let (a, c) = (condensed(&p), cdal(&p));
    assert_eq!(a.status, SolveStatus::Relaxed);
    assert_eq!(c.status, SolveStatus::Relaxed, "{:?}", c.info);
    let d = rel_diff(&a.du, &c.du);
    assert!(
        d < 1e-6,
        "CDAL vs condensed moves differ by {d:e} (relative)"
    );
    assert!(rel_diff(&a.du, &clarabel(&p).du) < 1e-6);
}
