//! The generated active-set C controller (`generate_active_set`) against the Rust condensed
//! active set and clarabel: on 200 closed-loop states each of AFTI-16 (T = 10), the exothermic
//! CSTR linearised at its steady state (input, rate and temperature bounds active), a double
//! integrator whose Δu, u and y bounds are all active, soft-bounded AFTI-16 (Relaxed samples),
//! a move-blocked random system with an affine term and a linearisation point, the C moves
//! equal the Rust moves and clarabel's to 1e-8 of the move scale, with the same statuses (also
//! with cold starts and without periodic factor rebuilds, and with a rebuild every 3 steps). An
//! infeasible sample, a degenerate QP (coinciding rate and input bounds), an iteration budget of
//! one and a non-finite input return the right status codes.
//!
//! All controllers of this file are built by one gcc run into one executable (a dispatching
//! `main`, controller name in argv[1]), shared by the tests. gcc is required on this machine and
//! in CI; without it the C tests print a clear skip message.

// Index loops over matrices and their rows read as the formulas they check.
#![allow(clippy::needless_range_loop)]

use gmpc_mpc::clarabel::{ClarabelMpc, ClarabelSettings};
use gmpc_mpc::codegen::{ControllerSpec, generate_active_set};
use gmpc_mpc::condensed::{CondensedSolver, Settings};
use gmpc_mpc::problem::SoftOutputs;
use gmpc_mpc::test_problems::{afti16, diag, double_integrator, random_system};
use gmpc_mpc::{MpcProblem, MpcSolver, SolveStatus};
use std::path::{Path, PathBuf};

mod codegen_common;
use codegen_common::{
    Record, Reply, gcc_available, gcc_build, lin_or_zero, parse_reply, record_line, run_piped,
};
use std::sync::OnceLock;

const STEPS: usize = 200;
/// Moves agree to this fraction of max(1, ‖ΔU‖∞).
const TOL: f64 = 1e-8;

/// One generated controller of this file.
struct Case {
    spec: ControllerSpec,
    settings: Settings,
}

fn case(spec: ControllerSpec) -> Case {
    Case {
        spec,
        settings: Settings::default(),
    }
}

fn named(name: &str, p: MpcProblem) -> ControllerSpec {
    ControllerSpec::new(name, p, gmpc_mpc::cdal::Settings::default())
}

/// The exothermic CSTR of `examples/cstr_mpc.gpm` (states Ca, T; input Tc; output T) linearised
/// analytically at its steady state T = 350 K, Euler at Ts = 0.05 min, horizon 20, weights and
/// bounds of the example (|ΔTc| ≤ 5, 250 ≤ Tc ≤ 350) plus T ≤ 352 K, in absolute variables via
/// the linearisation point.
fn cstr_spec() -> ControllerSpec {
    let (v, k0, eor, dh, rcp, ua, f, caf, tf) =
        (0.1, 7.2e10, 8750.0, -5.0e4, 239.0, 50.0, 0.1, 1.0, 350.0);
    let t: f64 = 350.0;
    let k = k0 * (-eor / t).exp();
    let ca = f / v * caf / (f / v + k);
    let tc = t - (f / v * (tf - t) - dh / rcp * k * ca) / (ua / (rcp * v));
    let dk = k * eor / (t * t);
    let a = [
        [-f / v - k, -dk * ca],
        [-dh / rcp * k, -f / v - dh / rcp * dk * ca - ua / (rcp * v)],
    ];
    let ts = 0.05;
    let mut p = random_system(2, 1, 1, 20, 0.5, 3);
    p.Ad = faer::Mat::from_fn(2, 2, |i, j| f64::from(u8::from(i == j)) + ts * a[i][j]);
    p.Bd = faer::Mat::from_fn(2, 1, |i, _| if i == 1 { ts * ua / (rcp * v) } else { 0.0 });
    p.Cd = faer::Mat::from_fn(1, 2, |_, j| if j == 1 { 1.0 } else { 0.0 });
    p.e = vec![0.0; 2];
    p.Wy = diag(&[1.0]);
    p.Wdu = diag(&[0.01]);
    p.x0 = vec![0.0; 2];
    p.u_prev = vec![0.0];
    // Set point 354 K first (beyond T ≤ 352 K; the initial state is the steady state), then
    // 302 K (see the test; the coolant saturates).
    p.dr = vec![4.0];
    p.du_min = vec![-5.0];
    p.du_max = vec![5.0];
    p.u_min = vec![250.0 - tc];
    p.u_max = vec![350.0 - tc];
    p.y_min = vec![f64::NEG_INFINITY];
    p.y_max = vec![352.0 - t];
    let mut spec = named("cstr", p);
    spec.x_lin = vec![ca, t];
    spec.u_lin = vec![tc];
    spec.y_lin = vec![t];
    spec
}

/// The double integrator with |Δu| ≤ 0.5, |u| ≤ 1, position ≤ 0.9 (all active on the way).
fn integrator_spec() -> ControllerSpec {
    named("integ", double_integrator(15))
}

fn soft_afti_spec() -> ControllerSpec {
    let mut p = afti16(10);
    p.soft = Some(SoftOutputs::uniform(2, 0.5, 1.0));
    named("afti_soft", p)
}

/// A random stable system with e ≠ 0, dense Cd, a linearisation point and move blocking (seed 7:
/// its loop meets Givens entries of ~1e-165 whose squares underflow, `rotation_norm`).
fn blocked_random_spec() -> ControllerSpec {
    let mut p = random_system(4, 2, 2, 8, 0.95, 7);
    p.control_horizon = Some(3);
    let mut spec = named("rnd_blocked", p);
    spec.x_lin = vec![350.0, 0.5, -2.0, 1e-3];
    spec.u_lin = vec![300.0, 0.1];
    spec.y_lin = vec![10.0, -4.0];
    spec
}

/// Rate bound equal to the input bound and u₋₁ = 0: the first move's bound and the first
/// cumulative-input row coincide (a degenerate working set when the input saturates).
fn degenerate_spec() -> ControllerSpec {
    let mut p = double_integrator(10);
    p.du_min = vec![-1.0];
    p.du_max = vec![1.0];
    p.dr = vec![5.0];
    p.y_max = vec![f64::INFINITY];
    named("degen", p)
}

fn one_iteration_case() -> Case {
    let mut settings = Settings::default();
    settings.active_set.max_iterations = 1;
    Case {
        spec: named("afti_one_iter", afti16(10)),
        settings,
    }
}

/// Cold starts (no warm start) and no periodic rebuild of the factors; and a rebuild every
/// 3 warm steps (the default is every 100).
fn setting_cases() -> Vec<Case> {
    let mut cold = Settings {
        cold_start: true,
        ..Settings::default()
    };
    cold.active_set.refactor_period = 0;
    let mut frequent = Settings::default();
    frequent.active_set.refactor_period = 3;
    // The generated C factors the working set in the dense J form at every size; the Rust
    // reference of these two cases runs the range-space form (the default from 64 variables).
    let mut range_form = Settings::default();
    range_form.active_set.range_form_from = 0;
    vec![
        Case {
            spec: named("afti16_range", afti16(10)),
            settings: range_form,
        },
        Case {
            spec: cstr_spec_named("cstr_range"),
            settings: range_form,
        },
        Case {
            spec: cstr_spec_named("cstr_cold"),
            settings: cold,
        },
        Case {
            spec: cstr_spec_named("cstr_refactor3"),
            settings: frequent,
        },
    ]
}

fn cstr_spec_named(name: &str) -> ControllerSpec {
    let mut spec = cstr_spec();
    spec.name = name.into();
    spec
}

/// A soft-bounded CSTR sample whose optimum pins every move (`tests/condensed_ill_posed.rs`),
/// in the open-loop basis (the C has no other; its conditioning bound is 1.8e14).
fn pinned_runaway_case() -> Case {
    let text = r#"{"Ad":[[0.6991657792900312,-0.004963533089375808],[42.01552734518176,1.729191022881968]],"Bd":[[0.0],[0.20920502092050208]],"Cd":[[0.0,1.0]],"Wdu":[[0.1]],"Wy":[[1.0]],"control_horizon":8,"dr":[-5.0434506805037245],"du_max":[1.0],"du_min":[-1.0],"e":[-0.010149420451877798,-0.11970505197243997],"horizon":40,"soft":{"l1":[1000.0],"quadratic":[1.0]},"u_max":[59.262733397521345],"u_min":[-40.737266602478655],"u_prev":[0.0],"x0":[0.0,0.0],"y_max":[39.956549319496276],"y_min":[null]}"#;
    Case {
        spec: named("pinned", gmpc_mpc::file::parse_problem(text).unwrap()),
        settings: Settings {
            stabilise_above: f64::INFINITY,
            ..Settings::default()
        },
    }
}

/// AFTI-16 solved unconstrained (no violated constraint is ever added: primal tolerance 1e300)
/// and reported `NumericalError` when that optimum violates a bound by more than 0.5 — a
/// deterministic way to a numerical error after a solved sample, in C and Rust alike.
fn unconstrained_afti_case() -> Case {
    let mut settings = Settings::default();
    settings.active_set.primal_tolerance = 1e300;
    settings.active_set.accuracy_tolerance = 0.5;
    Case {
        spec: named("afti_unc", afti16(10)),
        settings,
    }
}

fn all_cases() -> Vec<Case> {
    vec![
        case(named("afti16", afti16(10))),
        pinned_runaway_case(),
        unconstrained_afti_case(),
        case(cstr_spec()),
        case(integrator_spec()),
        case(soft_afti_spec()),
        case(blocked_random_spec()),
        case(degenerate_spec()),
        one_iteration_case(),
    ]
    .into_iter()
    .chain(setting_cases())
    .collect()
}

fn find_case(name: &str) -> Case {
    all_cases()
        .into_iter()
        .find(|c| c.spec.name == name)
        .expect("a case of this file")
}

/// The dispatching main: `exe NAME` reads records `x u_prev r` (or `reset`) for controller
/// NAME and prints `status iterations u moves` per record.
fn dispatch_main(names: &[String]) -> String {
    let mut c = String::from("#include <stdio.h>\n#include <string.h>\n");
    for n in names {
        c.push_str(&format!("#include \"{n}_mpc.h\"\n"));
    }
    c.push_str(
        "struct ctl {\n    const char *name;\n    int nx, nu, ny, nh;\n\
         \x20   int (*step)(const double *, const double *, const double *, double *);\n\
         \x20   void (*reset)(void);\n    const double *(*moves)(void);\n    long (*iters)(void);\n};\n\
         static const struct ctl CTLS[] = {\n",
    );
    for n in names {
        let u = n.to_ascii_uppercase();
        c.push_str(&format!(
            "    {{\"{n}\", {u}_MPC_NX, {u}_MPC_NU, {u}_MPC_NY, {u}_MPC_NH, {n}_mpc_step, \
             {n}_mpc_reset, {n}_mpc_moves, {n}_mpc_iterations}},\n"
        ));
    }
    c.push_str(&format!(
        "}};\n#define NCTL {}\n{}",
        names.len(),
        r#"int main(int argc, char **argv)
{
    static double all[256], u[64];
    char word[64];
    const struct ctl *c = 0;
    int i, n;
    for (i = 0; i < NCTL; ++i) {
        if (argc > 1 && strcmp(argv[1], CTLS[i].name) == 0) {
            c = &CTLS[i];
        }
    }
    if (!c) {
        return 2;
    }
    for (;;) {
        n = 0;
        while (n < c->nx + c->nu + c->ny) {
            if (scanf("%63s", word) != 1) {
                return 0;
            }
            if (strcmp(word, "reset") == 0) {
                c->reset();
            } else if (sscanf(word, "%lf", &all[n]) == 1) {
                n++;
            } else {
                return 3;
            }
        }
        i = c->step(all, all + c->nx, all + c->nx + c->nu, u);
        printf("%d %ld", i, c->iters());
        for (i = 0; i < c->nu; ++i) {
            printf(" %.17g", u[i]);
        }
        for (i = 0; i < c->nh * c->nu; ++i) {
            printf(" %.17g", c->moves()[i]);
        }
        printf("\n");
        fflush(stdout);
    }
}
"#
    ));
    c
}

/// Generates every controller of the file and builds them with one strict gcc run; `None`
/// (with a message) without gcc.
fn executable() -> Option<&'static Path> {
    static EXE: OnceLock<Option<PathBuf>> = OnceLock::new();
    EXE.get_or_init(|| {
        if !gcc_available() {
            return None;
        }
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("codegen_active_set");
        std::fs::create_dir_all(&dir).unwrap();
        let mut names = Vec::new();
        let mut sources = Vec::new();
        for c in all_cases() {
            let code = generate_active_set(&c.spec, &c.settings).expect("generation succeeds");
            std::fs::write(dir.join(&code.header_name), &code.header).unwrap();
            std::fs::write(dir.join(&code.source_name), &code.source).unwrap();
            sources.push(dir.join(&code.source_name));
            names.push(c.spec.name.clone());
        }
        std::fs::write(dir.join("main.c"), dispatch_main(&names)).unwrap();
        let exe = dir.join("controllers");
        gcc_build(&sources, &dir.join("main.c"), &exe);
        Some(exe)
    })
    .as_deref()
}

/// Runs controller `name` on `input` (record lines); one reply per record.
fn run_c(name: &str, input: &str, nu: usize) -> Vec<Reply> {
    let exe = executable().expect("checked by the caller");
    run_piped(exe, &[name], input)
        .lines()
        .map(|line| parse_reply(line, nu))
        .collect()
}

/// The deviation problem of a record (as the C entry point defines it).
fn deviation_problem(spec: &ControllerSpec, rec: &Record) -> MpcProblem {
    let mut p = spec.problem.clone();
    let p0 = &spec.problem;
    let (xl, ul, yl) = (
        lin_or_zero(&spec.x_lin, p0.nx()),
        lin_or_zero(&spec.u_lin, p0.nu()),
        lin_or_zero(&spec.y_lin, p0.ny()),
    );
    p.x0 = rec.x.iter().zip(&xl).map(|(a, b)| a - b).collect();
    p.u_prev = rec.u_prev.iter().zip(&ul).map(|(a, b)| a - b).collect();
    p.dr = rec.r.iter().zip(&yl).map(|(a, b)| a - b).collect();
    p
}

fn c_status(s: SolveStatus) -> i32 {
    match s {
        SolveStatus::Solved => 0,
        SolveStatus::MaxIterations => 1,
        SolveStatus::Infeasible => 2,
        SolveStatus::Relaxed => 4,
        _ => 3,
    }
}

/// The Rust condensed solver on one record (warm state in `solver`).
fn rust_reply(spec: &ControllerSpec, solver: &mut CondensedSolver, rec: &Record) -> Reply {
    let p = deviation_problem(spec, rec);
    let ul = lin_or_zero(&spec.u_lin, p.nu());
    let sol = solver.solve(&p);
    Reply {
        status: c_status(sol.status),
        iterations: sol.info.iterations,
        u: (0..p.nu())
            .map(|j| ul[j] + (p.u_prev[j] + sol.du[j]))
            .collect(),
        moves: sol.du.clone(),
    }
}

/// The Rust closed loop (plant = model, absolute values), with the reference `r0` (absolute;
/// default y_lin + dr) for the first half and `r1` after.
fn rust_loop(c: &Case, r1_scale: f64) -> (Vec<Record>, Vec<Reply>) {
    let spec = &c.spec;
    let p = &spec.problem;
    let (xl, ul, yl) = (
        lin_or_zero(&spec.x_lin, p.nx()),
        lin_or_zero(&spec.u_lin, p.nu()),
        lin_or_zero(&spec.y_lin, p.ny()),
    );
    let mut solver = CondensedSolver::new(p, c.settings).unwrap();
    let mut x: Vec<f64> = (0..p.nx()).map(|i| xl[i] + p.x0[i]).collect();
    let mut u: Vec<f64> = (0..p.nu()).map(|j| ul[j] + p.u_prev[j]).collect();
    let (mut recs, mut replies) = (Vec::new(), Vec::new());
    for t in 0..STEPS {
        let scale = if t < STEPS / 2 { 1.0 } else { r1_scale };
        let rec = Record {
            x: x.clone(),
            u_prev: u.clone(),
            r: (0..p.ny()).map(|k| yl[k] + scale * p.dr[k]).collect(),
        };
        let reply = rust_reply(spec, &mut solver, &rec);
        // x⁺ = x_lin + Ad (x − x_lin) + Bd (u − u_lin) + e.
        x = (0..p.nx())
            .map(|i| {
                let mut s = p.e[i];
                for k in 0..p.nx() {
                    s += p.Ad[(i, k)] * (x[k] - xl[k]);
                }
                for k in 0..p.nu() {
                    s += p.Bd[(i, k)] * (reply.u[k] - ul[k]);
                }
                xl[i] + s
            })
            .collect();
        u.clone_from(&reply.u);
        recs.push(rec);
        replies.push(reply);
    }
    (recs, replies)
}

/// max |a − b| / max(1, ‖b‖∞).
fn move_error(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

/// The largest violation of the Δu, u and y bounds by the moves of a deviation problem.
fn max_violation(p: &MpcProblem, moves: &[f64]) -> f64 {
    let (nx, nu, ny) = (p.nx(), p.nu(), p.ny());
    let over = |v: f64, lo: f64, hi: f64| (lo - v).max(v - hi).max(0.0);
    let mut worst = 0.0f64;
    let mut x = p.x0.clone();
    let mut u = p.u_prev.clone();
    for t in 0..p.horizon {
        for c in 0..nu {
            let d = moves[t * nu + c];
            worst = worst.max(over(d, p.du_min[c], p.du_max[c]));
            u[c] += d;
            worst = worst.max(over(u[c], p.u_min[c], p.u_max[c]));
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
            worst = worst.max(over(y, p.y_min[r], p.y_max[r]));
        }
    }
    worst
}

/// Which kinds of bound are active (within 1e-7) in the Rust moves of a record: (Δu, u, y).
fn active_kinds(spec: &ControllerSpec, rec: &Record, moves: &[f64]) -> (bool, bool, bool) {
    let p = deviation_problem(spec, rec);
    let (nx, nu, ny) = (p.nx(), p.nu(), p.ny());
    let near = |v: f64, b: f64| b.is_finite() && (v - b).abs() < 1e-7;
    let (mut du_act, mut u_act, mut y_act) = (false, false, false);
    let mut x = p.x0.clone();
    let mut u = p.u_prev.clone();
    for t in 0..p.horizon {
        for c in 0..nu {
            let d = moves[t * nu + c];
            du_act |= near(d, p.du_min[c]) || near(d, p.du_max[c]);
            u[c] += d;
            u_act |= near(u[c], p.u_min[c]) || near(u[c], p.u_max[c]);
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
            y_act |= near(y, p.y_min[r]) || near(y, p.y_max[r]);
        }
    }
    (du_act, u_act, y_act)
}

/// The C controller on the Rust loop's states: same statuses, moves to [`TOL`] of the Rust
/// moves and of clarabel's (where clarabel solves); returns the Rust records and replies.
fn check_against_rust_and_clarabel(name: &str, r1_scale: f64) -> Option<(Vec<Record>, Vec<Reply>)> {
    executable()?;
    let c = find_case(name);
    let (recs, rust) = rust_loop(&c, r1_scale);
    let input: String = recs.iter().map(record_line).collect();
    let nu = c.spec.problem.nu();
    let replies = run_c(name, &input, nu);
    assert_eq!(replies.len(), STEPS, "{name}");
    let (mut worst_rust, mut worst_clarabel, mut compared, mut loose) = (0.0f64, 0.0f64, 0, 0);
    let mut clarabel = ClarabelMpc::new(&c.spec.problem, ClarabelSettings::default());
    for (t, ((cr, rr), rec)) in replies.iter().zip(&rust).zip(&recs).enumerate() {
        assert_eq!(
            cr.status, rr.status,
            "{name}: status at step {t}: C {cr:?}, Rust {rr:?}"
        );
        let e = move_error(&cr.moves, &rr.moves);
        assert!(
            e <= TOL,
            "{name}: step {t}: C vs Rust moves differ by {e:e}"
        );
        assert!(move_error(&cr.u, &rr.u) <= TOL, "{name}: step {t}: u");
        worst_rust = worst_rust.max(e);
        let reference = clarabel.solve(&deviation_problem(&c.spec, rec));
        if matches!(reference.status, SolveStatus::Solved | SolveStatus::Relaxed) {
            let e = move_error(&cr.moves, &reference.du);
            if e > TOL {
                // Clarabel's interior point stops at a relative objective gap of ~1e-12, which
                // fixes the moves only to ~1e-6 along weakly curved directions (the last moves
                // of a horizon, weighted by WΔu alone). Such a sample counts as agreeing when
                // the C moves are feasible and at least as good.
                let p = deviation_problem(&c.spec, rec);
                let (jc, jr) = (p.objective(&cr.moves), p.objective(&reference.du));
                assert!(
                    jc <= jr + 1e-11 * jr.abs().max(1.0) && max_violation(&p, &cr.moves) < 1e-9,
                    "{name}: step {t}: C vs clarabel moves differ by {e:e}: objective C {jc:e}, \
                     clarabel {jr:e}; C {:?}, clarabel {:?}",
                    cr.moves,
                    reference.du
                );
                loose += 1;
            } else {
                worst_clarabel = worst_clarabel.max(e);
            }
            compared += 1;
        }
    }
    eprintln!(
        "{name}: C vs Rust {worst_rust:.1e}, C vs clarabel {worst_clarabel:.1e} ({compared} QPs; \
         {loose} where clarabel is looser but the C moves are feasible and no worse)"
    );
    assert!(
        compared >= STEPS * 9 / 10,
        "{name}: clarabel solved only {compared}"
    );
    assert!(
        loose <= STEPS / 20,
        "{name}: {loose} samples differ from clarabel"
    );
    Some((recs, rust))
}

#[test]
fn afti16_moves_match_rust_and_clarabel() {
    let Some((_, rust)) = check_against_rust_and_clarabel("afti16", 0.0) else {
        return;
    };
    assert!(rust.iter().all(|r| r.status == 0));
}

#[test]
fn cstr_moves_match_with_input_rate_and_output_bounds_active() {
    check_with_every_bound_kind_active("cstr", -12.0, &cstr_spec());
}

#[test]
fn double_integrator_moves_match_with_all_bound_kinds_active() {
    check_with_every_bound_kind_active("integ", -1.0, &integrator_spec());
}

/// [`check_against_rust_and_clarabel`] of case `name`, and a Δu, a u and a y bound each active
/// at some sample of the Rust loop.
fn check_with_every_bound_kind_active(name: &str, r1_scale: f64, spec: &ControllerSpec) {
    let Some((recs, rust)) = check_against_rust_and_clarabel(name, r1_scale) else {
        return;
    };
    let kinds = recs
        .iter()
        .zip(&rust)
        .fold((false, false, false), |k, (rec, r)| {
            let a = active_kinds(spec, rec, &r.moves);
            (k.0 | a.0, k.1 | a.1, k.2 | a.2)
        });
    assert_eq!(kinds, (true, true, true), "(Δu, u, y) active somewhere");
}

#[test]
fn cold_starts_and_factor_rebuilds_match() {
    for name in ["cstr_cold", "cstr_refactor3"] {
        if check_against_rust_and_clarabel(name, -12.0).is_none() {
            return;
        }
    }
}

/// The C (dense J form) against the Rust solver in the range-space form, `L⁻¹N = Q₁R`: the same
/// statuses and moves to 1e-8 along the AFTI-16 and CSTR closed loops.
#[test]
fn the_dense_c_matches_the_range_space_rust_solver() {
    for (name, r1_scale) in [("afti16_range", 0.0), ("cstr_range", -12.0)] {
        if check_against_rust_and_clarabel(name, r1_scale).is_none() {
            return;
        }
    }
}

#[test]
fn soft_output_bounds_match_with_relaxed_samples() {
    let Some((_, rust)) = check_against_rust_and_clarabel("afti_soft", -0.5) else {
        return;
    };
    let relaxed = rust.iter().filter(|r| r.status == 4).count();
    assert!(relaxed > 0, "no soft bound violated");
}

#[test]
fn blocked_affine_model_with_linearisation_point_matches() {
    let Some((_, rust)) = check_against_rust_and_clarabel("rnd_blocked", -0.5) else {
        return;
    };
    // The moves after the control horizon are fixed by equal bounds 0 <= dU <= 0, which the
    // dual active set enforces to its primal tolerance (1e-9): exactly zero once such a bound
    // is in the working set, within the tolerance when it was never violated by more.
    let tol = Settings::default().active_set.primal_tolerance;
    let worst = rust
        .iter()
        .flat_map(|r| r.moves[3 * 2..].iter())
        .fold(0.0f64, |a, m| a.max(m.abs()));
    assert!(worst <= tol, "blocked moves up to {worst:e}");
}

#[test]
fn degenerate_coinciding_bounds_are_solved() {
    let Some((_, rust)) = check_against_rust_and_clarabel("degen", -1.0) else {
        return;
    };
    // The input saturates at the start: the move bound and the first input row coincide.
    assert!((rust[0].moves[0] - 1.0).abs() < 1e-9, "{:?}", rust[0].moves);
}

/// α = 5 against |α| ≤ 0.5 one sample later: Infeasible in both (the moves clipped into the
/// input bounds), then a feasible sample solved to the same moves; a reset and a cold solve
/// give the cold Rust moves.
#[test]
fn infeasible_sample_is_reported_and_recovered() {
    if executable().is_none() {
        return;
    }
    let c = find_case("afti16");
    let recs = [
        Record {
            x: vec![0.0, 5.0, 0.0, 0.0],
            u_prev: vec![0.0; 2],
            r: vec![0.0, 10.0],
        },
        Record {
            x: vec![0.0, 0.1, 0.0, 0.0],
            u_prev: vec![0.0; 2],
            r: vec![0.0, 10.0],
        },
    ];
    let mut solver = CondensedSolver::new(&c.spec.problem, c.settings).unwrap();
    let rust: Vec<Reply> = recs
        .iter()
        .map(|r| rust_reply(&c.spec, &mut solver, r))
        .collect();
    assert_eq!(
        rust[0].status, 2,
        "the Rust solver detects the infeasibility"
    );
    let input = format!(
        "{}{}reset {}",
        record_line(&recs[0]),
        record_line(&recs[1]),
        record_line(&recs[1])
    );
    let replies = run_c("afti16", &input, 2);
    assert_eq!(replies.len(), 3);
    assert_eq!(replies[0].status, 2);
    assert!(replies[0].u.iter().all(|u| u.abs() <= 25.0));
    for r in &replies[1..] {
        assert_eq!(r.status, 0);
        assert!(move_error(&r.moves, &rust[1].moves) <= TOL);
    }
}

/// The pinned-runaway sample: Solved in C as in Rust (it was Infeasible in both: the last
/// rate bound's null-space part, 3e-7 of J'n, fell under the relative dependence test), every
/// free move at +1, the same moves to 1e-8.
#[test]
fn a_soft_sample_with_every_move_pinned_is_solved_like_rust() {
    if executable().is_none() {
        return;
    }
    let c = find_case("pinned");
    let p = &c.spec.problem;
    let rec = Record {
        x: p.x0.clone(),
        u_prev: p.u_prev.clone(),
        r: p.dr.clone(),
    };
    let mut solver = CondensedSolver::new(p, c.settings).unwrap();
    let rust = rust_reply(&c.spec, &mut solver, &rec);
    assert_eq!(rust.status, 0);
    let replies = run_c("pinned", &record_line(&rec), 1);
    assert_eq!(replies.len(), 1);
    assert_eq!(replies[0].status, 0);
    assert!(move_error(&replies[0].moves, &rust.moves) <= TOL);
    assert!(
        replies[0].moves[..8]
            .iter()
            .all(|m| (m - 1.0).abs() <= 1e-9)
    );
}

/// A solved sample, then two that end in a numerical error: C and Rust both apply the solved
/// plan one stage on, then two stages on (projected into the bounds), not the iterate; after a
/// reset (no plan) the projected iterate.
#[test]
fn after_a_numerical_error_the_last_plan_is_followed_like_rust() {
    if executable().is_none() {
        return;
    }
    let c = find_case("afti_unc");
    let small = Record {
        x: vec![0.0; 4],
        u_prev: vec![0.0; 2],
        r: vec![0.0, 0.5],
    };
    let large = Record {
        r: vec![0.0, 10.0],
        ..small.clone()
    };
    let recs = [&small, &large, &large];
    let mut solver = CondensedSolver::new(&c.spec.problem, c.settings).unwrap();
    let rust: Vec<Reply> = recs
        .iter()
        .map(|r| rust_reply(&c.spec, &mut solver, r))
        .collect();
    solver.reset_warm_start();
    let after_reset = rust_reply(&c.spec, &mut solver, &large);
    let statuses: Vec<i32> = rust.iter().map(|r| r.status).collect();
    assert_eq!(statuses, [0, 3, 3]);
    let nu = 2;
    for (k, r) in rust[1..].iter().enumerate() {
        let shift = (k + 1) * nu;
        let plan = &rust[0].moves;
        for (t, m) in r.moves.iter().enumerate() {
            let expected = plan.get(t + shift).copied().unwrap_or(0.0);
            assert!(
                (m - expected).abs() <= 1e-12,
                "{k}: move {t} = {m} vs {expected}"
            );
        }
    }
    assert!(
        move_error(&after_reset.moves, &rust[1].moves) > 1e-3,
        "the iterate after a reset"
    );
    let input = format!(
        "{}{}{}reset {}",
        record_line(&small),
        record_line(&large),
        record_line(&large),
        record_line(&large)
    );
    let replies = run_c("afti_unc", &input, nu);
    assert_eq!(replies.len(), 4);
    for (c_reply, r) in replies.iter().zip(rust.iter().chain([&after_reset])) {
        assert_eq!(c_reply.status, r.status);
        assert!(move_error(&c_reply.moves, &r.moves) <= TOL);
    }
}

/// A budget of one working-set change on a sample that needs several: MaxIterations, moves
/// inside the move and input bounds; a non-finite input: BAD_INPUT and u = u_prev.
#[test]
fn iteration_limit_and_bad_input_statuses() {
    if executable().is_none() {
        return;
    }
    let c = find_case("afti_one_iter");
    let rec = Record {
        x: vec![0.0; 4],
        u_prev: vec![0.0; 2],
        r: vec![0.0, 10.0],
    };
    let mut solver = CondensedSolver::new(&c.spec.problem, c.settings).unwrap();
    let rust = rust_reply(&c.spec, &mut solver, &rec);
    assert_eq!(rust.status, 1);
    let input = format!("{}0 nan 0 0 1.5 -2 0 10\n", record_line(&rec));
    let replies = run_c("afti_one_iter", &input, 2);
    assert_eq!(replies.len(), 2);
    assert_eq!(replies[0].status, 1);
    assert!(replies[0].iterations == 1);
    let mut u = [0.0; 2];
    for t in 0..10 {
        for j in 0..2 {
            u[j] += replies[0].moves[t * 2 + j];
            assert!(u[j].abs() <= 25.0 + 1e-12, "u out of bounds at stage {t}");
        }
    }
    assert_eq!(replies[1].status, -1);
    assert_eq!(replies[1].u, vec![1.5, -2.0]);
}

#[test]
fn generation_is_deterministic_documented_and_allocation_free() {
    let c = find_case("rnd_blocked");
    let a = generate_active_set(&c.spec, &c.settings).unwrap();
    let b = generate_active_set(&c.spec.clone(), &c.settings).unwrap();
    assert_eq!(a, b);
    assert_eq!(a.source_name, "rnd_blocked_mpc.c");
    assert!(
        a.header
            .contains("int rnd_blocked_mpc_step(const double x[RND_BLOCKED_MPC_NX]")
    );
    assert!(
        a.header.contains("lin 3.5e2"),
        "linearisation point documented"
    );
    assert!(a.header.contains("control horizon NC = 3"));
    assert!(a.header.contains("Goldfarb-Idnani"));
    for forbidden in ["malloc", "free(", "calloc", "exp(", "pow(", "printf"] {
        assert!(!a.source.contains(forbidden), "{forbidden} in the source");
    }
    let mut bad = c.spec.clone();
    bad.name = "9lives".into();
    assert!(generate_active_set(&bad, &c.settings).is_err());
    let mut s = c.settings;
    s.active_set.primal_tolerance = f64::NAN;
    let err = generate_active_set(&c.spec, &s).unwrap_err().to_string();
    assert!(err.contains("primal_tolerance"), "{err}");
}
