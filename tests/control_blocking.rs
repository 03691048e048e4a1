//! Move blocking (`CONTROL Nc` < `PREDICTION`, `MpcProblem::control_horizon`): ΔU_t = 0 for
//! t ≥ Nc, "a shorter CONTROL horizon, holding the last move" (issue 9).
//!
//! Checks: on an unconstrained AFTI-16 problem the blocked moves equal the minimiser of the
//! cost over the first Nc moves, found from the forward-simulated cost alone (its exact
//! quadratic recovered by central differences, then a dense solve) — independent of condensing;
//! with bounds the condensed active set (equal bounds) and clarabel (equality rows) agree and
//! put exact zeros after Nc; in closed loop on the CSTR both solvers give the same loop, the
//! loop differs from the unblocked one, the dumped QP of a sample carries `control_horizon` and
//! re-solves (`gmpc qp`) to the applied move with zeros after Nc; CDAL (blocked moves as
//! coordinates fixed at 0) gives the active set's loop.

mod control_common;
use assert_cmd::Command;
use control_common::*;
use faer::prelude::Solve;
use gmpc_mpc::clarabel::ClarabelMpc;
use gmpc_mpc::condensed::CondensedSolver;
use gmpc_mpc::test_problems::afti16;
use gmpc_mpc::{MpcProblem, MpcSolver, SolveStatus};

/// The minimiser of `p.objective` over the first `nc` moves (later ones zero), from the
/// objective's exact quadratic: H by second and g by first central differences (exact for a
/// quadratic up to round-off), then H z = −g.
fn reduced_minimiser(p: &MpcProblem, nc: usize) -> Vec<f64> {
    let nu = p.nu();
    let n = nc * nu;
    let full = p.horizon * nu;
    let h = 1.0;
    let j = |z: &[f64]| {
        let mut du = vec![0.0; full];
        du[..n].copy_from_slice(z);
        p.objective(&du)
    };
    let zero = vec![0.0; n];
    let j0 = j(&zero);
    let at = |pairs: &[(usize, f64)]| {
        let mut z = zero.clone();
        for &(i, v) in pairs {
            z[i] += v;
        }
        j(&z)
    };
    let g: Vec<f64> = (0..n)
        .map(|i| (at(&[(i, h)]) - at(&[(i, -h)])) / (2.0 * h))
        .collect();
    let hess = faer::Mat::from_fn(n, n, |a, b| {
        if a == b {
            (at(&[(a, h)]) - 2.0 * j0 + at(&[(a, -h)])) / (h * h)
        } else {
            (at(&[(a, h), (b, h)]) - at(&[(a, h), (b, -h)]) - at(&[(a, -h), (b, h)])
                + at(&[(a, -h), (b, -h)]))
                / (4.0 * h * h)
        }
    });
    let rhs = faer::Mat::from_fn(n, 1, |i, _| -g[i]);
    let z = hess.partial_piv_lu().solve(&rhs);
    (0..n).map(|i| z[(i, 0)]).collect()
}

#[test]
fn unconstrained_blocked_moves_minimise_the_cost_over_the_free_moves() {
    let mut p = afti16(10);
    for v in [&mut p.du_min, &mut p.u_min, &mut p.y_min] {
        v.iter_mut().for_each(|x| *x = f64::NEG_INFINITY);
    }
    for v in [&mut p.du_max, &mut p.u_max, &mut p.y_max] {
        v.iter_mut().for_each(|x| *x = f64::INFINITY);
    }
    p.control_horizon = Some(3);
    p.validate().unwrap();
    let reference = reduced_minimiser(&p, 3);
    let mut condensed = CondensedSolver::new(&p, Default::default()).unwrap();
    let mut clarabel = ClarabelMpc::new(&p, Default::default());
    for (name, du) in [
        ("active set", condensed.solve(&p).du.clone()),
        ("clarabel", clarabel.solve(&p).du.clone()),
    ] {
        let scale = reference.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        let d = max_diff(&du[..6], &reference);
        assert!(d < 1e-6 * scale, "{name}: {du:?} vs {reference:?}");
        assert!(du[6..].iter().all(|v| v.abs() < 1e-9), "{name}: {du:?}");
    }
    // Blocking matters here: the unblocked first move differs.
    p.control_horizon = None;
    let free = CondensedSolver::new(&p, Default::default())
        .unwrap()
        .solve(&p)
        .du[0];
    assert!(
        (free - reference[0]).abs() > 1e-3,
        "{free} vs {}",
        reference[0]
    );
}

#[test]
fn bounded_blocked_problems_agree_across_solvers_with_exact_zeros() {
    // The reference AFTI-16 QP (mpc.md §2.3 check 1: inputs at their bounds, α bounded).
    for nc in [1, 2, 5] {
        let mut p = afti16(10);
        p.control_horizon = Some(nc);
        let a = CondensedSolver::new(&p, Default::default())
            .unwrap()
            .solve(&p)
            .clone();
        let b = ClarabelMpc::new(&p, Default::default()).solve(&p).clone();
        assert_eq!(a.status, SolveStatus::Solved, "nc = {nc}");
        assert_eq!(b.status, SolveStatus::Solved, "nc = {nc}");
        // Round-off only: a blocked move is held by its equal bounds (the dual active set
        // leaves one within 1e-9 of them alone) or by an equality row (clarabel).
        assert!(
            a.du[2 * nc..].iter().all(|v| v.abs() < 1e-12),
            "{nc}: {:?}",
            a.du
        );
        assert!(
            b.du[2 * nc..].iter().all(|v| v.abs() < 1e-9),
            "{nc}: {:?}",
            b.du
        );
        let d = max_diff(&a.du, &b.du);
        assert!(d < 1e-5, "nc = {nc}: {d}");
        assert!((a.objective - b.objective).abs() < 1e-6 * a.objective.abs().max(1.0));
    }
    // The problem file keeps the control horizon; an impossible one is refused.
    let mut p = afti16(10);
    p.control_horizon = Some(4);
    let text = gmpc_mpc::file::problem_to_json(&p).to_string();
    let q = gmpc_mpc::file::parse_problem(&text).unwrap();
    assert_eq!(q.control_horizon, Some(4));
    p.control_horizon = Some(11);
    assert!(
        p.validate()
            .unwrap_err()
            .to_string()
            .contains("control_horizon")
    );
}

fn cstr_blocked(solver: &str) -> String {
    with_options(
        &with_options(
            &cstr_short(),
            "PREDICTION 20 ;",
            "PREDICTION 20 ;  CONTROL 4 ;",
        ),
        "Solver := \"active_set\"",
        &format!("Solver := {solver}"),
    )
}

#[test]
fn the_blocked_cstr_loop_is_the_same_with_both_solvers_and_its_qp_replays() {
    let (ok, err, t, dir) = run(&cstr_blocked("\"active_set\""), None, &["--dump-qp", "30"]);
    assert!(ok, "{err}");
    assert!(!err.contains("W413"), "{err}");
    let (ok, err, c, _d) = run(
        &cstr_blocked("\"clarabel\" ; Tolerance := 1E-10"),
        None,
        &[],
    );
    assert!(ok, "{err}");
    let (ok, err, free, _f) = run(&cstr_short(), None, &[]);
    assert!(ok, "{err}");
    let tc = t.last_per_time("R1.Tc");
    let d = max_diff(&tc, &c.last_per_time("R1.Tc"));
    assert!(d < 1e-6, "{d}");
    let d = max_diff(&t.last_per_time("R1.T"), &c.last_per_time("R1.T"));
    assert!(d < 1e-6, "{d}");
    assert!(
        max_diff(&tc, &free.last_per_time("R1.Tc")) > 1e-3,
        "blocking changes the loop"
    );
    // Sample 30 (t = 1.5): the dumped QP has the control horizon, and re-solving it gives the
    // applied move, with zero moves after the fourth stage.
    let dumped = dir.path().join("qp_TempCtl_30.json");
    let text = std::fs::read_to_string(&dumped).unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(json["control_horizon"], 4);
    let times = t.col("time");
    let i = times.iter().position(|&x| (x - 1.5).abs() < 1e-9).unwrap();
    let applied = t.col("R1.Tc")[i + 1] - t.col("R1.Tc")[i];
    for solver in ["active-set", "clarabel"] {
        let q = Command::cargo_bin("gmpc")
            .unwrap()
            .args(["qp", "--solver", solver])
            .arg(&dumped)
            .output()
            .unwrap();
        assert!(q.status.success(), "{}", String::from_utf8_lossy(&q.stderr));
        let out: serde_json::Value = serde_json::from_slice(&q.stdout).unwrap();
        let du: Vec<f64> = out["du"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s[0].as_f64().unwrap())
            .collect();
        assert_eq!(du.len(), 20);
        assert!(
            (du[0] - applied).abs() < 1e-6,
            "{solver}: {} vs {applied}",
            du[0]
        );
        assert!(du[4..].iter().all(|v| v.abs() < 1e-9), "{solver}: {du:?}");
    }
}

#[test]
fn the_blocked_cstr_loop_with_cdal_is_the_active_sets() {
    let (ok, err, t, _dir) = run(&cstr_blocked("\"active_set\""), None, &[]);
    assert!(ok, "{err}");
    let (ok, err, c, _d) = run(&cstr_blocked("\"cdal\" ; Tolerance := 1E-9"), None, &[]);
    assert!(ok, "{err}");
    let d = max_diff(&t.last_per_time("R1.Tc"), &c.last_per_time("R1.Tc"));
    assert!(d < 1e-5, "Tc: {d}");
    let d = max_diff(&t.last_per_time("R1.T"), &c.last_per_time("R1.T"));
    assert!(d < 1e-5, "T: {d}");
}
