//! Shared by the generated-C closed-loop tests (`codegen_closed_loop.rs` for CDAL,
//! `codegen_active_set_cli.rs` for the condensed active set): running `gmpc codegen` and gcc,
//! reading the generated header's documentation and a results CSV, `gmpc simulate` with the
//! dumped first QP, and the C controller driven over a pipe.

#![allow(dead_code)]

use gmpc_mpc::MpcProblem;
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
