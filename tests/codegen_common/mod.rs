//! Shared by the generated-C closed-loop tests (`codegen_closed_loop.rs` for CDAL,
//! `codegen_active_set_cli.rs` for the condensed active set): running `gmpc codegen` and gcc,
//! reading the generated header's documentation and a results CSV, `gmpc simulate` with the
//! dumped first QP, the C controller driven over a pipe, the plant side of the C-in-the-loop
//! hook (compiled process, activation, sample clock, set-points, signal indices) and the
//! comparison of the two loops' trajectories.

#![allow(dead_code)]

use gmpc_compiler::CompiledProcess;
use gmpc_compiler::flat::ControllerRole;
use gmpc_mpc::{MpcProblem, SolveStatus};
use gmpc_runtime::{CompiledDae, RunOutcome, RunSettings, SampleHook, Trajectory};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

pub fn gmpc() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gmpc"))
}

pub fn gcc_available() -> bool {
    let ok = Command::new("gcc")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        eprintln!("SKIPPED: gcc not found; the generated C controller was not compiled or run");
    }
    ok
}

pub fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

/// `text` with every `from` replaced (each must occur).
pub fn edited(text: &str, edits: &[(&str, &str)]) -> String {
    let mut s = text.to_string();
    for (from, to) in edits {
        assert!(s.contains(from), "`{from}` not in the example");
        s = s.replace(from, to);
    }
    s
}

/// Runs `gmpc codegen` with `--emit-test` and the `extra` arguments (e.g. `--solver
/// active-set`) and builds `controller` from the files.
pub fn generate_and_build(
    gpm: &Path,
    process: &str,
    controller: &str,
    dir: &Path,
    extra: &[&str],
) -> PathBuf {
    let out = gmpc()
        .arg("codegen")
        .arg(gpm)
        .args([
            "--process",
            process,
            "--controller",
            controller,
            "--emit-test",
        ])
        .args(extra)
        .arg("--out")
        .arg(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "codegen failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let exe = dir.join("controller");
    let gcc = Command::new("gcc")
        .args([
            "-std=c99",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-pedantic",
            "-O2",
        ])
        .arg(dir.join(format!("{controller}_mpc.c")))
        .arg(dir.join("main.c"))
        .arg("-o")
        .arg(&exe)
        .arg("-lm")
        .output()
        .unwrap();
    assert!(
        gcc.status.success(),
        "gcc failed:\n{}",
        String::from_utf8_lossy(&gcc.stderr)
    );
    exe
}

/// Names and linearisation point documented in the generated header.
#[derive(Debug, Default)]
pub struct Documented {
    pub states: Vec<String>,
    pub inputs: Vec<String>,
    pub outputs: Vec<String>,
    pub x_lin: Vec<f64>,
    pub u_lin: Vec<f64>,
    pub y_lin: Vec<f64>,
}

/// Reads the ` *   x[i] NAME [unit] lin VALUE …` lines of the header comment.
pub fn documented(header: &str) -> Documented {
    let mut d = Documented::default();
    for line in header.lines() {
        let Some(rest) = line.strip_prefix(" *   ") else {
            continue;
        };
        let mut words = rest.split_whitespace();
        let (Some(slot), Some(name)) = (words.next(), words.next()) else {
            continue;
        };
        let words: Vec<&str> = words.collect();
        let Some(k) = words.iter().position(|w| *w == "lin") else {
            continue;
        };
        let value: f64 = words[k + 1].parse().unwrap();
        let (names, lin) = match slot.as_bytes()[0] {
            b'x' => (&mut d.states, &mut d.x_lin),
            b'u' => (&mut d.inputs, &mut d.u_lin),
            b'r' => (&mut d.outputs, &mut d.y_lin),
            _ => continue,
        };
        names.push(name.to_string());
        lin.push(value);
    }
    d
}

/// A results CSV: names (after `time`) and rows (time first).
pub fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let names = lines
        .next()
        .unwrap()
        .split(',')
        .skip(1)
        .map(String::from)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse::<f64>().unwrap()).collect())
        .collect();
    (names, rows)
}

/// Runs `gmpc simulate` on `gpm` in `dir` with `--dump-qp 0`: the CSV and the sample-0 problem.
pub fn simulate(gpm: &Path, process: &str, controller: &str, dir: &Path) -> (PathBuf, MpcProblem) {
    let csv = dir.join("rust.csv");
    let out = gmpc()
        .current_dir(dir)
        .arg("simulate")
        .arg(gpm)
        .args(["--process", process, "--dump-qp", "0", "--out"])
        .arg(&csv)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "simulate failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let qp = std::fs::read_to_string(dir.join(format!("qp_{controller}_0.json"))).unwrap();
    (csv, gmpc_mpc::file::parse_problem(&qp).unwrap())
}

/// The C controller process, one record per line over a pipe.
pub struct CController {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
}

impl CController {
    pub fn spawn(exe: &Path) -> Self {
        let mut child = Command::new(exe)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        let stdin = child.stdin.take().unwrap();
        let stdout = BufReader::new(child.stdout.take().unwrap());
        Self {
            child,
            stdin,
            stdout,
        }
    }

    /// One step: (status, iterations, u).
    pub fn step(&mut self, x: &[f64], u_prev: &[f64], r: &[f64]) -> (i32, usize, Vec<f64>) {
        let words: Vec<String> = x
            .iter()
            .chain(u_prev)
            .chain(r)
            .map(|v| format!("{v:e}"))
            .collect();
        writeln!(self.stdin, "{}", words.join(" ")).unwrap();
        self.stdin.flush().unwrap();
        let mut line = String::new();
        self.stdout.read_line(&mut line).unwrap();
        let mut it = line.split_whitespace();
        let status = it.next().unwrap().parse().unwrap();
        let iterations = it.next().unwrap().parse().unwrap();
        let u = it.take(u_prev.len()).map(|s| s.parse().unwrap()).collect();
        (status, iterations, u)
    }

    pub fn finish(mut self) {
        drop(self.stdin);
        assert!(self.child.wait().unwrap().success());
    }
}

/// The AFTI-16 example made fixed-model (`Linearisation := "at_start"`, which the code
/// generator needs; the model is linear, so it is the same model) with each set-point held 5 s
/// instead of 2.5 s (200 samples), written into `dir`.
pub fn afti16_fixed(dir: &Path) -> (PathBuf, String) {
    let text = std::fs::read_to_string(repo("examples/afti16.gpm")).unwrap();
    let fixed = edited(
        &text,
        &[
            (
                "OPTIONS Discretisation := \"zoh\" ;",
                "OPTIONS Discretisation := \"zoh\" ;  Linearisation := \"at_start\" ;",
            ),
            ("CONTINUE FOR 2.5", "CONTINUE FOR 5"),
        ],
    );
    let gpm = dir.join("afti16_fixed.gpm");
    std::fs::write(&gpm, &fixed).unwrap();
    (gpm, fixed)
}

/// The C controller's status code of a Rust solve status.
pub fn status_code(status: SolveStatus) -> i32 {
    match status {
        SolveStatus::Solved => 0,
        SolveStatus::MaxIterations => 1,
        SolveStatus::Infeasible => 2,
        SolveStatus::NumericalError => 3,
        SolveStatus::Relaxed => 4,
    }
}

/// `out = abs − lin`, element-wise: deviations from the documented point, as the C step forms
/// them.
pub fn deviations(out: &mut [f64], abs: &[f64], lin: &[f64]) {
    for (o, (a, l)) in out.iter_mut().zip(abs.iter().zip(lin)) {
        *o = a - l;
    }
}

/// Compiles PROCESS `process` of `gpm`.
pub fn compile_process(gpm: &Path, process: &str) -> CompiledProcess {
    let text = std::fs::read_to_string(gpm).unwrap();
    let lib = gmpc_compiler::Library::single(gpm.display().to_string(), text);
    gmpc_compiler::compile(&lib, Some(process)).unwrap()
}

/// The plant side of a C-in-the-loop hook: CONTROLLER `controller` of a compiled process,
/// its activation and sample clock as the runner drives them, its set-points, and where the
/// header's documented states and inputs sit in the runtime's `y` and `inputs`.
pub struct LoopClock {
    /// The controller's index among the process's controllers.
    pub flat_index: usize,
    sample: f64,
    active: bool,
    activated_at: f64,
    /// Samples taken since the last activation.
    pub k: usize,
    /// Set-points (CONTROLLED order) and the controller-variable index of each.
    pub targets: Vec<f64>,
    target_index: Vec<u32>,
    /// Indices of the documented states in `y`, of the documented inputs in `inputs`.
    pub state_y: Vec<usize>,
    pub input_of_mv: Vec<usize>,
}

impl LoopClock {
    /// `controller` of `compiled`, with its documented signals `doc` placed.
    pub fn new(compiled: &CompiledProcess, controller: &str, doc: &Documented) -> Self {
        let flat_index = compiled
            .procedure
            .controllers
            .iter()
            .position(|c| c.name == controller)
            .unwrap();
        let flat = &compiled.procedure.controllers[flat_index];
        let cvs: Vec<_> = flat
            .variables
            .iter()
            .enumerate()
            .filter(|(_, v)| v.role == ControllerRole::Controlled)
            .collect();
        let targets = cvs
            .iter()
            .map(|(_, v)| v.target.as_ref().unwrap().value)
            .collect();
        let target_index = cvs.iter().map(|&(k, _)| k as u32).collect();
        let sample = flat.sample.unwrap();
        let dae = &compiled.dae;
        let index_of = |names: &[String], among: &[gmpc_compiler::expr::VarId]| -> Vec<usize> {
            names
                .iter()
                .map(|n| among.iter().position(|&v| dae.var(v).name == *n).unwrap())
                .collect()
        };
        let state_y = index_of(&doc.states, &dae.states);
        let input_of_mv = index_of(&doc.inputs, &dae.inputs);
        Self {
            flat_index,
            sample,
            active: false,
            activated_at: 0.0,
            k: 0,
            targets,
            target_index,
            state_y,
            input_of_mv,
        }
    }

    /// Names of the controller's manipulated and controlled variables.
    pub fn mv_cv(&self, compiled: &CompiledProcess) -> Vec<String> {
        let dae = &compiled.dae;
        compiled.procedure.controllers[self.flat_index]
            .variables
            .iter()
            .map(|v| dae.var(v.var).name.clone())
            .collect()
    }

    /// [`SampleHook::activate`].
    pub fn activate(&mut self, index: u32, t: f64) {
        if index as usize == self.flat_index && !self.active {
            self.active = true;
            self.activated_at = t;
            self.k = 0;
        }
    }

    /// [`SampleHook::deactivate`].
    pub fn deactivate(&mut self, index: u32) {
        if index as usize == self.flat_index {
            self.active = false;
        }
    }

    /// [`SampleHook::set_target`].
    pub fn set_target(&mut self, controller: u32, variable: u32, value: f64) {
        assert_eq!(controller as usize, self.flat_index);
        let i = self
            .target_index
            .iter()
            .position(|&v| v == variable)
            .unwrap();
        self.targets[i] = value;
    }

    /// [`SampleHook::next_sample`].
    pub fn next_sample(&self) -> Option<f64> {
        self.active
            .then_some(self.activated_at + self.k as f64 * self.sample)
    }

    /// The documented states and the previous inputs, read from the runtime's vectors.
    pub fn point(&self, y: &[f64], inputs: &[f64]) -> (Vec<f64>, Vec<f64>) {
        (
            self.state_y.iter().map(|&i| y[i]).collect(),
            self.input_of_mv.iter().map(|&i| inputs[i]).collect(),
        )
    }
}

/// What a C-in-the-loop test does at each sample, beside the controller's [`LoopClock`]: send
/// the plant's point to the C controller, check its answer against a Rust solver, apply it.
pub trait SampleCheck {
    /// One sample at `t`; `clock.k` counts the samples before it.
    fn sample(&mut self, clock: &LoopClock, t: f64, y: &[f64], inputs: &mut [f64]);
}

/// The runtime hook of a C-in-the-loop test: `clock` follows activation, set-points and the
/// sample times as the runner drives them, `check` does each sample.
pub struct InTheLoop<C> {
    pub clock: LoopClock,
    pub check: C,
}

impl<C: SampleCheck> SampleHook for InTheLoop<C> {
    fn activate(&mut self, index: u32, t: f64) -> Result<(), String> {
        self.clock.activate(index, t);
        Ok(())
    }

    fn deactivate(&mut self, index: u32, _t: f64) {
        self.clock.deactivate(index);
    }

    fn set_target(&mut self, controller: u32, variable: u32, value: f64) -> Result<(), String> {
        self.clock.set_target(controller, variable, value);
        Ok(())
    }

    fn next_sample(&self) -> Option<f64> {
        self.clock.next_sample()
    }

    fn sample(&mut self, t: f64, y: &[f64], inputs: &mut [f64]) -> Result<(), String> {
        self.check.sample(&self.clock, t, y, inputs);
        self.clock.k += 1;
        Ok(())
    }
}

/// Runs the compiled process with `hook` in the loop, as `gmpc simulate` does; the run must
/// succeed.
pub fn run_in_the_loop(compiled: &CompiledProcess, hook: &mut dyn SampleHook) -> RunOutcome {
    let model = CompiledDae::new(&compiled.dae).unwrap();
    let settings = RunSettings::from_procedure(&compiled.procedure).unwrap();
    let outcome = gmpc_runtime::run_with_hook(
        &model,
        &compiled.procedure,
        &settings,
        &mut |_| {},
        Some(hook),
    );
    assert!(outcome.error.is_none(), "{:?}", outcome.error);
    outcome
}

/// The C-in-the-loop trajectory `tr` against `gmpc simulate`'s CSV: every column (but the
/// derivatives) relative to its largest magnitude over the run (at least 1) within `tol`, the
/// variables `mv_cv` within 1e-4.
pub fn compare_trajectories(
    csv: &Path,
    tr: &Trajectory,
    mv_cv: &[String],
    controller: &str,
    tol: f64,
) {
    let (names, rows) = read_csv(csv);
    assert_eq!(rows.len(), tr.len(), "rows of the two runs");
    let scale: Vec<f64> = (0..names.len())
        .map(|c| rows.iter().fold(1.0_f64, |m, r| m.max(r[c + 1].abs())))
        .collect();
    let (mut worst, mut worst_at, mut worst_mv_cv) = (0.0_f64, String::new(), 0.0_f64);
    for (k, row) in rows.iter().enumerate() {
        assert_eq!(row[0], tr.times()[k], "time of row {k}");
        for (i, name) in tr.names().iter().enumerate() {
            if name.starts_with('$') {
                continue;
            }
            let col = names.iter().position(|n| n == name).unwrap();
            let (a, b) = (tr.row(k)[i], row[col + 1]);
            let err = (a - b).abs() / scale[col];
            if mv_cv.iter().any(|n| n == name) {
                worst_mv_cv = worst_mv_cv.max(err);
            }
            if err > worst {
                worst = err;
                worst_at = format!("{name} at t = {}: C loop {a}, Rust loop {b}", row[0]);
            }
        }
    }
    eprintln!("{controller}: worst relative difference of the trajectories {worst:e} ({worst_at})");
    assert!(
        worst_mv_cv <= 1e-4,
        "manipulated/controlled variables differ by {worst_mv_cv:e}"
    );
    assert!(worst <= tol, "{worst_at}");
}
