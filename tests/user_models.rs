//! Models a process engineer writes from README.md and docs/language.md (`tests/user_models/`),
//! run through `gmpc check`, `simulate` and `linearize`, each compared with an independent
//! reference derived by hand (analytic solutions, steady states and Jacobians from the model
//! equations, a fixed-step RK4 of a linear closed loop); and the common mistakes made on them
//! (a missing equation, a typo, a unit mismatch, an index out of range, a reversed connection,
//! an unbalanced IF, …), whose diagnostics must point at the right place and say what to do.

mod control_common;

use assert_cmd::Command;
use control_common::{Table, run};
use serde_json::Value;
use std::path::Path;

/// The source of `tests/user_models/NAME`.
fn model(name: &str) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/user_models")
        .join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Simulates `name`; panics with stderr on failure. Returns the table, stderr and the run's
/// working directory (where a LINEARISE task writes its file).
fn simulate(name: &str) -> (Table, String, tempfile::TempDir) {
    let (ok, err, _, dir) = run(&model(name), None, &[]);
    assert!(ok, "{name}: {err}");
    let text = std::fs::read_to_string(dir.path().join("out.csv")).unwrap();
    (Table::parse(&text), err, dir)
}

/// `src` with the first `from` replaced by `to` (which must occur).
fn edit(src: &str, from: &str, to: &str) -> String {
    assert!(src.contains(from), "`{from}` not in the model");
    src.replacen(from, to, 1)
}

/// The diagnostics of `gmpc check --format json` on `src`; the exit code must agree (1 with
/// errors, 0 without).
fn check(src: &str) -> Vec<Value> {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("model.gpm");
    std::fs::write(&file, src).unwrap();
    let out = Command::cargo_bin("gmpc")
        .unwrap()
        .args(["check", "--format", "json"])
        .arg(&file)
        .output()
        .unwrap();
    let diags: Vec<Value> = serde_json::from_slice(&out.stdout).unwrap();
    let errors = diags.iter().any(|d| d["severity"] == "error");
    assert_eq!(out.status.code(), Some(i32::from(errors)), "{diags:#?}");
    diags
}

/// `gmpc linearize NAME ARGS --out lin.json`, parsed.
fn linearize(name: &str, args: &[&str]) -> Value {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join(name);
    std::fs::write(&file, model(name)).unwrap();
    let out_file = dir.path().join("lin.json");
    let out = Command::cargo_bin("gmpc")
        .unwrap()
        .current_dir(dir.path())
        .arg("linearize")
        .arg(&file)
        .args(args)
        .arg("--out")
        .arg(&out_file)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(&std::fs::read_to_string(out_file).unwrap()).unwrap()
}

fn matrix(v: &Value) -> Vec<Vec<f64>> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect()
}

fn assert_matrix(got: &Value, want: &[&[f64]], tol: f64) {
    let got = matrix(got);
    assert_eq!(got.len(), want.len(), "{got:?}");
    for (g, w) in got.iter().zip(want) {
        assert_eq!(g.len(), w.len(), "{got:?}");
        for (a, b) in g.iter().zip(*w) {
            assert!(
                (a - b).abs() <= tol * (1.0 + b.abs()),
                "{got:?} vs {want:?}"
            );
        }
    }
}

/// Asserts `f(t)` matches column `name` on every row, to `tol` (absolute).
fn assert_column(table: &Table, name: &str, tol: f64, f: impl Fn(f64) -> f64) {
    for (t, v) in table.col("time").into_iter().zip(table.col(name)) {
        let want = f(t);
        assert!((v - want).abs() <= tol, "{name} at t = {t}: {v} vs {want}");
    }
}

/// The values of `name` on the rows at time `t` (within 1e-9).
fn rows_at(table: &Table, t: f64, name: &str) -> Vec<f64> {
    let times = table.col("time");
    let v = table.col(name);
    (0..times.len())
        .filter(|&k| (times[k] - t).abs() < 1e-9)
        .map(|k| v[k])
        .collect()
}

/// The times of the rows that repeat the previous row's time (events: RESETs, switches, roots).
fn event_times(table: &Table) -> Vec<f64> {
    let t = table.col("time");
    t.windows(2)
        .filter(|w| w[0] == w[1])
        .map(|w| w[0])
        .collect()
}

#[test]
fn reactor_train_follows_the_series_responses_and_sigma_sums_the_holdup() {
    let (table, _, _) = simulate("reactor_train.gpm");
    let e = |t: f64| (-t).exp();
    let c = [
        |t: f64| (1.0 - (-t).exp()) / 2.0,
        |t: f64| (1.0 - (-t).exp() * (1.0 + t)) / 4.0,
        |t: f64| (1.0 - (-t).exp() * (1.0 + t + t * t / 2.0)) / 8.0,
    ];
    for (i, f) in c.iter().enumerate() {
        assert_column(&table, &format!("R.C({})", i + 1), 1e-7, f);
    }
    assert_column(&table, "R.Hold", 3e-7, |t| {
        2.0 * c.iter().map(|f| f(t)).sum::<f64>()
    });
    // The steady state of the train: C_i = (F / (F + k V))^i Cin.
    let last = table.rows.last().unwrap();
    assert!(e(last[0]) < 1e-8);
    assert!((table.col("R.C(3)").last().unwrap() - 0.125).abs() < 1e-6);
}

#[test]
fn weir_tank_switches_exactly_when_the_level_reaches_the_weir() {
    let (table, _, _) = simulate("weir_tank.gpm");
    let (a, hw, kw, fin, h0) = (2.0, 1.0, 0.5, 0.4, 0.2);
    let t_switch = a * (hw - h0) / fin;
    let h = |t: f64| {
        if t <= t_switch {
            h0 + fin * t / a
        } else {
            hw + fin / kw * (1.0 - (-kw * (t - t_switch) / a).exp())
        }
    };
    assert_column(&table, "T.h", 1e-7, h);
    assert_column(&table, "T.Fout", 1e-7, |t| {
        if t <= t_switch { 0.0 } else { kw * (h(t) - hw) }
    });
    let events = event_times(&table);
    assert_eq!(events.len(), 1, "{events:?}");
    assert!((events[0] - t_switch).abs() < 1e-7, "{events:?}");
}

#[test]
fn wash_train_connected_through_ports_mixes_like_two_first_order_lags() {
    let (table, _, _) = simulate("wash_train.gpm");
    let c1 = |t: f64| 1.0 - (-t).exp();
    let c2 = |t: f64| 1.0 - 2.0 * (-t / 2.0).exp() + (-t).exp();
    assert_column(&table, "P.T(1).C", 1e-7, c1);
    assert_column(&table, "P.T(2).C", 1e-7, c2);
    assert_column(&table, "P.Total", 2e-7, |t| c1(t) + c2(t));
    // The connection makes the ports' members one variable each.
    assert_eq!(table.col("P.T(1).Out.C"), table.col("P.T(2).In.C"));
    assert_eq!(table.col("P.S.Out.F"), table.col("P.T(2).Out.F"));
}

#[test]
fn gas_header_from_the_stdlib_mixer_gives_the_flow_weighted_mean() {
    let (table, _, _) = simulate("gas_header.gpm");
    let flows = [10.0, 20.0, 30.0];
    let h = [-1000.0, 500.0, 2000.0];
    let z1 = [1.0, 0.5, 0.0];
    let total: f64 = flows.iter().sum();
    let mean = |x: &[f64; 3]| flows.iter().zip(x).map(|(f, x)| f * x).sum::<f64>() / total;
    let row = |name: &str| *table.col(name).last().unwrap();
    assert!((row("B.M.Out.F") - total).abs() < 1e-12);
    assert!((row("B.M.Out.h") - mean(&h)).abs() < 1e-9);
    assert!((row("B.M.Out.z(1)") - mean(&z1)).abs() < 1e-12);
    assert!((row("B.M.Out.z(3)") - 0.5).abs() < 1e-12);
    // One pressure through the header: ASSIGNed on inlet 1, equal on every inlet and the outlet.
    for name in ["B.M.In(2).P", "B.M.In(3).P", "B.M.Out.P"] {
        assert_eq!(row(name), 50.0, "{name}");
    }
}

/// The stdlib CSTR's right-hand sides (per minute) and their Jacobian in (Ca, T), written from
/// the model's documented equations with its default parameters.
fn cstr_rhs(ca: f64, t: f64, tc: f64) -> ([f64; 2], [[f64; 2]; 2]) {
    let (v, k0, eor, dh, rhocp, ua) = (0.1, 7.2e10, 8750.0, -5.0e4, 239.0, 50.0);
    let (f, caf, tf) = (0.1, 1.0, 350.0);
    let k = k0 * (-eor / t).exp();
    let dk = k * eor / (t * t);
    let g = -dh / rhocp;
    let rhs = [
        f / v * (caf - ca) - k * ca,
        f / v * (tf - t) + g * k * ca + ua / (rhocp * v) * (tc - t),
    ];
    let jac = [
        [-f / v - k, -dk * ca],
        [g * k, -f / v + g * dk * ca - ua / (rhocp * v)],
    ];
    (rhs, jac)
}

#[test]
fn cstr_steady_state_satisfies_the_balances_and_linearises_to_their_jacobian() {
    let (table, err, _) = simulate("cstr_steady.gpm");
    let ca = table.col("R.Ca")[0];
    let t = table.col("R.T")[0];
    let (rhs, _) = cstr_rhs(ca, t, 300.0);
    assert!(
        rhs[0].abs() < 1e-9 && rhs[1].abs() < 1e-6,
        "{rhs:?} at {ca}, {t}"
    );
    // The steady state is held until the RESET at t = 2 (an open-loop unstable middle state).
    assert!(
        rows_at(&table, 1.0, "R.T")
            .iter()
            .all(|v| (v - t).abs() < 1e-6)
    );
    // CONTINUE UNTIL R.T > 360 stops at the crossing (a row), then CONTINUE FOR 1.
    let events = event_times(&table);
    assert_eq!(events, [2.0], "the RESET: {err}");
    let times = table.col("time");
    let temps = table.col("R.T");
    let k = times.iter().position(|&t| t > 2.0).unwrap();
    assert!(
        times[k] < 3.0 && (temps[k] - 360.0).abs() < 1e-6,
        "{times:?} {temps:?}"
    );
    assert!(
        (times.last().unwrap() - times[k] - 1.0).abs() < 1e-12,
        "{times:?}"
    );
    let lin = linearize("cstr_steady.gpm", &["--inputs", "R.Tc", "--outputs", "R.T"]);
    assert_eq!(lin["states"], serde_json::json!(["R.Ca", "R.T"]));
    let (_, jac) = cstr_rhs(ca, t, 300.0);
    assert_matrix(&lin["A"], &[&jac[0], &jac[1]], 1e-7);
    assert_matrix(&lin["B"], &[&[0.0], &[50.0 / (239.0 * 0.1)]], 1e-9);
    // det < 0: one positive eigenvalue (the middle steady state is a saddle).
    let det = jac[0][0] * jac[1][1] - jac[0][1] * jac[1][0];
    assert!(det < 0.0);
    let eig: Vec<f64> = lin["eigenvalues"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e[0].as_f64().unwrap())
        .collect();
    let (tr, disc) = (jac[0][0] + jac[1][1], 0.0f64);
    let root = ((tr * tr - 4.0 * det).max(disc)).sqrt();
    let mut want = [(tr - root) / 2.0, (tr + root) / 2.0];
    let mut got = eig.clone();
    got.sort_by(f64::total_cmp);
    want.sort_by(f64::total_cmp);
    for (g, w) in got.iter().zip(want) {
        assert!(
            (g - w).abs() < 1e-6 * (1.0 + w.abs()),
            "{got:?} vs {want:?}"
        );
    }
}

/// RK4 of the PI level loop while the output is unclamped: A h' = u - k h, e = SP - h,
/// u = bias + Kc (e + I / Ti), I' = e.
fn pi_loop_reference(h0: f64, i0: f64, sp: f64, t_end: f64) -> (f64, f64) {
    let (a, k, kc, ti, bias) = (2.0, 0.5, 2.0, 4.0, 0.5);
    let f = |h: f64, i: f64| {
        let e = sp - h;
        let u = bias + kc * (e + i / ti);
        ((u - k * h) / a, e)
    };
    let n = 20_000;
    let dt = t_end / f64::from(n);
    let (mut h, mut i) = (h0, i0);
    for _ in 0..n {
        let (k1h, k1i) = f(h, i);
        let (k2h, k2i) = f(h + dt / 2.0 * k1h, i + dt / 2.0 * k1i);
        let (k3h, k3i) = f(h + dt / 2.0 * k2h, i + dt / 2.0 * k2i);
        let (k4h, k4i) = f(h + dt * k3h, i + dt * k3i);
        h += dt / 6.0 * (k1h + 2.0 * k2h + 2.0 * k3h + k4h);
        i += dt / 6.0 * (k1i + 2.0 * k2i + 2.0 * k3i + k4i);
    }
    (h, i)
}

#[test]
fn stdlib_pi_level_loop_matches_an_independent_integration_and_removes_the_offset() {
    let (table, _, _) = simulate("pi_tank.gpm");
    // Steady start: h = SP = 1, u = bias = k h = 0.5, I = 0.
    assert!((table.col("L.T.h")[0] - 1.0).abs() < 1e-12);
    assert!(table.col("L.LC.I")[0].abs() < 1e-12);
    // After the set-point step at t = 1 the output stays inside [0, 5] (unclamped, linear).
    let u = table.col("L.LC.u");
    assert!(u.iter().all(|&u| u > 0.0 && u < 5.0));
    for t_after in [0.5, 2.0, 5.0, 12.0] {
        let (h, i) = pi_loop_reference(1.0, 0.0, 1.5, t_after);
        let got_h = rows_at(&table, 1.0 + t_after, "L.T.h");
        let got_i = rows_at(&table, 1.0 + t_after, "L.LC.I");
        assert!(
            (got_h[0] - h).abs() < 1e-6,
            "h at {t_after}: {got_h:?} vs {h}"
        );
        assert!(
            (got_i[0] - i).abs() < 1e-6,
            "I at {t_after}: {got_i:?} vs {i}"
        );
    }
    // Integral action: h -> 1.5, u -> k h = 0.75, I -> (u - bias) Ti / Kc = 0.5.
    let last = |n: &str| *table.col(n).last().unwrap();
    assert!((last("L.T.h") - 1.5).abs() < 1e-6);
    assert!((last("L.LC.u") - 0.75).abs() < 1e-6);
    assert!((last("L.LC.I") - 0.5).abs() < 1e-6);
}

#[test]
fn mpc_level_controller_tracks_the_new_set_point_within_the_input_bounds() {
    let (table, err, _) = simulate("mpc_tank.gpm");
    let h = table.col("T.h");
    let fin = table.col("T.Fin");
    let t = table.col("time");
    // Before the RESET at t = 2 the plant sits at its steady state h = Fin / k = 1.
    for k in (0..t.len()).filter(|&k| t[k] < 2.0) {
        assert!((h[k] - 1.0).abs() < 1e-9 && (fin[k] - 0.5).abs() < 1e-9);
    }
    assert!(
        fin.iter().all(|&u| (-1e-9..=2.0 + 1e-9).contains(&u)),
        "{fin:?}"
    );
    // The bound is active right after the step (the unconstrained move would be larger).
    assert!(
        rows_at(&table, 2.5, "T.Fin")
            .iter()
            .any(|&u| (u - 2.0).abs() < 1e-6)
    );
    // Offset-free: h -> 2, Fin -> k h = 1.
    assert!((h.last().unwrap() - 2.0).abs() < 1e-6);
    assert!((fin.last().unwrap() - 1.0).abs() < 1e-6);
    assert!(err.contains("0 infeasible"), "{err}");
}

#[test]
fn decay_grid_2d_sigma_product_and_step_loops_follow_the_exponentials() {
    let (table, _, _) = simulate("decay_grid.gpm");
    let n = |i: f64, j: f64, t: f64| (i + j) * (-0.1 * i * j * t).exp();
    let cells = || (1..=3).flat_map(|i| (1..=4).map(move |j| (f64::from(i), f64::from(j))));
    assert_column(&table, "G.Total", 1e-7, |t| {
        cells().map(|(i, j)| n(i, j, t)).sum()
    });
    let p0: f64 = cells().map(|(i, j)| i + j).product();
    let sum_ij: f64 = cells().map(|(i, j)| i * j).sum();
    for (t, p) in table.col("time").into_iter().zip(table.col("G.P")) {
        let want = p0 * (-0.1 * t * sum_ij).exp();
        assert!((p - want).abs() <= 1e-7 * want, "P at {t}: {p} vs {want}");
    }
    for (i, j) in cells() {
        assert_column(&table, &format!("G.n({i},{j})"), 1e-8, |t| n(i, j, t));
    }
    assert_column(&table, "G.Row(2)", 1e-8, |t| -n(1.0, 2.0, t));
    assert_column(&table, "G.Row(3)", 1e-8, |t| n(1.0, 3.0, t));
    assert_column(&table, "G.Odd", 1e-7, |t| {
        n(1.0, 1.0, t) + n(1.0, 3.0, t) + n(3.0, 1.0, t) + n(3.0, 3.0, t)
    });
}

#[test]
fn two_tanks_linearise_to_the_hand_derived_state_space_model() {
    let lin = linearize(
        "two_tanks.gpm",
        &["--inputs", "P.Fin", "--outputs", "P.Fout,P.h1"],
    );
    let (a1, a2, k12, k2) = (2.0, 4.0, 0.8, 0.5);
    assert_eq!(lin["states"], serde_json::json!(["P.h1", "P.h2"]));
    let a = [[-k12 / a1, k12 / a1], [k12 / a2, -(k12 + k2) / a2]];
    assert_matrix(&lin["A"], &[&a[0], &a[1]], 1e-12);
    assert_matrix(&lin["B"], &[&[1.0 / a1], &[0.0]], 1e-12);
    assert_matrix(&lin["C"], &[&[0.0, k2], &[1.0, 0.0]], 1e-12);
    assert_matrix(&lin["D"], &[&[0.0], &[0.0]], 1e-12);
    // xdot at the initial point h = (3, 1): A1 h1' = Fin - k12 (h1 - h2).
    let xdot = lin["xdot"].as_array().unwrap();
    assert!((xdot[0].as_f64().unwrap() - (1.0 - k12 * 2.0) / a1).abs() < 1e-12);
    assert!((xdot[1].as_f64().unwrap() - (k12 * 2.0 - k2) / a2).abs() < 1e-12);
    // The LINEARISE task at t = 0 of the run writes the same model.
    let (_, err, dir) = simulate("two_tanks.gpm");
    let task: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("lin_start.json")).expect(&err),
    )
    .unwrap();
    assert_eq!(task["A"], lin["A"]);
    assert_eq!(task["C"], lin["C"]);
}

#[test]
fn heater_program_switches_on_time_and_on_temperature_at_the_analytic_instants() {
    let (table, err, _) = simulate("heater_program.gpm");
    let (ta, tau, tau_fan) = (300.0, 10.0, 10.0 / 3.0);
    let (t_hot, t_fan_fix) = (380.0, 300.0 + 8000.0 / 300.0);
    let t1 = 2.0 + tau * (4.0f64 / 3.0).ln();
    let t6 = t_fan_fix + (320.0 - t_fan_fix) * (-(6.0 - t1) / tau_fan).exp();
    let t2 = 6.0 + tau_fan * ((t6 - ta) / 20.0).ln();
    let temp = |t: f64| match t {
        t if t <= 2.0 => ta,
        t if t <= t1 => t_hot - 80.0 * (-(t - 2.0) / tau).exp(),
        t if t <= 6.0 => t_fan_fix + (320.0 - t_fan_fix) * (-(t - t1) / tau_fan).exp(),
        t if t <= t2 => ta + (t6 - ta) * (-(t - 6.0) / tau_fan).exp(),
        t => ta + 20.0 * (-(t - t2) / tau).exp(),
    };
    assert_column(&table, "H.T", 1e-6, temp);
    // Switches: heater on (2), fan on (t1), heater off (6), fan off (t2); each has two rows.
    let events = event_times(&table);
    let want = [2.0, t1, 6.0, t2];
    assert_eq!(events.len(), want.len(), "{events:?}");
    for (g, w) in events.iter().zip(want) {
        assert!((g - w).abs() < 1e-7, "{events:?} vs {want:?}");
    }
    // CONTINUE UNTIL ... OR TIME > 20 stops at its root (a row), then CONTINUE FOR 1.
    let times = table.col("time");
    let root = *times.iter().find(|&&t| t > 20.0).unwrap();
    assert!(root - 20.0 < 1e-9, "{times:?}");
    assert!(
        (times.last().unwrap() - (root + 1.0)).abs() < 1e-12,
        "{times:?}"
    );
    assert!(err.contains(": hot or late"), "{err}");
}

// ---- Common mistakes: each diagnostic names the place and says what to do. ----

/// The single diagnostic of `src`, asserting its code, 1-based line and column.
fn only_error(src: &str, code: &str, line: u64, column: u64) -> Value {
    let diags = check(src);
    assert_eq!(diags.len(), 1, "{diags:#?}");
    let d = diags.into_iter().next().unwrap();
    assert_eq!(d["code"], code, "{d:#}");
    assert_eq!(
        (d["line"].as_u64(), d["column"].as_u64()),
        (Some(line), Some(column)),
        "{d:#}"
    );
    d
}

fn text(d: &Value, key: &str) -> String {
    d[key].as_str().unwrap_or_default().to_string()
}

#[test]
fn every_user_model_checks_clean() {
    for name in [
        "reactor_train.gpm",
        "weir_tank.gpm",
        "wash_train.gpm",
        "gas_header.gpm",
        "cstr_steady.gpm",
        "pi_tank.gpm",
        "mpc_tank.gpm",
        "decay_grid.gpm",
        "two_tanks.gpm",
        "heater_program.gpm",
    ] {
        assert_eq!(check(&model(name)), Vec::<Value>::new(), "{name}");
    }
}

#[test]
fn a_missing_equation_names_the_undetermined_variable_and_what_to_do() {
    let src = edit(&model("mpc_tank.gpm"), "    Fout = k * h ;\n", "");
    let d = only_error(&src, "E202", 13, 10);
    assert!(text(&d, "message").contains("T.Fout"), "{d:#}");
    assert!(text(&d, "hint").contains("add equations"), "{d:#}");
}

#[test]
fn a_typo_in_a_name_suggests_the_declared_one() {
    let src = edit(&model("mpc_tank.gpm"), "Fout = k * h ;", "Fout = k * hh ;");
    let d = only_error(&src, "E101", 16, 16);
    assert_eq!(text(&d, "message"), "undefined name `hh`");
    assert_eq!(text(&d, "hint"), "did you mean `h`?");
    assert!(!text(&d, "label").contains("name of this name"), "{d:#}");
    // A typo in a member path names the unit it was looked up in.
    let src = edit(
        &model("weir_tank.gpm"),
        "INITIAL T.h = 0.2",
        "INITIAL T.hh = 0.2",
    );
    let d = only_error(&src, "E101", 27, 13);
    assert_eq!(text(&d, "message"), "`T` has no member `hh`");
    assert_eq!(text(&d, "hint"), "did you mean `h`?");
}

#[test]
fn a_one_letter_typo_gets_no_arbitrary_suggestion() {
    // `W` is one edit from `A`, `h`, `hw` and `kw`: no guess is better than a wrong one.
    let src = edit(&model("weir_tank.gpm"), "      Fout = 0 ;", "      W = 0 ;");
    let d = only_error(&src, "E101", 21, 7);
    assert_eq!(text(&d, "message"), "undefined name `W`");
    assert_eq!(d["hint"], Value::Null, "{d:#}");
}

#[test]
fn a_unit_mismatch_names_both_sides() {
    let src = edit(&model("mpc_tank.gpm"), "Fout = k * h ;", "Fout = A * h ;");
    let d = only_error(&src, "E131", 16, 5);
    assert!(text(&d, "message").contains("m^3/s") && text(&d, "message").contains("m^3"));
}

#[test]
fn a_dimensional_signal_into_the_stdlib_pi_says_how_to_scale_it() {
    let src = edit(&model("pi_tank.gpm"), "LC.PV = T.h / m ;", "LC.PV = T.h ;");
    let d = only_error(&src, "E131", 29, 5);
    let hint = text(&d, "hint");
    assert!(
        hint.contains("dimensionless") && hint.contains("UNIT = \"m\""),
        "{d:#}"
    );
}

#[test]
fn an_index_out_of_range_in_a_loop_names_the_index_value_and_the_loop() {
    let src = edit(
        &model("reactor_train.gpm"),
        "R.C(i) = 0 ; END",
        "R.C(i + 1) = 0 ; END",
    );
    let d = only_error(&src, "E114", 30, 28);
    assert_eq!(text(&d, "message"), "index 4 is out of range 1..3 of `C`");
    assert!(text(&d, "label").contains("i = 3"), "{d:#}");
}

#[test]
fn a_reversed_connection_says_which_way_round_to_write_it() {
    let src = edit(
        &model("wash_train.gpm"),
        "S.Out -> T(1).In ;",
        "T(1).In -> S.Out ;",
    );
    let d = only_error(&src, "E117", 38, 5);
    assert!(text(&d, "hint").contains("`S.Out -> T(1).In`"), "{d:#}");
    // OUTLET to OUTLET: there is no way round; the hint says what a connection joins.
    let src = edit(
        &model("wash_train.gpm"),
        "S.Out -> T(1).In ;",
        "S.Out -> T(1).Out ;",
    );
    let d = only_error(&src, "E117", 38, 14);
    assert!(text(&d, "hint").contains("INLET"), "{d:#}");
}

#[test]
fn an_unbalanced_if_shows_the_branches_and_the_condition() {
    let src = edit(
        &model("weir_tank.gpm"),
        "      Fout = 0 ;\n",
        "      Fout = 0 ; Fin = 1 ;\n",
    );
    let d = only_error(&src, "E116", 18, 5);
    assert_eq!(
        text(&d, "message"),
        "IF branches hold 1 and 2 scalar equations"
    );
    assert!(!text(&d, "hint").is_empty(), "{d:#}");
}

#[test]
fn a_case_over_a_variable_asks_for_a_selector_and_points_at_if() {
    let src = edit(
        &model("weir_tank.gpm"),
        "    IF h > hw THEN\n      Fout = kw * (h - hw) ;\n    ELSE\n      Fout = 0 ;\n    END",
        "    CASE h OF\n      WHEN Over :\n        Fout = kw * (h - hw) ;\n    END",
    );
    let d = only_error(&src, "E134", 18, 10);
    assert_eq!(text(&d, "message"), "CASE needs a SELECTOR, `h` is not one");
    assert!(text(&d, "hint").contains("SELECTOR section"), "{d:#}");
    assert!(text(&d, "hint").contains("IF"), "{d:#}");
}

#[test]
fn a_set_of_a_misspelt_parameter_or_of_a_variable_says_what_to_write() {
    let src = edit(&model("pi_tank.gpm"), "Kc := 2.0", "Kp := 2.0");
    let d = only_error(&src, "E123", 35, 20);
    assert_eq!(text(&d, "hint"), "did you mean `Kc`?");
    let src = edit(
        &model("weir_tank.gpm"),
        "ASSIGN T.Fin := 0.4 ;",
        "SET T.Fin := 0.4 ;",
    );
    let d = only_error(&src, "E123", 26, 7);
    assert!(text(&d, "hint").contains("ASSIGN"), "{d:#}");
    // And the other way round: ASSIGN of a parameter.
    let src = edit(
        &model("weir_tank.gpm"),
        "ASSIGN T.Fin := 0.4 ;",
        "ASSIGN T.Fin := 0.4 ; T.A := 3 ;",
    );
    let d = only_error(&src, "E105", 26, 25);
    assert!(text(&d, "hint").contains("SET"), "{d:#}");
}

#[test]
fn an_invalid_unit_string_is_reported_once_without_a_follow_on_mismatch() {
    let src = edit(&model("weir_tank.gpm"), "UNIT = \"m2\"", "UNIT = \"m^2x\"");
    let d = only_error(&src, "E130", 10, 5);
    assert!(text(&d, "message").contains("m^2x"), "{d:#}");
}

#[test]
fn a_unit_of_an_undefined_model_does_not_cascade_into_its_members() {
    let src = edit(&model("pi_tank.gpm"), "LC AS PI", "LC AS PID");
    let d = only_error(&src, "E101", 27, 11);
    assert_eq!(text(&d, "message"), "undefined model `PID`");
    assert_eq!(text(&d, "hint"), "did you mean `PI`?");
}

#[test]
fn a_reset_of_a_state_says_it_is_a_state_not_an_input() {
    let src = edit(
        &model("reactor_train.gpm"),
        "SCHEDULE CONTINUE FOR 20",
        "SCHEDULE SEQUENCE CONTINUE FOR 1 RESET R.C(2) := 0 ; END END",
    );
    let d = only_error(&src, "E121", 32, 42);
    assert_eq!(text(&d, "message"), "RESET target `R.C(2)` is not ASSIGNed");
    assert!(text(&d, "label").contains("state"), "{d:#}");
    assert!(text(&d, "hint").contains("REINITIAL"), "{d:#}");
}

#[test]
fn an_unknown_process_name_lists_the_processes_of_the_file() {
    let (ok, err, _, _) = run(&model("weir_tank.gpm"), Some("Nope"), &[]);
    assert!(!ok);
    assert!(
        err.contains("E104") && err.contains("the file declares `Fill`"),
        "{err}"
    );
    let (ok, err, _, _) = run(&model("weir_tank.gpm"), Some("fill"), &[]);
    assert!(!ok);
    assert!(err.contains("did you mean `Fill`?"), "{err}");
}

#[test]
fn weir_tank_steady_state_from_a_guess_in_the_overflow_branch() {
    // STEADY_STATE keeps the IF branch the guess selects, so the guess must lie above the weir
    // (from the TYPE default h = 0 the no-outflow branch has no steady state).
    let src = edit(
        &model("weir_tank.gpm"),
        "  INITIAL T.h = 0.2 ;",
        "  PRESET T.h := 1.5 ;\n  INITIAL STEADY_STATE",
    );
    let (ok, err, _, dir) = run(&src, None, &[]);
    assert!(ok, "{err}");
    let table = Table::parse(&std::fs::read_to_string(dir.path().join("out.csv")).unwrap());
    // Fout = Fin: h = hw + Fin / kw = 1 + 0.4 / 0.5.
    assert_column(&table, "T.h", 1e-9, |_| 1.8);
    assert_column(&table, "T.Fout", 1e-9, |_| 0.4);
}

#[test]
fn a_for_loop_in_a_specification_section_says_how_to_give_array_values() {
    let src = edit(
        &model("reactor_train.gpm"),
        "  ASSIGN R.Cin := 1.0 ;",
        "  ASSIGN R.Cin := 1.0 ;\n  PRESET\n    FOR i := 1 TO 3 DO R.C(i) := 0 ; END",
    );
    let d = &check(&src)[0];
    assert_eq!(d["code"], "E001", "{d:#}");
    assert_eq!(
        (d["line"].as_u64(), d["column"].as_u64()),
        (Some(30), Some(5))
    );
    assert!(text(d, "hint").contains("whole array one value"), "{d:#}");
    // What the hint says works: one value for the whole array.
    let src = edit(
        &model("reactor_train.gpm"),
        "  ASSIGN R.Cin := 1.0 ;",
        "  ASSIGN R.Cin := 1.0 ;\n  PRESET R.C := 0 ;",
    );
    assert_eq!(check(&src), Vec::<Value>::new());
}

/// `gmpc` with `args` in `dir`: (success, exit code, stderr).
fn gmpc(dir: &Path, args: &[&str]) -> (bool, Option<i32>, String) {
    let out = Command::cargo_bin("gmpc")
        .unwrap()
        .current_dir(dir)
        .args(args)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    (out.status.success(), out.status.code(), err)
}

#[test]
fn two_d_element_names_are_quoted_in_the_csv_and_read_back_by_plot_and_vars() {
    let (_, _, dir) = simulate("decay_grid.gpm");
    let text = std::fs::read_to_string(dir.path().join("out.csv")).unwrap();
    let header = text.lines().next().unwrap();
    assert!(
        header.starts_with(r#"time,"G.n(1,1)","G.n(1,2)","#),
        "{header}"
    );
    assert!(header.ends_with(",G.Total,G.Odd,G.P,G.Row(1),G.Row(2),G.Row(3),G.Row(4)"));
    // `gmpc plot` finds a quoted column, named as it is in the model, in a --vars list.
    let (ok, _, err) = gmpc(
        dir.path(),
        &[
            "plot",
            "out.csv",
            "--vars",
            "G.n(3,4), G.Total",
            "--out",
            "f.svg",
        ],
    );
    assert!(ok, "{err}");
    let svg = std::fs::read_to_string(dir.path().join("f.svg")).unwrap();
    assert!(svg.contains("G.n(3,4)") && svg.contains("G.Total"));
    // --vars keeps `G.n(3,4)` whole, in the order given.
    let (ok, err, _, dir) = run(
        &model("decay_grid.gpm"),
        None,
        &["--vars", "G.n(3,4),G.Total", "--vars", "G.n(1,2)"],
    );
    assert!(ok, "{err}");
    let table = Table::parse(&std::fs::read_to_string(dir.path().join("out.csv")).unwrap());
    assert_eq!(table.names, ["time", "G.n(3,4)", "G.Total", "G.n(1,2)"]);
    assert_column(&table, "G.n(3,4)", 1e-8, |t| 7.0 * (-1.2 * t).exp());
}

#[test]
fn an_unknown_vars_name_is_refused_before_the_run() {
    let src = model("decay_grid.gpm");
    for (vars, says) in [
        ("G.n(3,5)", "the variables are: G.n(1,1), G.n(1,2)"),
        ("G.n", "`G.n` is an array: name its elements, e.g. G.n(1,1)"),
    ] {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("m.gpm"), &src).unwrap();
        let (ok, code, err) = gmpc(
            dir.path(),
            &["simulate", "m.gpm", "--out", "out.csv", "--vars", vars],
        );
        assert!(!ok && code == Some(2), "a usage error: {vars}: {err}");
        assert!(
            err.contains(&format!("no variable called {vars};")),
            "{err}"
        );
        assert!(err.contains(says), "{err}");
        // Refused before the run: no run summary, no results file.
        assert!(!err.contains("t = 5 reached"), "{err}");
        assert!(!dir.path().join("out.csv").exists());
    }
}

#[test]
fn an_over_specifying_assign_is_named_at_its_statement_in_singular_counts() {
    let src = edit(
        &model("weir_tank.gpm"),
        "ASSIGN T.Fin := 0.4 ;",
        "ASSIGN T.Fin := 0.4 ; T.Fout := 0.1 ;",
    );
    // At `T.Fout := 0.1` (line 26, column 25), not at the balance: ASSIGNing T.Fout leaves
    // both the balance and the weir law for $T.h alone. T.Fin, also in the balance, is not the
    // cause (freeing it leaves the weir law without an unknown).
    let d = only_error(&src, "E201", 26, 25);
    let message = text(&d, "message");
    assert_eq!(
        message,
        "over-determined: the ASSIGN of `T.Fout` leaves 2 equations for 1 unknown ($T.h)"
    );
    assert!(!message.contains("T.Fin"), "{message}");
    let hint = text(&d, "hint");
    assert!(hint.contains("for 1 unknown (3 variables"), "{hint}");
    assert!(hint.contains("stop ASSIGNing `T.Fout`"), "{hint}");
    let lines: Vec<u64> = d["secondary"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["line"].as_u64().unwrap())
        .collect();
    assert_eq!(lines, [17, 19], "the balance and the weir law");
}

#[test]
fn a_process_without_initial_warns_naming_the_states_and_how_to_write_it() {
    let src = edit(&model("weir_tank.gpm"), "  INITIAL T.h = 0.2 ;\n", "");
    // A warning at the PROCESS name (line 24, column 9): the run still starts h at its TYPE
    // default, 0, as before.
    let d = only_error(&src, "E208", 24, 9);
    assert_eq!(d["severity"], "warning");
    assert_eq!(
        text(&d, "message"),
        "no INITIAL section: the state starts at its default (T.h = 0)"
    );
    assert!(text(&d, "hint").contains("`INITIAL T.h = 0 ;`, or `INITIAL STEADY_STATE`"));
    assert_eq!(d["secondary"][0]["line"], 14, "h's declaration");
    // Every model with an INITIAL section or without states has none.
    for name in [
        "weir_tank.gpm",
        "gas_header.gpm",
        "cstr_steady.gpm",
        "decay_grid.gpm",
    ] {
        assert!(check(&model(name)).is_empty(), "{name}");
    }
}

#[test]
fn a_misspelt_stdlib_use_suggests_the_embedded_file() {
    let src = edit(
        &model("pi_tank.gpm"),
        "USE \"stdlib/control.gpm\"",
        "USE \"stdlib/contrl.gpm\"",
    );
    let with_process = check(&src);
    // Also in a file of MODELs only (check compiled nothing there, so it said nothing).
    let models_only = src[..src.find("PROCESS").unwrap()].to_string();
    for diags in [with_process, check(&models_only)] {
        let e100: Vec<&Value> = diags.iter().filter(|d| d["code"] == "E100").collect();
        assert_eq!(e100.len(), 1, "{diags:#?}");
        let hint = text(e100[0], "hint");
        assert!(
            hint.starts_with("did you mean `stdlib/control.gpm`?"),
            "{hint}"
        );
        assert!(!hint.contains("relative to the importing file"), "{hint}");
    }
}

#[test]
fn an_initial_solution_beyond_a_type_bound_names_the_variable_and_the_bound() {
    // P(0) = prod(i + j) = 36288000 > 100: the bounded Newton holds G.P inside its bound and
    // the line search stalls; the message must say which variable and which bound.
    let src = edit(
        &model("decay_grid.gpm"),
        "Amount = 1.0 : -1E9 : 1E9",
        "Amount = 1.0 : -1E9 : 100",
    );
    let (ok, err, _, _) = run(&src, None, &[]);
    assert!(!ok, "{err}");
    assert!(err.contains("E401"), "{err}");
    assert!(
        err.contains("the Newton step would take G.P to 3.6288e7, past its upper bound 100"),
        "{err}"
    );
    assert!(
        err.contains("the solution may lie outside the bound"),
        "{err}"
    );
    assert!(
        err.contains("widen the bound in the variable's TYPE"),
        "{err}"
    );
}
