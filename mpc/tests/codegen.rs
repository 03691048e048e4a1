//! The generated C controller against the Rust CDAL: it compiles warning-free as strict C99,
//! gives the same moves (to 1e-9, same iteration counts) on 200 closed-loop states of AFTI-16,
//! a mass–spring chain and a random stable system with an affine term, a dense output matrix
//! and a non-zero linearisation point; a closed loop driven by the C controller over a pipe
//! follows the Rust loop; generation is deterministic. gcc is required on this machine and in
//! CI; without it the C tests print a clear skip message.

use gmpc_mpc::cdal::{Cdal, Settings};
use gmpc_mpc::codegen::{CodegenError, ControllerSpec, generate};
use gmpc_mpc::test_problems::{afti16, mass_spring_chain, random_system};
use gmpc_mpc::{MpcProblem, MpcSolver};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

mod codegen_common;
use codegen_common::{
    Record, Reply, gcc_available, gcc_build, lin_or_zero, parse_reply, record_line, run_piped,
};

const STEPS: usize = 200;

/// Writes the generated files and the test main into `dir` and builds them strictly.
fn build(spec: &ControllerSpec, dir: &Path) -> PathBuf {
    let code = generate(spec).expect("generation succeeds");
    std::fs::write(dir.join(&code.header_name), &code.header).unwrap();
    std::fs::write(dir.join(&code.source_name), &code.source).unwrap();
    std::fs::write(dir.join("main.c"), &code.test_main).unwrap();
    let exe = dir.join("controller");
    gcc_build(&[dir.join(&code.source_name)], &dir.join("main.c"), &exe);
    exe
}

/// The reference for step t: a set-point change halfway.
fn reference(spec: &ControllerSpec, t: usize) -> Vec<f64> {
    let ny = spec.problem.ny();
    let yl = lin_or_zero(&spec.y_lin, ny);
    (0..ny)
        .map(|k| {
            let base = spec.problem.dr[k];
            yl[k] + if t < STEPS / 2 { base } else { -0.5 * base }
        })
        .collect()
}

/// The Rust controller on absolute values, exactly as the C entry point defines them.
struct RustController {
    cdal: Cdal,
    problem: MpcProblem,
    x_lin: Vec<f64>,
    u_lin: Vec<f64>,
    y_lin: Vec<f64>,
}

impl RustController {
    fn new(spec: &ControllerSpec) -> Self {
        let p = &spec.problem;
        Self {
            cdal: Cdal::new(p, spec.settings),
            problem: p.clone(),
            x_lin: lin_or_zero(&spec.x_lin, p.nx()),
            u_lin: lin_or_zero(&spec.u_lin, p.nu()),
            y_lin: lin_or_zero(&spec.y_lin, p.ny()),
        }
    }

    /// (status as the C code numbers it, iterations, absolute u, moves).
    fn step(&mut self, rec: &Record) -> Reply {
        let p = &mut self.problem;
        for i in 0..p.nx() {
            p.x0[i] = rec.x[i] - self.x_lin[i];
        }
        for j in 0..p.nu() {
            p.u_prev[j] = rec.u_prev[j] - self.u_lin[j];
        }
        for k in 0..p.ny() {
            p.dr[k] = rec.r[k] - self.y_lin[k];
        }
        let sol = self.cdal.solve(p);
        let status = match sol.status {
            gmpc_mpc::SolveStatus::Solved => 0,
            gmpc_mpc::SolveStatus::MaxIterations => 1,
            gmpc_mpc::SolveStatus::Infeasible => 2,
            gmpc_mpc::SolveStatus::Relaxed => 4,
            _ => 3,
        };
        let u = (0..p.nu())
            .map(|j| self.u_lin[j] + (p.u_prev[j] + sol.du[j]))
            .collect();
        Reply {
            status,
            iterations: sol.info.iterations,
            u,
            moves: sol.du.clone(),
        }
    }
}

/// The plant (the model itself) in absolute values: x⁺ = x_lin + Ad (x − x_lin) + Bd (u − u_lin) + e.
fn plant(spec: &ControllerSpec, x: &[f64], u: &[f64]) -> Vec<f64> {
    let p = &spec.problem;
    let xl = lin_or_zero(&spec.x_lin, p.nx());
    let ul = lin_or_zero(&spec.u_lin, p.nu());
    (0..p.nx())
        .map(|i| {
            let mut s = p.e[i];
            for k in 0..p.nx() {
                s += p.Ad[(i, k)] * (x[k] - xl[k]);
            }
            for k in 0..p.nu() {
                s += p.Bd[(i, k)] * (u[k] - ul[k]);
            }
            xl[i] + s
        })
        .collect()
}

fn initial(spec: &ControllerSpec) -> (Vec<f64>, Vec<f64>) {
    let p = &spec.problem;
    let xl = lin_or_zero(&spec.x_lin, p.nx());
    let ul = lin_or_zero(&spec.u_lin, p.nu());
    let x = (0..p.nx()).map(|i| xl[i] + p.x0[i]).collect();
    let u = (0..p.nu()).map(|j| ul[j] + p.u_prev[j]).collect();
    (x, u)
}

/// The Rust closed loop: its records and replies.
fn rust_loop(spec: &ControllerSpec) -> (Vec<Record>, Vec<Reply>) {
    let mut ctl = RustController::new(spec);
    let (mut x, mut u) = initial(spec);
    let (mut recs, mut replies) = (Vec::new(), Vec::new());
    for t in 0..STEPS {
        let rec = Record {
            x: x.clone(),
            u_prev: u.clone(),
            r: reference(spec, t),
        };
        let reply = ctl.step(&rec);
        x = plant(spec, &x, &reply.u);
        u.clone_from(&reply.u);
        recs.push(rec);
        replies.push(reply);
    }
    (recs, replies)
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

fn assert_same(what: &str, a: &Reply, b: &Reply, t: usize) {
    assert_eq!(a.status, b.status, "{what}: status at step {t}");
    assert_eq!(a.iterations, b.iterations, "{what}: iterations at step {t}");
    for (x, y) in a.u.iter().zip(&b.u).chain(a.moves.iter().zip(&b.moves)) {
        assert!(close(*x, *y, 1e-9), "{what}: step {t}: {x} vs {y}");
    }
    assert_eq!(a.moves.len(), b.moves.len());
}

/// C moves on the Rust loop's 200 states (one batch through the test main).
fn check_moves(spec: &ControllerSpec) {
    check_moves_solving(spec, STEPS * 9 / 10);
}

/// [`check_moves`] with at least `min_solved` of the 200 QPs solved.
fn check_moves_solving(spec: &ControllerSpec, min_solved: usize) {
    if !gcc_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let exe = build(spec, dir.path());
    let (recs, rust) = rust_loop(spec);
    let input: String = recs.iter().map(record_line).collect();
    let text = run_piped(&exe, &[], &input);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), STEPS);
    let nu = spec.problem.nu();
    let mut solved = 0;
    for (t, (line, r)) in lines.iter().zip(&rust).enumerate() {
        let c = parse_reply(line, nu);
        assert_same(&spec.name, &c, r, t);
        // Relaxed (4) is converged too, with a soft bound violated.
        solved += usize::from(c.status == 0 || c.status == 4);
    }
    // The comparison is only meaningful if the controller actually works.
    assert!(solved >= min_solved, "{}: only {solved} solved", spec.name);
}

fn afti_spec() -> ControllerSpec {
    let mut spec = ControllerSpec::new("afti16", afti16(10), Settings::default());
    spec.state_names = ["u_fwd", "alpha", "q", "theta"].map(String::from).to_vec();
    spec.input_names = ["elevator", "flaperon"].map(String::from).to_vec();
    spec.output_names = ["alpha", "theta"].map(String::from).to_vec();
    spec.sample_time = Some(0.05);
    spec.source = "AFTI-16 (Bemporad), ZOH at 0.05 s".into();
    spec
}

/// A random stable system with e ≠ 0, dense Cd (the extended stage state) and a non-zero
/// linearisation point.
fn random_spec() -> ControllerSpec {
    let p = random_system(4, 2, 2, 8, 0.95, 7);
    let mut spec = ControllerSpec::new("rnd", p, Settings::default());
    spec.x_lin = vec![350.0, 0.5, -2.0, 1e-3];
    spec.u_lin = vec![300.0, 0.1];
    spec.y_lin = vec![10.0, -4.0];
    spec
}

#[test]
fn afti16_c_moves_equal_rust_moves() {
    check_moves(&afti_spec());
}

#[test]
fn blocked_afti16_c_moves_equal_rust_moves() {
    // Move blocking: the moves after Nc are fixed at 0 in both (NC in the generated data).
    // CDAL (default settings) solves 200/200 of the Nc = 1 QPs but 151/200 at Nc = 4 (the
    // rest MaxIterations, in C and Rust alike; see tests/cdal_blocking.rs).
    for (nc, min_solved) in [(1, STEPS * 9 / 10), (4, STEPS * 3 / 4)] {
        let mut spec = afti_spec();
        spec.name = format!("afti16_nc{nc}");
        spec.problem.control_horizon = Some(nc);
        check_moves_solving(&spec, min_solved);
        let (_, rust) = rust_loop(&spec);
        assert!(
            rust.iter()
                .all(|r| r.moves[2 * nc..].iter().all(|&m| m == 0.0))
        );
    }
}

#[test]
fn soft_bounded_afti16_c_moves_equal_rust_moves() {
    // A large ℓ1 weight (exact penalty: the hard solution where it is feasible) and a small
    // one (the pitch bound is traded against tracking: Relaxed samples), with and without
    // the dynamics-consistent moves (their soft pieces).
    for (l1, dynamics_moves, name) in [
        (1e3, false, "afti16_soft_exact"),
        (0.5, false, "afti16_soft_weak"),
        (0.5, true, "afti16_soft_weak_moves"),
    ] {
        let mut spec = afti_spec();
        spec.name = name.into();
        spec.problem.soft = Some(gmpc_mpc::problem::SoftOutputs::uniform(2, l1, 1.0));
        spec.settings.dynamics_moves = dynamics_moves;
        check_moves(&spec);
        let (_, rust) = rust_loop(&spec);
        let relaxed = rust.iter().filter(|r| r.status == 4).count();
        if l1 < 1.0 {
            assert!(relaxed > 0, "{name}: no soft bound violated");
        }
    }
}

#[test]
fn blocked_random_c_moves_equal_rust_moves() {
    let mut spec = random_spec();
    spec.problem.control_horizon = Some(3);
    check_moves(&spec);
}

#[test]
fn mass_spring_chain_c_moves_equal_rust_moves() {
    let mut spec = ControllerSpec::new("chain", mass_spring_chain(3, 10, 3), Settings::default());
    spec.problem.dr = vec![0.2, -0.1, 0.0];
    check_moves(&spec);
}

#[test]
fn dense_output_affine_model_with_linearisation_point_matches() {
    check_moves(&random_spec());
}

/// The C controller in the loop over a pipe: one record out, one reply back, the plant
/// stepped with the C input; the trajectory follows the Rust loop.
#[test]
fn closed_loop_with_c_controller_matches_rust_loop() {
    if !gcc_available() {
        return;
    }
    let spec = afti_spec();
    let dir = tempfile::tempdir().unwrap();
    let exe = build(&spec, dir.path());
    let (recs, rust) = rust_loop(&spec);
    let mut child = Command::new(&exe)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdin = child.stdin.take().unwrap();
    let mut stdout = BufReader::new(child.stdout.take().unwrap());
    let (mut x, mut u) = initial(&spec);
    for t in 0..STEPS {
        let rec = Record {
            x: x.clone(),
            u_prev: u.clone(),
            r: reference(&spec, t),
        };
        for (a, b) in rec.x.iter().zip(&recs[t].x) {
            assert!(
                close(*a, *b, 1e-9),
                "state at step {t}: C loop {a}, Rust loop {b}"
            );
        }
        stdin.write_all(record_line(&rec).as_bytes()).unwrap();
        stdin.flush().unwrap();
        let mut line = String::new();
        stdout.read_line(&mut line).unwrap();
        let reply = parse_reply(&line, spec.problem.nu());
        assert_same("C loop", &reply, &rust[t], t);
        x = plant(&spec, &x, &reply.u);
        u = reply.u;
    }
    drop(stdin);
    assert!(child.wait().unwrap().success());
    // The loop tracks the set-point change of θ (output 1) from 10 to −5.
    let theta = x[3];
    assert!((theta + 5.0).abs() < 0.5, "θ = {theta}");
}

#[test]
fn reset_drops_the_warm_start() {
    if !gcc_available() {
        return;
    }
    let spec = afti_spec();
    let dir = tempfile::tempdir().unwrap();
    let exe = build(&spec, dir.path());
    let (recs, _) = rust_loop(&spec);
    // Cold Rust solves of records 5 and 6 (a fresh workspace each).
    let cold: Vec<Reply> = [5, 6]
        .iter()
        .map(|&t| RustController::new(&spec).step(&recs[t]))
        .collect();
    let input = format!(
        "{}reset\n{}reset {}",
        record_line(&recs[4]),
        record_line(&recs[5]),
        record_line(&recs[6])
    );
    let text = run_piped(&exe, &[], &input);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 3);
    assert_same("reset 1", &parse_reply(lines[1], 2), &cold[0], 5);
    assert_same("reset 2", &parse_reply(lines[2], 2), &cold[1], 6);
}

#[test]
fn generation_is_deterministic_and_documents_the_controller() {
    let spec = random_spec();
    let a = generate(&spec).unwrap();
    let b = generate(&spec.clone()).unwrap();
    assert_eq!(a, b);
    assert_eq!(a.header_name, "rnd_mpc.h");
    assert!(
        a.header
            .contains("int rnd_mpc_step(const double x[RND_MPC_NX]")
    );
    assert!(
        a.header.contains("lin 3.5e2"),
        "linearisation point documented"
    );
    assert!(a.header.contains("#define RND_MPC_NH 8"));
    for forbidden in ["malloc", "free(", "calloc", "exp(", "pow("] {
        assert!(!a.source.contains(forbidden), "{forbidden} in the source");
    }
}

/// The automatic penalty depends only on the fixed model and weights: the generated `RHO` is
/// the value the Rust solver uses (printed round-trip), a fixed ρ is emitted as given, and the
/// header says which.
#[test]
fn generated_rho_is_the_rust_automatic_penalty() {
    let spec = afti_spec();
    let mut rust = Cdal::new(&spec.problem, spec.settings);
    rust.solve(&spec.problem);
    let rho = rust.penalty();
    assert!(rho > 0.0 && rho != spec.settings.rho, "automatic ρ {rho}");
    let code = generate(&spec).unwrap();
    assert!(
        code.source
            .contains(&format!("static const double RHO = {rho:e};")),
        "RHO {rho:e} not in the source"
    );
    assert!(code.header.contains(&format!("rho = {rho:e} (automatic")));
    let mut fixed = spec.clone();
    fixed.settings.auto_rho = 0.0;
    fixed.settings.rho = 0.75;
    let code = generate(&fixed).unwrap();
    assert!(code.source.contains("static const double RHO = 7.5e-1;"));
    assert!(code.header.contains("rho = 7.5e-1 (fixed)"));
}

#[test]
fn bad_specs_are_rejected_with_a_reason() {
    let mut spec = afti_spec();
    spec.name = "9lives".into();
    assert_eq!(generate(&spec), Err(CodegenError::Name("9lives".into())));
    let mut spec = afti_spec();
    spec.x_lin = vec![0.0; 3];
    let err = generate(&spec).unwrap_err().to_string();
    assert!(err.contains("x_lin") && err.contains('4'), "{err}");
    let mut spec = afti_spec();
    spec.settings.max_iter = 0;
    assert!(
        generate(&spec)
            .unwrap_err()
            .to_string()
            .contains("max_iter")
    );
    let mut spec = afti_spec();
    spec.problem.Wdu[(0, 0)] = -1.0;
    assert!(matches!(generate(&spec), Err(CodegenError::Problem(_))));
}

/// The optional code paths: penalty adaptation and adaptive inner sweeps.
#[test]
fn penalty_adaptation_and_adaptive_sweeps_match() {
    let mut spec = afti_spec();
    spec.name = "afti_adapt".into();
    spec.settings.rho_adapt_interval = 200;
    spec.settings.max_inner_sweeps = 3;
    check_moves(&spec);
}

/// Anderson acceleration in C: `Settings::anderson()` (memory 20, two sweeps per outer
/// iteration) and a short memory with the strict safeguard (the circular column storage wraps
/// every 3 iterations, rejections are frequent).
#[test]
fn anderson_acceleration_matches() {
    for (memory, inner, safeguard) in [(20, 2, 1.5), (3, 1, 1.0)] {
        let mut spec = afti_spec();
        spec.name = format!("afti_aa{memory}");
        spec.settings.anderson_memory = memory;
        spec.settings.anderson_safeguard = safeguard;
        spec.settings.inner_sweeps = inner;
        check_moves(&spec);
        let mut spec = random_spec();
        spec.name = format!("rnd_aa{memory}");
        spec.settings.anderson_memory = memory;
        spec.settings.anderson_safeguard = safeguard;
        spec.settings.inner_sweeps = inner;
        check_moves(&spec);
    }
    // With penalty adaptation: a changed ρ clears the Anderson memory in both.
    let mut spec = afti_spec();
    spec.name = "afti_aa_adapt".into();
    spec.settings = Settings {
        rho_adapt_interval: 200,
        ..Settings::anderson()
    };
    check_moves(&spec);
}

/// The dynamics-consistent moves (`Settings::dynamics_moves`) in C: AFTI-16 (the moves are
/// clipped by the α and u bounds on the way) and the dense-output affine model (extended
/// stage state), each with and without the cost-weighted preconditioner.
#[test]
fn dynamics_moves_match() {
    for cost_weight in [1.0, 0.0] {
        let mut spec = afti_spec();
        spec.name = "afti_dyn".into();
        spec.settings.dynamics_moves = true;
        spec.settings.cost_weight = cost_weight;
        check_moves(&spec);
        let mut spec = random_spec();
        spec.name = "rnd_dyn".into();
        spec.settings.dynamics_moves = true;
        spec.settings.cost_weight = cost_weight;
        check_moves(&spec);
    }
}

/// An infeasible start (α = 5 against |α| ≤ 0.5 one sample later): both report it, after the
/// same iterations, with zero moves; the next feasible sample is solved cold by both.
#[test]
fn infeasible_qp_is_reported_identically() {
    if !gcc_available() {
        return;
    }
    let spec = afti_spec();
    let dir = tempfile::tempdir().unwrap();
    let exe = build(&spec, dir.path());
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
    let mut rust = RustController::new(&spec);
    let expected: Vec<Reply> = recs.iter().map(|r| rust.step(r)).collect();
    assert_eq!(
        expected[0].status, 2,
        "the Rust CDAL detects the infeasibility"
    );
    assert!(expected[0].moves.iter().all(|&m| m == 0.0));
    let input: String = recs.iter().map(record_line).collect();
    let text = run_piped(&exe, &[], &input);
    for (t, (line, e)) in text.lines().zip(&expected).enumerate() {
        assert_same("infeasible", &parse_reply(line, 2), e, t);
    }
    assert_eq!(text.lines().count(), 2);
}

/// Sample 42 of `examples/cstr_mpc.gpm` PROCESS CSTR_LMPC (as in `tests/cdal.rs`): the model
/// linearised once at 350 K (unstable) just after the set-point step.
const CSTR_LMPC_SAMPLE_42: &str = r#"{"Ad":[[0.8999836545204201,-0.0017859496984870772],[10.463670602422571,1.2190271335747023]],"Bd":[[0.0],[0.10460251046025104]],"Cd":[[0.0,1.0]],"Wdu":[[0.01]],"Wy":[[1.0]],"control_horizon":null,"dr":[39.994471309787116],"du_max":[5.0],"du_min":[-5.0],"e":[-1.3877787807814457e-16,2.4735211554493866e-14],"horizon":20,"soft":null,"u_max":[50.0],"u_min":[-50.0],"u_prev":[1.981836191869661],"x0":[-0.27956271538446886,2.127293831112013],"y_max":[null],"y_min":[null]}"#;

/// The stall guard's second stage (`Settings::stall_penalty`) in C, on the CSTR's linear MPC:
/// a window of 5 outer iterations, so that the penalty is raised in many solves (× 3 each time,
/// so that it stays usable), with the Nesterov step and with Anderson acceleration (whose
/// memory the raise clears).
#[test]
fn stall_guard_penalty_raise_matches() {
    let p = gmpc_mpc::file::parse_problem(CSTR_LMPC_SAMPLE_42).unwrap();
    for (name, settings) in [
        ("cstr_raise", Settings::default()),
        ("cstr_raise_aa", Settings::anderson()),
    ] {
        let mut spec = ControllerSpec::new(name, p.clone(), settings);
        spec.settings = Settings {
            stall_window: 5,
            stall_penalty: 3.0,
            ..settings
        };
        // The raise happens in Rust: another iteration than with the second stage off.
        let sol = Cdal::new(&p, spec.settings).solve(&p).clone();
        let off = Settings {
            stall_penalty: 1.0,
            ..spec.settings
        };
        let plain = Cdal::new(&p, off).solve(&p).clone();
        assert_ne!(
            (sol.info.iterations, sol.info.inner_iterations),
            (plain.info.iterations, plain.info.inner_iterations),
            "{name}"
        );
        check_moves_solving(&spec, STEPS * 3 / 4);
    }
}

/// The stall guard (`Settings::stall_window`) in C: a window of 5 outer iterations, so that
/// most solves switch to symmetric sweeps, with the Nesterov step, the adaptive coupling and
/// Anderson acceleration (whose memory the switch clears).
#[test]
fn stall_guard_symmetric_sweeps_match() {
    let cases = [
        ("afti_stall", Settings::default()),
        (
            "afti_stall_ad",
            Settings {
                max_inner_sweeps: 3,
                ..Settings::default()
            },
        ),
        ("afti_stall_aa", Settings::anderson()),
    ];
    for (name, settings) in cases {
        let mut spec = afti_spec();
        spec.name = name.into();
        spec.settings = Settings {
            stall_window: 5,
            ..settings
        };
        // The switch happens in Rust: another iteration than with the guard off.
        let p = &spec.problem;
        let sol = Cdal::new(p, spec.settings).solve(p).clone();
        let off = Settings {
            stall_window: 0,
            ..spec.settings
        };
        let plain = Cdal::new(p, off).solve(p).clone();
        assert_ne!(
            (sol.info.iterations, sol.info.inner_iterations),
            (plain.info.iterations, plain.info.inner_iterations),
            "{name}"
        );
        check_moves(&spec);
    }
}
