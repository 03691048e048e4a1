//! Closed-loop CONTROLLER runs through `gmpc simulate`: the first AFTI-16 move against the
//! published reference QP, SL-MPC = linear MPC on a linear plant, the three QP solvers giving
//! the same closed loop, the CSTR's first move against a QP built independently from
//! finite-difference matrices of a hand-written model and solved by clarabel, and bad input.

mod control_common;
use assert_cmd::Command;
use control_common::*;

#[test]
fn afti16_first_move_is_the_reference_qp_solution() {
    // mpc.md §2.3 check 1: Δu₀* = (−19.130074, 25.000000), agreed by OSQP and DAQP.
    let (ok, err, t, _d) = run(&example("afti16.gpm"), None, &[]);
    assert!(ok, "{err}");
    let (u1, u2) = (t.col("P.u1"), t.col("P.u2"));
    // Row 0 is the initial point, row 1 the same instant after the first move.
    assert!((u1[1] + 19.130074).abs() < 1e-5, "{}", u1[1]);
    assert!((u2[1] - 25.0).abs() < 1e-6, "{}", u2[1]);
    // The pitch is tracked and the attack-angle bound holds at the reported points.
    let theta = t.col("P.theta");
    let alpha = t.col("P.alpha");
    let times = t.col("time");
    let at_2_5 = times.iter().position(|&x| (x - 2.5).abs() < 1e-9).unwrap();
    assert!((theta[at_2_5] - 10.0).abs() < 0.05, "{}", theta[at_2_5]);
    assert!(alpha.iter().all(|a| a.abs() < 0.5 + 0.05), "alpha bound");
    assert!(t.col("Pitch.status").iter().skip(1).all(|&s| s == 0.0));
    assert!(t.names.contains(&"Pitch.P.theta.target".to_string()));
}

#[test]
fn on_a_linear_plant_sl_mpc_and_linear_mpc_give_the_same_loop() {
    let src = pin_bdf(&example("afti16.gpm"));
    let (ok1, e1, sl, _a) = run(&src, None, &[]);
    let lin = with_options(
        &src,
        "OPTIONS Discretisation",
        "OPTIONS Linearisation := \"at_start\" ; Discretisation",
    );
    let (ok2, e2, lm, _b) = run(&lin, None, &[]);
    assert!(ok1 && ok2, "{e1}\n{e2}");
    for c in ["P.u1", "P.u2", "P.theta", "P.alpha", "P.x1"] {
        let (a, b) = (sl.last_per_time(c), lm.last_per_time(c));
        let scale = a.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        let d = max_diff(&a, &b);
        assert!(d < 1e-8 * scale, "{c}: {d} (scale {scale})");
    }
}

fn solver_variants(src: &str, anchor: &str) -> Vec<(String, Table)> {
    [
        "\"active_set\"",
        "\"clarabel\"",
        "\"cdal\" ; Tolerance := 1E-10 ; MaxIterations := 200000",
    ]
    .iter()
    .map(|s| {
        let text = with_options(src, anchor, &format!("Solver := {s} ;"));
        let (ok, err, t, _d) = run(&text, None, &[]);
        assert!(ok, "{s}: {err}");
        (s.to_string(), t)
    })
    .collect()
}

#[test]
fn the_three_solvers_give_the_same_closed_loop_on_afti16() {
    let src = pin_bdf(&example("afti16.gpm"));
    let runs = solver_variants(&src, "Solver := \"active_set\" ;");
    for (name, t) in &runs[1..] {
        for c in ["P.u1", "P.u2", "P.theta"] {
            let d = max_diff(&runs[0].1.last_per_time(c), &t.last_per_time(c));
            assert!(d < 1e-6, "{name} {c}: {d}");
        }
    }
}

#[test]
fn the_three_solvers_give_the_same_closed_loop_on_the_cstr() {
    let runs = solver_variants(&cstr_short(), "Solver := \"active_set\" ;");
    for (name, t) in &runs[1..] {
        for c in ["R1.Tc", "R1.T", "R1.Ca"] {
            let d = max_diff(&runs[0].1.last_per_time(c), &t.last_per_time(c));
            assert!(d < 1e-6, "{name} {c}: {d}");
        }
    }
}

#[test]
fn sl_mpc_tracks_the_cstr_step_better_than_linear_mpc() {
    let src = example("cstr_mpc.gpm");
    let mut iae = Vec::new();
    for p in ["CSTR_SLMPC", "CSTR_LMPC"] {
        let (ok, err, _t, dir) = run(&src, Some(p), &["--metrics", "m.json"]);
        assert!(ok, "{err}");
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.path().join("m.json")).unwrap())
                .unwrap();
        let w = &m["controllers"][0]["controlled"][0]["windows"];
        assert_eq!(w.as_array().unwrap().len(), 3);
        assert_eq!(w[1]["target"], 390.0);
        iae.push(w[2]["iae"].as_f64().unwrap());
    }
    assert!(
        iae[0] < 0.5 * iae[1],
        "SL-MPC IAE {} vs linear MPC {}",
        iae[0],
        iae[1]
    );
}

/// The CSTR of the example, by hand: x = (Ca, T), u = Tc.
fn cstr_rhs(x: [f64; 2], tc: f64) -> [f64; 2] {
    let (v, k0, eor, dh, rcp, ua) = (0.1, 7.2e10, 8750.0, -5.0e4, 239.0, 50.0);
    let (f, caf, tf) = (0.1, 1.0, 350.0);
    let r = k0 * (-eor / x[1]).exp() * x[0];
    [
        f / v * (caf - x[0]) - r,
        f / v * (tf - x[1]) + (-dh) / rcp * r + ua / (rcp * v) * (tc - x[1]),
    ]
}

#[test]
fn cstr_sample_after_the_step_matches_an_independent_finite_difference_qp() {
    use gmpc_mpc::{MpcProblem, MpcSolver, clarabel::ClarabelMpc};
    let (ok, err, t, _d) = run(&cstr_short(), None, &["--dump-qp", "30"]);
    assert!(ok, "{err}");
    // Sample 30 is t = 1.5, after the set-point step at t = 1, where the move is inside its bounds.
    let times = t.col("time");
    let i = times.iter().position(|&x| (x - 1.5).abs() < 1e-9).unwrap();
    let (ca, temp, tc_prev) = (t.col("R1.Ca")[i], t.col("R1.T")[i], t.col("R1.Tc")[i]);
    let tc_new = t.col("R1.Tc")[i + 1];
    let x = [ca, temp];
    let f0 = cstr_rhs(x, tc_prev);
    let ts = 0.05;
    let mut a = [[0.0; 2]; 2];
    for j in 0..2 {
        let h = 1e-6 * x[j].abs().max(1.0);
        let (mut xp, mut xm) = (x, x);
        xp[j] += h;
        xm[j] -= h;
        let (fp, fm) = (cstr_rhs(xp, tc_prev), cstr_rhs(xm, tc_prev));
        for r in 0..2 {
            a[r][j] = (fp[r] - fm[r]) / (2.0 * h);
        }
    }
    let hu = 1e-4;
    let b: Vec<f64> = (0..2)
        .map(|r| (cstr_rhs(x, tc_prev + hu)[r] - cstr_rhs(x, tc_prev - hu)[r]) / (2.0 * hu))
        .collect();
    let p = MpcProblem {
        Ad: faer::Mat::from_fn(2, 2, |r, c| f64::from(u8::from(r == c)) + ts * a[r][c]),
        Bd: faer::Mat::from_fn(2, 1, |r, _| ts * b[r]),
        Cd: faer::Mat::from_fn(1, 2, |_, c| if c == 1 { 1.0 } else { 0.0 }),
        e: vec![ts * f0[0], ts * f0[1]],
        horizon: 20,
        Wy: faer::Mat::from_fn(1, 1, |_, _| 1.0),
        Wdu: faer::Mat::from_fn(1, 1, |_, _| 0.01),
        x0: vec![0.0, 0.0],
        u_prev: vec![0.0],
        dr: vec![355.0 - temp],
        du_min: vec![-5.0],
        du_max: vec![5.0],
        u_min: vec![250.0 - tc_prev],
        u_max: vec![350.0 - tc_prev],
        y_min: vec![f64::NEG_INFINITY],
        y_max: vec![f64::INFINITY],
        soft: None,
        control_horizon: None,
    };
    p.validate().unwrap();
    let mut solver = ClarabelMpc::new(&p, Default::default());
    let du = solver.solve(&p).du[0];
    assert!(
        du.abs() > 0.5 && du.abs() < 4.5,
        "an interior move makes the check sharp: {du}"
    );
    assert!(
        (tc_new - tc_prev - du).abs() < 1e-5,
        "loop move {} vs independent {du}",
        tc_new - tc_prev
    );
    // The dumped problem of that sample is readable by `gmpc qp`.
    let dumped = _d.path().join("qp_TempCtl_30.json");
    let q = Command::cargo_bin("gmpc")
        .unwrap()
        .arg("qp")
        .arg(&dumped)
        .output()
        .unwrap();
    assert!(q.status.success(), "{}", String::from_utf8_lossy(&q.stderr));
}

#[test]
fn bad_controllers_are_reported_with_codes() {
    let src = example("afti16.gpm");
    expect_error(
        &src.replace("SAMPLE 0.05", "SAMPLE -0.05"),
        "E410",
        "SAMPLE must be a positive",
    );
    expect_error(
        &src.replace("CONTROLLED   P.alpha", "CONTROLLED   P.u1"),
        "E410",
        "not an output of the model's dynamics",
    );
    expect_error(
        &src.replace("Solver := \"active_set\"", "Solvr := \"active_set\""),
        "E411",
        "unknown controller option `Solvr`",
    );
    expect_error(
        &src.replace("Discretisation := \"zoh\"", "Discretisation := \"rk4\""),
        "E411",
        "Discretisation",
    );
    // MANIPULATED must be ASSIGNed: refused by the compiler, with its own code.
    let (ok, err, _t, _d) = run(
        &src.replace("MANIPULATED  P.u2", "MANIPULATED  P.x2"),
        None,
        &[],
    );
    assert!(!ok && err.contains("ASSIGN"), "{err}");
}

#[test]
fn infeasible_output_bounds_give_a_status_per_sample_and_the_run_goes_on() {
    // T ≤ 349 K from T = 350 K: the coolant (at most 5 K per sample) cannot cool the reactor
    // by 1 K within one sample, so the first QPs are infeasible; later ones are not.
    let src = cstr_short().replace("WEIGHT 1.0 ;", "WEIGHT 1.0  UPPER 349.0 ;");
    let (ok, err, t, _d) = run(&src, None, &[]);
    assert!(ok, "{err}");
    let status = t.col("TempCtl.status");
    assert!(status.iter().any(|&s| s == 2.0 || s == 3.0), "{status:?}");
    assert!(status.contains(&0.0), "{status:?}");
    assert!((t.col("time").last().unwrap() - 2.0).abs() < 1e-9);
    assert!(err.contains("infeasible"), "{err}");
}

#[test]
fn soft_output_bounds_relax_instead_of_failing() {
    // The infeasible T ≤ 349 K of the test above, softened: every QP has a solution; the first
    // ones relax the bound (status 4), none is infeasible.
    for solver in ["\"active_set\"", "\"clarabel\""] {
        let src = cstr_short()
            .replace("WEIGHT 1.0 ;", "WEIGHT 1.0  UPPER 349.0  SOFT 1E4 ;")
            .replace("Solver := \"active_set\"", &format!("Solver := {solver}"));
        let (ok, err, t, _d) = run(&src, None, &[]);
        assert!(ok, "{err}");
        let status = t.col("TempCtl.status");
        assert!(status.contains(&4.0), "{solver}: {status:?}");
        assert!(
            !status.contains(&2.0) && !status.contains(&3.0),
            "{solver}: {status:?}"
        );
    }
}

#[test]
fn a_genuine_feed_through_is_refused() {
    // Q = UA (Tc − T): ∂Q/∂Tc = UA on an algebraic path, a real D the formulation cannot use.
    let src = cstr_short().replacen("CONTROLLED   R1.T ", "CONTROLLED   R1.Q ", 1);
    expect_error(
        &src,
        "E401",
        "R1.Q depends directly (algebraically) on R1.Tc; the MPC formulation has no feed-through",
    );
}

#[test]
fn a_round_off_d_entry_without_a_structural_path_is_not_a_feed_through() {
    // The flash drum's P is a function of the holdups and U (states); at t = 6.72 the sparse
    // solve for the sensitivities left ∂P/∂(V2.stem) = 2.6e-16 (C·B ≈ 2.1), which used to stop
    // the run with E401. First 8 s of the SL-MPC schedule.
    let src = example("flash.gpm");
    let at = src.find("PROCESS FlashSLMPC").unwrap();
    let schedule = "CONTINUE FOR 100\n      RESET DrumMPC.Lsp := 0.5 ; END\n      CONTINUE FOR 100\n      RESET DrumMPC.Lsp := 0.4 ; END\n      CONTINUE FOR 100";
    let from = at + src[at..].find(schedule).unwrap();
    let src = format!(
        "{}CONTINUE FOR 8{}",
        &src[..from],
        &src[from + schedule.len()..]
    );
    let (ok, err, t, _d) = run(&src, Some("FlashSLMPC"), &[]);
    assert!(ok && !err.contains("E401"), "{err}");
    assert!((t.col("time").last().unwrap() - 8.0).abs() < 1e-9);
}
