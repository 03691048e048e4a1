//! Shared by the generated-C tests of the two solvers (`codegen.rs` for CDAL,
//! `codegen_active_set.rs` for the condensed active set): the strict gcc build, the record
//! lines the C test mains read (absolute state, previous input, reference) and their replies
//! (status, iterations, absolute u, moves), and running a built controller over a pipe.

#![allow(dead_code)] // each test file uses a different subset

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// Whether gcc runs here; says that the C tests are skipped when it does not.
pub fn gcc_available() -> bool {
    let ok = Command::new("gcc")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        eprintln!("SKIPPED: gcc not found; the generated C code was not compiled or run");
    }
    ok
}

/// Builds `exe` from `sources` and the test `main` with `gcc -std=c99 -Wall -Wextra -Werror
/// -pedantic -O2`; any warning fails the test.
pub fn gcc_build(sources: &[PathBuf], main: &Path, exe: &Path) {
    let out = Command::new("gcc")
        .args([
            "-std=c99",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-pedantic",
            "-O2",
        ])
        .args(sources)
        .arg(main)
        .arg("-o")
        .arg(exe)
        .arg("-lm")
        .output()
        .expect("gcc runs");
    assert!(
        out.status.success(),
        "gcc failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// One step's record: absolute state, previous input and reference.
#[derive(Clone)]
pub struct Record {
    pub x: Vec<f64>,
    pub u_prev: Vec<f64>,
    pub r: Vec<f64>,
}

/// A reply line of the C test main: status (C numbering), iterations, absolute u, moves.
#[derive(Clone, Debug)]
pub struct Reply {
    pub status: i32,
    pub iterations: usize,
    pub u: Vec<f64>,
    pub moves: Vec<f64>,
}

pub fn parse_reply(line: &str, nu: usize) -> Reply {
    let mut it = line.split_whitespace();
    let status = it.next().unwrap().parse().unwrap();
    let iterations = it.next().unwrap().parse().unwrap();
    let vals: Vec<f64> = it.map(|s| s.parse().unwrap()).collect();
    Reply {
        status,
        iterations,
        u: vals[..nu].to_vec(),
        moves: vals[nu..].to_vec(),
    }
}

pub fn record_line(rec: &Record) -> String {
    let all: Vec<String> = rec
        .x
        .iter()
        .chain(&rec.u_prev)
        .chain(&rec.r)
        .map(|v| format!("{v:e}"))
        .collect();
    all.join(" ") + "\n"
}

/// A documented linearisation point, or zeros when the controller has none.
pub fn lin_or_zero(v: &[f64], n: usize) -> Vec<f64> {
    if v.is_empty() {
        vec![0.0; n]
    } else {
        v.to_vec()
    }
}

/// Runs `exe args` with `input` on stdin to its end; its stdout. The program must succeed.
pub fn run_piped(exe: &Path, args: &[&str], input: &str) -> String {
    let mut child = Command::new(exe)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{} {args:?}: exit {:?}",
        exe.display(),
        out.status
    );
    String::from_utf8(out.stdout).unwrap()
}
