//! `Linearisation := "named"` with `Models := "…"`: several fixed models, the controller's own
//! linearisations at the points where the named LINEARISE tasks ran, the nearest one (scaled
//! state distance, `src/control/bank/models.rs`) used as linear MPC at each sample.
//!
//! Checks: one model taken where the controller starts is exactly linear MPC (`at_start`); with
//! two models the `<ctrl>.model` column is, at every sample, the model whose point is nearest to
//! the sampled state in the documented scaling (recomputed here from the CSV); a model is
//! available only after its task ran; bad names and options have codes.

mod control_common;
use control_common::*;

/// The CSTR example's SL-MPC process with `options` in place of its OPTIONS line.
fn cstr(options: &str) -> String {
    let src = example("cstr_mpc.gpm");
    let end = src.find("PROCESS CSTR_LMPC").unwrap();
    with_options(
        &src[..end],
        "OPTIONS Linearisation := \"every_sample\" ;  Solver := \"active_set\" ;",
        options,
    )
}

const LIN_START: &str =
    "      LINEARISE Start INPUTS R1.Tc ; OUTPUTS R1.T ; FILE \"start.json\" ; END\n";

fn before_activate(src: &str, task: &str) -> String {
    with_options(
        src,
        "      ACTIVATE TempCtl\n",
        &format!("{task}      ACTIVATE TempCtl\n"),
    )
}

#[test]
fn one_model_at_the_start_is_linear_mpc() {
    let named = before_activate(
        &cstr(
            "OPTIONS Linearisation := \"named\" ;  Models := \"Start\" ;  Solver := \"active_set\" ;",
        ),
        LIN_START,
    );
    let linear = cstr("OPTIONS Linearisation := \"at_start\" ;  Solver := \"active_set\" ;");
    let (ok, err, a, dir) = run(&named, None, &[]);
    assert!(ok, "{err}");
    assert!(dir.path().join("start.json").exists());
    let (ok, err, b, _d) = run(&linear, None, &[]);
    assert!(ok, "{err}");
    for c in ["R1.Tc", "R1.T", "R1.Ca"] {
        let d = max_diff(&a.last_per_time(c), &b.last_per_time(c));
        assert!(d < 1e-9, "{c}: {d}");
    }
    let model = a.col("TempCtl.model");
    assert!(model.iter().skip(1).all(|&m| m == 0.0), "{model:?}");
    assert!(!b.names.iter().any(|n| n == "TempCtl.model"));
}

#[test]
fn the_nearest_model_in_scaled_state_distance_is_used() {
    // Cold at the initial steady state (T ≈ 350 K); Hot after 3 min of open loop at a warmer
    // coolant; then the controller brings T back to 350 K, up to 390 K and down to 360 K.
    let src = before_activate(
        &cstr(
            "OPTIONS Linearisation := \"named\" ;  Models := \"Cold, Hot\" ;  Solver := \"active_set\" ;",
        ),
        "      LINEARISE Cold INPUTS R1.Tc ; OUTPUTS R1.T ; FILE \"cold.json\" ; END\n      \
         RESET R1.Tc := 310.0 ; END\n      CONTINUE FOR 3\n      \
         LINEARISE Hot INPUTS R1.Tc ; OUTPUTS R1.T ; FILE \"hot.json\" ; END\n",
    );
    let (ok, err, t, _d) = run(&src, None, &[]);
    assert!(ok, "{err}");
    let times = t.col("time");
    let (ca, temp, model) = (t.col("R1.Ca"), t.col("R1.T"), t.col("TempCtl.model"));
    // The models' points: the plant state where each task ran (t = 0 and t = 3).
    let at = |time: f64| times.iter().position(|&x| (x - time).abs() < 1e-9).unwrap();
    let (cold, hot) = ([ca[at(0.0)], temp[at(0.0)]], [ca[at(3.0)], temp[at(3.0)]]);
    assert!(hot[1] - cold[1] > 10.0, "{cold:?} {hot:?}");
    let scale = [(hot[0] - cold[0]).abs(), (hot[1] - cold[1]).abs()];
    let d = |p: [f64; 2], x: [f64; 2]| {
        ((x[0] - p[0]) / scale[0]).powi(2) + ((x[1] - p[1]) / scale[1]).powi(2)
    };
    // Each sample's first row (the state the controller saw; the next row at that time has
    // the new move) carries the model used from that sample on.
    let mut checked = [0, 0];
    for k in 1..times.len() {
        let sample = ((times[k] / 0.05).round() - times[k] / 0.05).abs() < 1e-6;
        let first_row_of_time = times[k] != times[k - 1];
        if !(sample && first_row_of_time) || k + 1 == times.len() || times[k + 1] != times[k] {
            continue;
        }
        let x = [ca[k], temp[k]];
        let used = model[k + 1];
        let expected = if d(cold, x) <= d(hot, x) { 0.0 } else { 1.0 };
        assert_eq!(used, expected, "t = {}: x = {x:?}", times[k]);
        checked[expected as usize] += 1;
    }
    assert!(checked[0] > 50 && checked[1] > 20, "{checked:?}");
}

#[test]
fn named_models_are_checked() {
    let named = |models: &str| {
        cstr(&format!(
            "OPTIONS Linearisation := \"named\" ;  Models := \"{models}\" ;  Solver := \"active_set\" ;"
        ))
    };
    // Not a LINEARISE task of the schedule.
    expect_error(
        &before_activate(&named("Start, Strat"), LIN_START),
        "E414",
        "Models names `Strat`, which is not a LINEARISE task",
    );
    expect_error(
        &named("Start"),
        "E414",
        "the schedule has no LINEARISE task",
    );
    expect_error(
        &cstr("OPTIONS Linearisation := \"named\" ;  Solver := \"active_set\" ;"),
        "E411",
        "needs Models",
    );
    expect_error(
        &cstr("OPTIONS Models := \"Start\" ;  Solver := \"active_set\" ;"),
        "E411",
        "Models is only used with Linearisation := \"named\"",
    );
    expect_error(
        &before_activate(&named("Start, Start"), LIN_START),
        "E411",
        "`Start` is named twice",
    );
    // The task exists but runs only after the controller's first sample.
    let late = with_options(
        &named("Start"),
        "      RESET TempCtl.Tsp := 360.0 ; END\n",
        &format!("{LIN_START}      RESET TempCtl.Tsp := 360.0 ; END\n"),
    );
    let (ok, err, _t, _d) = run(&late, None, &[]);
    assert!(!ok, "should fail");
    assert!(
        err.contains("none of its models (Start) has been linearised yet"),
        "{err}"
    );
}
