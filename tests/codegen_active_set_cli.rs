//! `gmpc codegen FILE.gpm --controller NAME --solver active-set` in the closed loop, for the
//! CSTR's linear MPC (`examples/cstr_mpc.gpm`, PROCESS CSTR_LMPC) and AFTI-16
//! (`examples/afti16.gpm`, made fixed-model by `Linearisation := "at_start"`); both examples'
//! controllers simulate with `Solver := "active_set"`, so `gmpc simulate` of the same file is
//! the Rust reference loop.
//!
//! The generated files are built with `gcc -std=c99 -Wall -Wextra -Werror -pedantic -O2` and
//! the test `main.c` is driven over a pipe from a runtime hook: the runtime integrates the plant
//! (the compiled model, the runner of `gmpc simulate`) and at every sample the hook sends the
//! absolute state, previous input and set-points to the C controller and applies its input.
//! At each of the 200 samples the C input is checked against the Rust condensed solver
//! (`CondensedSolver`, default settings as the C, warm-started) on the problem `gmpc simulate
//! --dump-qp 0` writes, at the documented linearisation point: same status, inputs equal to
//! 1e-10 relative (measured: 4e-12 AFTI-16, 9e-13 CSTR). The C-in-the-loop trajectory is then
//! compared with `gmpc simulate`'s CSV, each column relative to its scale over the run. The two
//! loops integrate the same plant with the same runner, and their inputs differ only by the
//! rounding of the C's composed maps (hc = GX·δx + …, not the Rust evaluation order), so the
//! trajectories differ by that rounding as the closed loop amplifies it — unlike the CDAL C,
//! whose moves are bit-identical to the Rust CDAL's (`codegen_closed_loop.rs`, 1e-9). Measured:
//! AFTI-16 (open-loop unstable, |λ| = 1.31 per sample) 1.7e-8, asserted 1e-6; the CSTR, whose
//! linear MPC drives the reactor from 350 K to 390 K near ignition, far from its linearisation
//! point, grows a 1e-15 input difference to 3e-7 in Tc and 5e-6 in Ca over 10 s, and 1.9e-3 in
//! the reaction rate r (exponential in T) during a fast transient: asserted 1e-2 on every
//! column, 1e-4 on the manipulated and controlled variables.
//!
//! Also: the CLI refuses a problem the active-set C cannot solve (AFTI-16 over 50 samples:
//! the Rust solver would switch to its pre-stabilised basis) with E431, the output is
//! deterministic, and the default solver stays CDAL.

use gmpc_mpc::condensed::{CondensedSolver, Settings};
use gmpc_mpc::{MpcProblem, MpcSolver};
use std::path::Path;

mod codegen_common;
use codegen_common::{
    CController, Documented, InTheLoop, LoopClock, SampleCheck, afti16_fixed, compare_trajectories,
    compile_process, deviations, documented, gcc_available, generate_and_build, gmpc, repo,
    run_in_the_loop, simulate, status_code,
};

/// `gmpc codegen --solver active-set --emit-test` into `dir`; returns its output.
fn codegen(gpm: &Path, process: &str, controller: &str, dir: &Path) -> std::process::Output {
    gmpc()
        .arg("codegen")
        .arg(gpm)
        .args(["--process", process, "--controller", controller])
        .args(["--solver", "active-set", "--emit-test", "--out"])
        .arg(dir)
        .output()
        .unwrap()
}

/// The check of each sample: the C controller in the loop and the Rust condensed solver beside it.
struct CInTheLoop {
    controller: CController,
    doc: Documented,
    problem: MpcProblem,
    rust: CondensedSolver,
    /// Largest |C input − Rust input| / max(1, |input|) over the run.
    worst: f64,
    /// Samples with active constraints in the Rust solve.
    constrained: usize,
}

impl SampleCheck for CInTheLoop {
    fn sample(&mut self, clock: &LoopClock, t: f64, y: &[f64], inputs: &mut [f64]) {
        let (x, u_prev) = clock.point(y, inputs);
        let d = &self.doc;
        if clock.k == 0 {
            for (a, b) in x.iter().zip(&d.x_lin).chain(u_prev.iter().zip(&d.u_lin)) {
                assert!(
                    (a - b).abs() <= 1e-12 * a.abs().max(1.0),
                    "documented point {b} is not the plant's {a} at t = {t}"
                );
            }
        }
        let targets = &clock.targets;
        let (status, _iterations, u_c) = self.controller.step(&x, &u_prev, targets);
        let p = &mut self.problem;
        deviations(&mut p.x0, &x, &d.x_lin);
        deviations(&mut p.u_prev, &u_prev, &d.u_lin);
        deviations(&mut p.dr, targets, &d.y_lin);
        let sol = self.rust.solve(p).clone();
        assert_eq!(status, status_code(sol.status), "status at t = {t}");
        self.constrained += usize::from(self.rust.active_set().working_set_size() > 0);
        for j in 0..u_prev.len() {
            let u_rust = d.u_lin[j] + (p.u_prev[j] + sol.du[j]);
            let err = (u_c[j] - u_rust).abs() / u_rust.abs().max(1.0);
            assert!(err <= 1e-10, "t = {t}: C input {} vs Rust {u_rust}", u_c[j]);
            self.worst = self.worst.max(err);
            inputs[clock.input_of_mv[j]] = u_c[j];
        }
    }
}

/// The closed-loop check of CONTROLLER `controller` of `process` in `gpm` (whose controller
/// simulates with the active set).
fn check(gpm: &Path, process: &str, controller: &str, samples: usize, trajectory_tol: f64) {
    let dir = tempfile::tempdir().unwrap();
    let exe = generate_and_build(
        gpm,
        process,
        controller,
        dir.path(),
        &["--solver", "active-set"],
    );
    let header = std::fs::read_to_string(dir.path().join(format!("{controller}_mpc.h"))).unwrap();
    assert!(header.contains("Goldfarb-Idnani"));
    let doc = documented(&header);
    let (csv, problem) = simulate(gpm, process, controller, dir.path());

    let compiled = compile_process(gpm, process);
    let mut hook = InTheLoop {
        clock: LoopClock::new(&compiled, controller, &doc),
        check: CInTheLoop {
            controller: CController::spawn(&exe),
            rust: CondensedSolver::new(&problem, Settings::default()).unwrap(),
            problem,
            doc,
            worst: 0.0,
            constrained: 0,
        },
    };
    let outcome = run_in_the_loop(&compiled, &mut hook);
    let InTheLoop { clock, check } = hook;
    assert_eq!(clock.k, samples, "samples of the C loop");
    assert!(check.constrained > 0, "no sample had an active constraint");
    eprintln!(
        "{controller}: {samples} samples ({} constrained), worst relative C/Rust input difference {:e}",
        check.constrained, check.worst
    );
    let mv_cv = clock.mv_cv(&compiled);
    check.controller.finish();
    compare_trajectories(
        &csv,
        &outcome.trajectory,
        &mv_cv,
        controller,
        trajectory_tol,
    );
}

#[test]
fn cstr_active_set_c_controller_matches_gmpc_simulate() {
    if !gcc_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(repo("examples/cstr_mpc.gpm")).unwrap();
    // The last set-point held 5 s instead of 4: 10 s, 200 samples.
    let (head, tail) = text.rsplit_once("CONTINUE FOR 4").unwrap();
    let gpm = dir.path().join("cstr_10s.gpm");
    std::fs::write(&gpm, format!("{head}CONTINUE FOR 5{tail}")).unwrap();
    check(&gpm, "CSTR_LMPC", "TempCtl", 200, 1e-2);
}

#[test]
fn afti16_active_set_c_controller_matches_gmpc_simulate() {
    if !gcc_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (gpm, _) = afti16_fixed(dir.path());
    check(&gpm, "AFTI16_MPC", "Pitch", 200, 1e-6);
}

#[test]
fn ill_conditioned_problem_is_refused_with_e431() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("afti50.json");
    let p = gmpc_mpc::test_problems::afti16(50);
    std::fs::write(&file, gmpc_mpc::file::problem_to_json(&p).to_string()).unwrap();
    let out = gmpc()
        .arg("codegen")
        .arg(&file)
        .args(["--name", "afti50", "--solver", "active-set", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("E431") && err.contains("pre-stabilised"),
        "{err}"
    );
    assert!(!dir.path().join("afti50_mpc.c").exists());
    // CDAL has no such limit.
    let out = gmpc()
        .arg("codegen")
        .arg(&file)
        .args(["--name", "afti50", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn output_is_deterministic_and_cdal_stays_the_default() {
    let dir = tempfile::tempdir().unwrap();
    let gpm = repo("examples/cstr_mpc.gpm");
    let (a, b, c) = (
        dir.path().join("a"),
        dir.path().join("b"),
        dir.path().join("c"),
    );
    for out in [&a, &b] {
        let o = codegen(&gpm, "CSTR_LMPC", "TempCtl", out);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    for f in ["TempCtl_mpc.c", "TempCtl_mpc.h", "main.c"] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f}"
        );
    }
    let o = gmpc()
        .arg("codegen")
        .arg(&gpm)
        .args(["--process", "CSTR_LMPC", "--controller", "TempCtl", "--out"])
        .arg(&c)
        .output()
        .unwrap();
    assert!(o.status.success());
    let cdal = std::fs::read_to_string(c.join("TempCtl_mpc.h")).unwrap();
    let active = std::fs::read_to_string(a.join("TempCtl_mpc.h")).unwrap();
    assert!(cdal.contains("by CDAL") && !cdal.contains("Goldfarb"));
    assert!(active.contains("Goldfarb-Idnani") && !active.contains("by CDAL"));
}
