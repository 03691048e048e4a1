//! CDAL with move blocking (`MpcProblem::control_horizon`): the moves after the control
//! horizon are coordinates fixed at 0. Checked against clarabel (equality rows) and the
//! condensed active set (equal bounds), which implement blocking independently, on AFTI-16,
//! random systems and warm-started closed loops.

mod reference;
use gmpc_mpc::cdal::{Cdal, Settings};
use gmpc_mpc::clarabel::{ClarabelMpc, ClarabelSettings};
use gmpc_mpc::test_problems::*;
use gmpc_mpc::{MpcProblem, MpcSolver, Solution, SolveStatus};
use reference::{active_set, clarabel, rel_err};

fn tight() -> Settings {
    Settings {
        eps_primal: 1e-9,
        eps_dual: 1e-9,
        max_iter: 100_000,
        ..Settings::default()
    }
}

fn blocked(mut p: MpcProblem, nc: usize) -> MpcProblem {
    p.control_horizon = Some(nc);
    p.validate().unwrap();
    assert!(p.is_blocked());
    p
}

/// The moves after Nc are exactly 0, and CDAL, clarabel and the active set agree to 1e-6.
fn assert_blocked_agree(p: &MpcProblem, settings: Settings, what: &str) -> Solution {
    let nu = p.nu();
    let nc = p.free_moves();
    let c = Cdal::new(p, settings).solve(p).clone();
    let (r, a) = (clarabel(p), active_set(p));
    assert_eq!(c.status, SolveStatus::Solved, "{what}: cdal");
    assert_eq!(r.status, SolveStatus::Solved, "{what}: clarabel");
    assert_eq!(a.status, SolveStatus::Solved, "{what}: active set");
    assert!(
        c.du[nc * nu..].iter().all(|&d| d == 0.0),
        "{what}: cdal moves after Nc = {nc} not exactly 0: {:?}",
        &c.du[nc * nu..]
    );
    let e = rel_err(&c.du, &r.du);
    assert!(e <= 1e-6, "{what}: cdal vs clarabel {e:.2e}");
    let e = rel_err(&c.du, &a.du);
    assert!(e <= 1e-6, "{what}: cdal vs active set {e:.2e}");
    assert!(
        (c.objective - r.objective).abs() <= 1e-6 * (1.0 + r.objective.abs()),
        "{what}: objective {} vs {}",
        c.objective,
        r.objective
    );
    c
}

#[test]
fn blocked_afti16_agrees_with_clarabel_and_the_active_set() {
    for nc in [1, 3] {
        let what = format!("afti16 T=10 Nc={nc}");
        let p = blocked(afti16(10), nc);
        let c = assert_blocked_agree(&p, tight(), &what);
        // Blocking binds: the unblocked optimum differs.
        let free = clarabel(&afti16(10));
        assert!(
            rel_err(&c.du, &free.du) > 1e-3,
            "{what}: blocking not active"
        );
    }
}

#[test]
fn blocked_random_systems_agree_with_clarabel_and_the_active_set() {
    for seed in 0..4 {
        let radius = if seed % 2 == 0 { 0.9 } else { 1.1 };
        let p = random_system(
            3 + seed as usize,
            1 + seed as usize % 2,
            2,
            10,
            radius,
            seed,
        );
        let what = format!("random seed {seed}, radius {radius}, Nc = 4");
        assert_blocked_agree(&blocked(p, 4), tight(), &what);
    }
    // Output matrix that does not select states (the y-extended stage form), output bounds.
    let mut p = random_system(5, 2, 2, 10, 1.05, 42);
    p.y_min = vec![-0.8; 2];
    p.y_max = vec![0.8; 2];
    assert_blocked_agree(&blocked(p, 3), tight(), "random extended outputs Nc = 3");
}

/// A warm-started blocked closed loop: every sample CDAL reports solved agrees with clarabel;
/// a sample it does not solve is reported as `MaxIterations`, never as a wrong "solved".
fn closed_loop(mut p: MpcProblem, settings: Settings, samples: usize) -> (f64, Vec<usize>) {
    let nu = p.nu();
    let nc = p.free_moves();
    let mut solver = Cdal::new(&p, settings);
    let mut reference = ClarabelMpc::new(&p, ClarabelSettings::default());
    let (mut worst, mut unsolved) = (0.0f64, Vec::new());
    for k in 0..samples {
        if k == samples / 2 {
            p.dr.iter_mut().for_each(|d| *d = 0.0);
        }
        let sol = solver.solve(&p).clone();
        let r = reference.solve(&p);
        assert_eq!(r.status, SolveStatus::Solved, "sample {k}: clarabel");
        assert!(sol.du[nc * nu..].iter().all(|&d| d == 0.0), "sample {k}");
        if sol.status == SolveStatus::Solved {
            worst = worst.max(rel_err(&sol.du[..nu], &r.du[..nu]));
        } else {
            assert_eq!(sol.status, SolveStatus::MaxIterations, "sample {k}");
            unsolved.push(k);
        }
        p = next_sample(&p, &sol.du[..nu]);
    }
    (worst, unsolved)
}

#[test]
fn blocked_random_closed_loop_matches_clarabel() {
    let mut p = random_system(4, 2, 2, 10, 0.9, 7);
    p.dr = vec![0.5, -0.3];
    let (worst, unsolved) = closed_loop(blocked(p, 3), tight(), 40);
    assert!(worst <= 1e-6, "max relative first-move error {worst:.2e}");
    assert!(unsolved.is_empty(), "unsolved samples {unsolved:?}");
}

/// AFTI-16 with Nc = 3 in closed loop: while the pitch set-point step is on (samples 1–9 of
/// 20) CDAL does not reach 1e-8 in 1e5 iterations at any ρ in {0.1, 0.3, 1, 3, 10} (the
/// dynamics residual freezes near 1e-5 with the attack-angle input held at its bound); it
/// says so (`MaxIterations`) and every sample it solves agrees with clarabel. Pins that limit.
#[test]
fn blocked_afti16_closed_loop_reports_what_it_does_not_solve() {
    let settings = Settings {
        eps_primal: 1e-8,
        eps_dual: 1e-8,
        ..tight()
    };
    let (worst, unsolved) = closed_loop(blocked(afti16(10), 3), settings, 20);
    assert!(worst <= 1e-6, "max relative first-move error {worst:.2e}");
    assert!(
        unsolved.iter().all(|&k| k < 10),
        "unsolved samples {unsolved:?}"
    );
    assert!(unsolved.len() <= 9, "unsolved samples {unsolved:?}");
}
