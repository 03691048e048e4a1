//! `gmpc codegen FILE.gpm --controller NAME` in the closed loop, for the CSTR's linear MPC
//! (`examples/cstr_mpc.gpm`, PROCESS CSTR_LMPC) and the AFTI-16 (`examples/afti16.gpm`).
//!
//! The generated files are built with `gcc -std=c99 -Wall -Wextra -Werror -pedantic -O2` and
//! the test `main.c` is driven over a pipe from a runtime hook: the runtime integrates the
//! plant (the compiled `.gpm` model, the same runner as `gmpc simulate`) and at every sample
//! the hook sends the absolute state, previous input and set-points to the C controller and
//! applies its move. At each of the 200 samples the C move is checked against the Rust CDAL
//! (`gmpc_mpc::cdal::Cdal`, default settings as the C, warm-started) on the same state, with
//! the problem `gmpc simulate --dump-qp 0` writes for that controller (the simulate loop's own
//! problem) and the linearisation point of the generated header (checked against the plant at
//! the first sample): equal to 1e-9 with equal iteration counts. The whole C-in-the-loop run
//! is then compared with `gmpc simulate` of the same process with `Solver := "cdal"`.
//!
//! The examples' controllers simulate with the active set, so the Rust CDAL loop runs on a copy
//! with `Solver := "cdal"`. The CSTR example runs 9 s (180 samples); the copies hold its last
//! set-point 5 s instead of 4 (200 samples), which leaves the generated `.c` unchanged. AFTI-16's controller uses the default every-sample linearisation,
//! which the code generator refuses (see `codegen_cli.rs`); its model is linear, so the copy
//! used here says `Linearisation := "at_start"` (the same model) and runs each set-point for
//! 5 s instead of 2.5 s, so that the loop has 200 samples.

use gmpc_mpc::cdal::{Cdal, Settings};
use gmpc_mpc::{MpcProblem, MpcSolver};
use std::path::Path;

mod codegen_common;
use codegen_common::{
    CController, Documented, InTheLoop, LoopClock, SampleCheck, afti16_fixed, compare_trajectories,
    compile_process, deviations, documented, edited, gcc_available, generate_and_build, gmpc, repo,
    run_in_the_loop, simulate, status_code,
};

/// The check of each sample: the C controller in the loop and the Rust CDAL beside it.
struct CInTheLoop {
    controller: CController,
    /// Index in `y` of each controlled variable (to check the documented y_lin).
    output_y: Vec<usize>,
    doc: Documented,
    problem: MpcProblem,
    rust: Cdal,
    /// Largest |C move − Rust move| / max(1, |move|) over the run.
    worst: f64,
    /// C moves per sample.
    moves: Vec<Vec<f64>>,
}

impl SampleCheck for CInTheLoop {
    fn sample(&mut self, clock: &LoopClock, t: f64, y: &[f64], inputs: &mut [f64]) {
        let (x, u_prev) = clock.point(y, inputs);
        let d = &self.doc;
        if clock.k == 0 {
            // The generated controller is linearised at this very point.
            let outputs = self.output_y.iter().map(|&i| y[i]);
            for (what, plant, lin) in [
                ("x", x.clone(), &d.x_lin),
                ("u", u_prev.clone(), &d.u_lin),
                ("y", outputs.collect(), &d.y_lin),
            ] {
                for (a, b) in plant.iter().zip(lin) {
                    assert!(
                        (a - b).abs() <= 1e-12 * a.abs().max(1.0),
                        "{what}_lin {b} is not the plant's {a} at t = {t}"
                    );
                }
            }
        }
        let targets = &clock.targets;
        let (status, iterations, u_c) = self.controller.step(&x, &u_prev, targets);
        let p = &mut self.problem;
        deviations(&mut p.x0, &x, &d.x_lin);
        deviations(&mut p.u_prev, &u_prev, &d.u_lin);
        deviations(&mut p.dr, targets, &d.y_lin);
        let sol = self.rust.solve(p);
        assert_eq!(
            (status, iterations),
            (status_code(sol.status), sol.info.iterations),
            "status and iterations at t = {t}"
        );
        for j in 0..u_prev.len() {
            let u_rust = d.u_lin[j] + (p.u_prev[j] + sol.du[j]);
            let err = (u_c[j] - u_rust).abs() / u_rust.abs().max(1.0);
            assert!(err <= 1e-9, "t = {t}: C move {} vs Rust {u_rust}", u_c[j]);
            self.worst = self.worst.max(err);
            inputs[clock.input_of_mv[j]] = u_c[j];
        }
        self.moves.push(u_c);
    }
}

/// The full check for CONTROLLER `controller` of `process`: `gpm` is generated from, `cdal_gpm`
/// is the same process with `Solver := "cdal"` (the Rust loop).
fn check(
    gpm: &Path,
    cdal_gpm: &Path,
    process: &str,
    controller: &str,
    samples: usize,
    trajectory_tol: f64,
) {
    let dir = tempfile::tempdir().unwrap();
    let exe = generate_and_build(gpm, process, controller, dir.path(), &[]);
    let header = std::fs::read_to_string(dir.path().join(format!("{controller}_mpc.h"))).unwrap();
    let doc = documented(&header);
    let (csv, problem) = simulate(cdal_gpm, process, controller, dir.path());

    let compiled = compile_process(gpm, process);
    let clock = LoopClock::new(&compiled, controller, &doc);
    let dae = &compiled.dae;
    let nx = dae.states.len();
    let output_y = doc
        .outputs
        .iter()
        .map(|n| {
            let state = dae.states.iter().position(|&v| dae.var(v).name == *n);
            let alg = dae.algebraics.iter().position(|&v| dae.var(v).name == *n);
            state.unwrap_or_else(|| 2 * nx + alg.unwrap())
        })
        .collect();
    let mut hook = InTheLoop {
        clock,
        check: CInTheLoop {
            controller: CController::spawn(&exe),
            output_y,
            rust: Cdal::new(&problem, Settings::default()),
            problem,
            doc,
            worst: 0.0,
            moves: Vec::new(),
        },
    };
    let outcome = run_in_the_loop(&compiled, &mut hook);
    let check = hook.check;
    assert_eq!(check.moves.len(), samples, "samples of the C loop");
    eprintln!(
        "{controller}: {samples} samples, worst relative C/Rust move difference {:e}",
        check.worst
    );
    check.controller.finish();
    // The C-in-the-loop trajectory against `gmpc simulate` with the Rust CDAL controller.
    compare_trajectories(&csv, &outcome.trajectory, &[], controller, trajectory_tol);
}

#[test]
fn cstr_linear_mpc_c_controller_matches_rust_cdal_in_the_closed_loop() {
    if !gcc_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let example = repo("examples/cstr_mpc.gpm");
    let text = std::fs::read_to_string(&example).unwrap();
    // The last set-point held 5 s instead of 4: 10 s, 200 samples. The change is after the
    // activation, so the generated files equal those of the example itself (checked).
    let (head, tail) = text.rsplit_once("CONTINUE FOR 4").unwrap();
    let longer = format!("{head}CONTINUE FOR 5{tail}");
    let gpm = dir.path().join("cstr_10s.gpm");
    std::fs::write(&gpm, &longer).unwrap();
    let cdal = dir.path().join("cstr_cdal.gpm");
    let lmpc_options = "OPTIONS Linearisation := \"at_start\" ;  Solver := \"active_set\" ;";
    std::fs::write(
        &cdal,
        edited(
            &longer,
            &[(
                lmpc_options,
                "OPTIONS Linearisation := \"at_start\" ;  Solver := \"cdal\" ;",
            )],
        ),
    )
    .unwrap();
    let (a, b) = (dir.path().join("example"), dir.path().join("longer"));
    for (file, out) in [(&example, &a), (&gpm, &b)] {
        let o = gmpc()
            .arg("codegen")
            .arg(file)
            .args(["--controller", "TempCtl", "--out"])
            .arg(out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    assert_eq!(
        std::fs::read(a.join("TempCtl_mpc.c")).unwrap(),
        std::fs::read(b.join("TempCtl_mpc.c")).unwrap(),
        "the controller of the example and of its 10 s copy"
    );
    check(&gpm, &cdal, "CSTR_LMPC", "TempCtl", 200, 1e-9);
}

#[test]
fn afti16_c_controller_matches_rust_cdal_in_the_closed_loop() {
    if !gcc_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (gpm, fixed) = afti16_fixed(dir.path());
    let cdal = dir.path().join("afti16_cdal.gpm");
    std::fs::write(
        &cdal,
        edited(
            &fixed,
            &[("Solver := \"active_set\"", "Solver := \"cdal\"")],
        ),
    )
    .unwrap();
    check(&gpm, &cdal, "AFTI16_MPC", "Pitch", 200, 1e-9);
}
