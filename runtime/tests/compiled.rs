//! End to end from `.gpm` source: the compiler's DAE through [`CompiledDae`] and the schedule
//! runner, against published and analytic references.
#![allow(clippy::excessive_precision)] // reference values are quoted digit for digit

use common::ROBERTSON_REFERENCE;
use gmpc_compiler::{CompiledProcess, Library, compile};
use gmpc_runtime::{
    CompiledDae, RunError, RunEvent, RunOutcome, RunSettings, SemiExplicitDae, SimError, run,
};

fn case(name: &str) -> String {
    let path = format!("{}/../tests/cases/{name}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn compiled(name: &str, text: &str) -> CompiledProcess {
    let mut lib = Library::new();
    lib.add(name.to_string(), text.to_string());
    compile(&lib, None).unwrap_or_else(|d| panic!("{name} does not compile: {d:?}"))
}

fn simulate(process: &CompiledProcess) -> (RunOutcome, Vec<(f64, String)>) {
    let model = CompiledDae::new(&process.dae).expect("adapter");
    let settings = RunSettings::from_procedure(&process.procedure).expect("settings");
    let mut messages = Vec::new();
    let outcome = run(&model, &process.procedure, &settings, &mut |e| {
        if let RunEvent::Message(t, m) = e {
            messages.push((t, m.to_string()));
        }
    });
    (outcome, messages)
}

fn column(o: &RunOutcome, name: &str) -> Vec<f64> {
    o.trajectory
        .column(name)
        .unwrap_or_else(|| panic!("no column {name}: {:?}", o.trajectory.names()))
}

#[test]
fn robertson_from_gpm_matches_reference_to_1e_6() {
    let p = compiled("robertson.gpm", &case("robertson.gpm"));
    let (o, _) = simulate(&p);
    assert!(o.error.is_none(), "{:?}", o.error);
    let tr = &o.trajectory;
    let cols = ["R.y1", "R.y2", "R.y3"].map(|n| tr.column_index(n).expect(n));
    let mut worst: f64 = 0.0;
    // t = 0.4 … 4e10 (the last reference, 1e11, is beyond this schedule).
    for &(t, reference) in &ROBERTSON_REFERENCE[..12] {
        let k = tr
            .times()
            .iter()
            .position(|&s| (s - t).abs() <= 1e-12 * t)
            .unwrap_or_else(|| panic!("no row at t = {t}: {:?}", tr.times()));
        for (c, r) in cols.iter().zip(reference) {
            worst = worst.max((tr.row(k)[*c] - r).abs() / r.abs());
        }
    }
    assert!(worst < 1e-6, "max relative error {worst:e}");
    // The initial row: y3 from the algebraic equation, y' from the implicit residual.
    assert_eq!(tr.row(0)[cols[2]], 0.0);
    let dy1 = column(&o, "$R.y1")[0];
    assert!((dy1 + 0.04).abs() < 1e-14, "$y1(0) = {dy1}");
    // Work pinned (measured 2026-12-15: 3 191 steps, 58 Jacobians, 255 LUs). With the
    // derivative unknowns w = x' in the error test this took 15 479 steps, 318 Jacobians and
    // 10 701 LUs (~4.5x the hand-written semi-explicit form, runtime/tests/robertson.rs);
    // CompiledDae now leaves them out (SemiExplicitDae::in_error_test, issue 4).
    let s = o.statistics;
    assert!((2_500..4_500).contains(&s.steps), "{s:?}");
    assert!(s.jacobian_evaluations < 100, "{s:?}");
}

/// h(t) of `A h' = Fin - k h` from `h0` over `dt`.
fn tank(h0: f64, fin: f64, dt: f64) -> f64 {
    let (a, k) = (2.0, 0.5);
    fin / k + (h0 - fin / k) * (-k * dt / a).exp()
}

#[test]
fn tank_reset_until_and_stop_follow_the_analytic_solution() {
    let p = compiled("tank_reset.gpm", &case("tank_reset.gpm"));
    let (o, messages) = simulate(&p);
    assert!(o.error.is_none(), "{:?}", o.error);
    assert!(o.stopped, "STOP ends the run");
    assert_eq!(messages, vec![(5.0, "inflow stepped".to_string())]);
    let (t, h, fin) = (o.trajectory.times(), column(&o, "T.h"), column(&o, "T.Fin"));
    let h5 = tank(1.0, 1.0, 5.0);
    // Root of h = 2.5 after the step: 3 + (h5 - 3) exp(-(t - 5) / 4) = 2.5.
    let t_root = 5.0 + 4.0 * ((3.0 - h5) / 0.5).ln();
    for k in 0..t.len() {
        let before = t[k] < 5.0 || (t[k] == 5.0 && fin[k] == 1.0);
        let exact = if before {
            tank(1.0, 1.0, t[k])
        } else {
            tank(h5, 1.5, t[k] - 5.0)
        };
        assert!(
            (h[k] - exact).abs() < 1e-7,
            "t = {}: h = {} vs {exact}",
            t[k],
            h[k]
        );
        assert_eq!(fin[k], if before { 1.0 } else { 1.5 }, "t = {}", t[k]);
    }
    // Two rows at the RESET (before and after), the event row at the root, and the run ends
    // 2 after it (STOP skips the last CONTINUE FOR 100).
    assert_eq!(t.iter().filter(|&&s| s == 5.0).count(), 2);
    // The root's time is as accurate as h at RelTol 1e-9: an error of rtol·h = 2.5e-9 in h
    // moves it by 2.5e-9 / h'(t_root) = 2.5e-9 / 0.125 = 2e-8 (measured: 2.1e-8).
    let event = t
        .iter()
        .position(|&s| (s - t_root).abs() < 5e-8)
        .unwrap_or_else(|| panic!("no row at the root {t_root}: {t:?}"));
    assert!((h[event] - 2.5).abs() < 1e-9, "h at the root {}", h[event]);
    assert!((o.time - (t_root + 2.0)).abs() < 5e-8, "end {}", o.time);
    // The reporting grid stays anchored at 0 after the off-grid event.
    assert!(t.contains(&9.0) && t.contains(&10.5), "{t:?}");
}

#[test]
fn cstr_open_loop_starts_at_steady_state_and_responds_to_the_disturbance() {
    let p = compiled("cstr_open_loop.gpm", &case("cstr_open_loop.gpm"));
    let (o, _) = simulate(&p);
    assert!(o.error.is_none(), "{:?}", o.error);
    let (t, temp, tf) = (
        o.trajectory.times(),
        column(&o, "R1.T"),
        column(&o, "R1.Tf"),
    );
    let dt = column(&o, "$R1.T");
    assert!(dt[0].abs() < 1e-8, "STEADY_STATE: $T(0) = {}", dt[0]);
    // The Tc = 300 K operating point (T = 350 K, Ca = 0.5) is the open-loop *unstable* steady
    // state of this CSTR (why it needs a controller): it holds while the rounding perturbation
    // grows, then the reactor falls to the stable low-temperature state.
    for k in 0..t.len() {
        if t[k] <= 3.0 {
            assert!(
                (temp[k] - 350.0055286902).abs() < 1e-6,
                "t = {}: {}",
                t[k],
                temp[k]
            );
        }
    }
    let at20 = t.iter().position(|&s| s == 20.0).expect("row at the RESET");
    // When it leaves the unstable state is set by round-off and integration error, not by the
    // model (with the derivative unknowns in the error test it had fallen below 330 K by
    // t = 20; without, it still holds there): either is right, a state in between is not.
    let holds = (temp[at20] - 350.0055286902).abs() < 1e-3;
    assert!(temp[at20] < 330.0 || holds, "at t = 20: {}", temp[at20]);
    let last = t.len() - 1;
    assert!(
        (t[last] - 40.0).abs() < 1e-9,
        "CONTINUE UNTIL TIME > 40 ends at {}",
        t[last]
    );
    assert_eq!(tf[last], 355.0);
    // Either way the disturbance ends on the stable low-temperature state of Tf = 355 K,
    // about 5 K hotter than that of Tf = 350 K (≈ 325 K) and settled.
    assert!(
        (temp[last] - 329.887).abs() < 0.01,
        "the low steady state of the hotter feed: {}",
        temp[last]
    );
    assert!(dt[last].abs() < 1e-3, "settled: $T = {}", dt[last]);
}

#[test]
fn jacobian_matches_central_differences_on_the_cstr() {
    let p = compiled("cstr_open_loop.gpm", &case("cstr_open_loop.gpm"));
    let model = CompiledDae::new(&p.dae).unwrap();
    let n = model.n_differential() + model.n_algebraic();
    let y: Vec<f64> = (0..n)
        .map(|i| [0.4, 340.0, 0.1, -3.0, 2.0, 1.0, 0.2][i % 7])
        .collect();
    let u = p.dae.input_values.clone();
    let pattern = model.jacobian_pattern();
    let mut values = vec![0.0; pattern.len()];
    model.jacobian_values(0.0, &y, &u, &mut values);
    let (mut plus, mut minus) = (vec![0.0; n], vec![0.0; n]);
    let mut dense = vec![vec![0.0; n]; n];
    for j in 0..n {
        let h = 1e-6 * y[j].abs().max(1.0);
        let mut yp = y.clone();
        yp[j] += h;
        model.residual(0.0, &yp, &u, &mut plus);
        yp[j] -= 2.0 * h;
        model.residual(0.0, &yp, &u, &mut minus);
        for i in 0..n {
            dense[i][j] = (plus[i] - minus[i]) / (2.0 * h);
        }
    }
    for (&(i, j), &v) in pattern.iter().zip(&values) {
        let fd = dense[i][j];
        assert!(
            (v - fd).abs() <= 1e-6 * fd.abs().max(1.0),
            "({i}, {j}) {} wrt {}: {v} vs {fd}",
            model.equation_name(i),
            model.variable_name(j)
        );
        dense[i][j] = 0.0;
    }
    for (i, row) in dense.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            assert!(v.abs() < 1e-6, "({i}, {j}) = {v} is outside the pattern");
        }
    }
}

#[test]
fn failed_initialisation_names_the_block_and_keeps_no_rows() {
    let p = compiled("init_fail.gpm", &case("init_fail.gpm"));
    let (o, _) = simulate(&p);
    let Some(RunError::Simulation { error, task: None }) = &o.error else {
        panic!("expected an initialisation error, got {:?}", o.error)
    };
    let SimError::Init(e) = &**error else {
        panic!("expected an initialisation error, got {error:?}")
    };
    assert_eq!(e.variables, vec!["M.z".to_string()], "{e}");
    assert!(e.residual_norm >= 1.0, "{e}");
    assert!(
        e.to_string().contains("z * M.z") || e.to_string().contains("M.z"),
        "{e}"
    );
    assert!(o.trajectory.is_empty());
}

#[test]
fn nan_residual_stops_with_the_rows_up_to_the_failure() {
    let p = compiled("nan_residual.gpm", &case("nan_residual.gpm"));
    let (o, _) = simulate(&p);
    let Some(RunError::Simulation { error, task }) = &o.error else {
        panic!("expected a simulation error, got {:?}", o.error)
    };
    assert!(task.is_some(), "the failing task is named");
    let SimError::NonFiniteResidual { time, equation, .. } = &**error else {
        panic!("expected a non-finite residual, got {error:?}")
    };
    assert!((time - 1.0).abs() < 1e-6, "fails where x crosses 0: {time}");
    assert!(equation.contains("SQRT(M.x)"), "{equation}");
    assert_eq!(
        o.trajectory.times(),
        &[0.0, 0.25, 0.5, 0.75, 1.0][..o.trajectory.len()]
    );
    assert!(o.trajectory.len() >= 4, "rows up to the failure kept");
}

#[test]
fn until_that_never_triggers_is_bounded_by_end_time() {
    let p = compiled("until_never.gpm", &case("until_never.gpm"));
    let (o, _) = simulate(&p);
    let Some(RunError::UntilNeverTriggered {
        condition,
        end_time,
        ..
    }) = &o.error
    else {
        panic!("expected UntilNeverTriggered, got {:?}", o.error)
    };
    assert_eq!(*end_time, 20.0);
    assert!(condition.contains("T.h"), "{condition}");
    assert_eq!(o.trajectory.len(), 21, "rows 0, 1, …, 20 kept");
    let h = column(&o, "T.h");
    assert!((h[20] - tank(1.0, 1.0, 20.0)).abs() < 1e-6);
}

#[test]
fn controller_tasks_are_refused_before_the_run() {
    let text = std::fs::read_to_string(format!(
        "{}/../examples/cstr.gpm",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let p = compiled("cstr.gpm", &text);
    let (o, _) = simulate(&p);
    let Some(RunError::Unsupported { task, .. }) = &o.error else {
        panic!("expected Unsupported, got {:?}", o.error)
    };
    // LINEARISE runs in the runtime; the first task refused without a controller hook is ACTIVATE.
    assert_eq!(*task, "ACTIVATE of a CONTROLLER");
    assert!(o.trajectory.is_empty(), "nothing ran");
}

#[test]
fn solution_parameters_are_validated() {
    let text = case("tank_reset.gpm").replace("RelTol := 1E-9", "Solver := \"euler\"");
    let p = compiled("bad_solver.gpm", &text);
    let err = RunSettings::from_procedure(&p.procedure).unwrap_err();
    assert!(
        err.to_string().contains("unknown solver \"euler\""),
        "{err}"
    );
    let p = compiled("tank_reset.gpm", &case("tank_reset.gpm"));
    let s = RunSettings::from_procedure(&p.procedure).unwrap();
    assert_eq!(
        (s.simulation.rtol, s.simulation.atol, s.reporting_interval),
        (1e-9, 1e-12, 0.5)
    );
    assert_eq!(s.end_time, gmpc_runtime::DEFAULT_END_TIME);
}

#[path = "common/mod.rs"]
mod common;

/// The derivatives-as-unknowns bridge against the hand-written semi-explicit Robertson, one
/// advance to 4e10 at rtol 1e-6 / atol 1e-10: same answer, and the extra work pinned.
#[test]
fn bridge_matches_the_hand_written_form_and_its_cost_is_pinned() {
    use gmpc_runtime::{InitSpec, SimulationOptions, Simulator};
    let options = || SimulationOptions {
        rtol: 1e-6,
        atol: 1e-10,
        ..Default::default()
    };
    let p = compiled("robertson.gpm", &case("robertson.gpm"));
    let model = CompiledDae::new(&p.dae).unwrap();
    let y0 = [1.0, 0.0, -0.04, 0.04, 0.0];
    let mut bridged =
        Simulator::new(&model, 0.0, &y0, &[], &InitSpec::fixed(2), None, options()).unwrap();
    bridged.advance_to(4e10).unwrap();
    let hand_model = common::Robertson;
    let mut hand = Simulator::new(
        &hand_model,
        0.0,
        &[1.0, 0.0, 0.0],
        &[],
        &InitSpec::fixed(2),
        None,
        options(),
    )
    .unwrap();
    hand.advance_to(4e10).unwrap();
    let (b, h) = (bridged.state(), hand.state());
    let reference = ROBERTSON_REFERENCE[11].1;
    for (v, r) in [
        (b[0], reference[0]),
        (h[0], reference[0]),
        (b[4], reference[2]),
    ] {
        assert!((v - r).abs() < 1e-2 * r, "{v} vs {r}");
    }
    let (sb, sh) = (bridged.statistics(), hand.statistics());
    eprintln!("bridged {sb:?}\nhand-written {sh:?}");
    // Measured 2026-12-15: 820 steps / 20 Jacobians bridged, 678 / 19 hand-written (the x'
    // unknowns enter the error test). At rtol 1e-10 / atol 1e-15 the gap grows to ~4.5x steps.
    assert!(
        2 * sb.steps <= 3 * sh.steps,
        "bridged {sb:?} vs hand-written {sh:?}"
    );
    assert!(
        sb.jacobian_evaluations <= 2 * sh.jacobian_evaluations,
        "{sb:?} vs {sh:?}"
    );
}

/// An INITIAL equation in a derivative (`$h = 0`) fixes the state through the model equations:
/// the initial system is solved in all of `[x; x'; z]`.
#[test]
fn initial_equation_in_a_derivative_gives_the_steady_level() {
    let text = case("tank_reset.gpm").replace("INITIAL T.h = 1.0 ;", "INITIAL $T.h = 0 ;");
    let p = compiled("tank_derivative_initial.gpm", &text);
    let (o, _) = simulate(&p);
    assert!(o.error.is_none(), "{:?}", o.error);
    let (h, dh) = (column(&o, "T.h"), column(&o, "$T.h"));
    assert!((h[0] - 2.0).abs() < 1e-12, "h(0) = Fin / k: {}", h[0]);
    assert!(dh[0].abs() < 1e-12);
    assert!(
        (h[1] - 2.0).abs() < 1e-9,
        "stays at steady state until the RESET"
    );
}

#[test]
fn switched_if_conditions_are_counted() {
    let p = compiled("cstr_open_loop.gpm", &case("cstr_open_loop.gpm"));
    assert_eq!(CompiledDae::new(&p.dae).unwrap().n_switched_conditions(), 0);
    let text = case("tank_reset.gpm").replace(
        "    Fout = k * h ;",
        "    IF h > 1.5 THEN\n      Fout = 0.8 * k * h ;\n    ELSE\n      Fout = k * h ;\n    END",
    );
    let p = compiled("tank_if.gpm", &text);
    assert_eq!(CompiledDae::new(&p.dae).unwrap().n_switched_conditions(), 1);
}
