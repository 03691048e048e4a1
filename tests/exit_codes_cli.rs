//! The exit-code table of README "Exit codes" (and `src/commands/mod.rs`), command by command:
//! 0 success; 1 the model or the run (diagnostics, a failed run, an invalid problem or
//! CONTROLLER, bad data); 2 usage or IO (a bad command line, a name the model or file does not
//! have, an unreadable input, an unwritable output). The interrupt codes 130 / 143 are
//! `interrupt_cli.rs`'s. Each case is small (the tank of `tests/cases/tank_reset.gpm`, the
//! CSTR of `examples/cstr_mpc.gpm` compiled, never run), and every file is in a temp dir.

use assert_cmd::Command;
use std::path::{Path, PathBuf};

fn repo(path: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(path)
        .display()
        .to_string()
}

/// Runs `gmpc ARGS` in `dir` and asserts its exit code (and that it did not panic).
fn expect(dir: &Path, what: &str, args: &[&str], code: i32) {
    let out = Command::cargo_bin("gmpc")
        .unwrap()
        .current_dir(dir)
        .args(args)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(code),
        "{what}: gmpc {args:?}\n{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{what}: {stderr}");
}

/// The temp dir with the files the cases use: `broken.gpm` (a syntax error), `results.csv`
/// (a results file with columns `time,a`), `bad.csv` (an unparsable value), `bad.json` (not
/// an MPC problem).
fn fixtures() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().to_path_buf();
    std::fs::write(p.join("broken.gpm"), "MODEL M\n  VARIABLE x AS\nEND\n").unwrap();
    std::fs::write(p.join("results.csv"), "time,a\n0,1\n1,2\n").unwrap();
    std::fs::write(p.join("bad.csv"), "time,a\n0,1\n1,oops\n").unwrap();
    std::fs::write(p.join("bad.json"), "{}").unwrap();
    (dir, p)
}

#[test]
fn check_and_compile() {
    let (_keep, d) = fixtures();
    let tank = repo("tests/cases/tank_reset.gpm");
    expect(&d, "clean", &["check", &tank], 0);
    expect(&d, "diagnostics", &["check", "broken.gpm"], 1);
    expect(&d, "unreadable", &["check", "missing.gpm"], 2);
    expect(&d, "no file (clap)", &["check"], 2);
    expect(&d, "unknown option (clap)", &["check", &tank, "--nope"], 2);
    expect(&d, "flat", &["compile", "--emit", "flat", &tank], 0);
    expect(
        &d,
        "diagnostics",
        &["compile", "--emit", "flat", "broken.gpm"],
        1,
    );
    let unknown = ["compile", "--emit", "flat", &tank, "--process", "Nope"];
    expect(&d, "unknown --process", &unknown, 2);
    let unknown = ["compile", "--emit", "hoisted", &tank, "--process", "Nope"];
    expect(&d, "unknown --process (hoisted)", &unknown, 2);
    expect(
        &d,
        "bad --emit (clap)",
        &["compile", "--emit", "x", &tank],
        2,
    );
}

#[test]
fn simulate() {
    let (_keep, d) = fixtures();
    let tank = repo("tests/cases/tank_reset.gpm");
    expect(&d, "success", &["simulate", &tank, "--out", "t.csv"], 0);
    expect(&d, "diagnostics", &["simulate", "broken.gpm"], 1);
    let nan = repo("tests/cases/nan_residual.gpm");
    expect(&d, "failed run", &["simulate", &nan, "--out", "n.csv"], 1);
    let vars = ["simulate", &tank, "--out", "t.csv", "--vars", "T.nope"];
    expect(&d, "unknown --vars", &vars, 2);
    let process = ["simulate", &tank, "--out", "t.csv", "--process", "Nope"];
    expect(&d, "unknown --process", &process, 2);
    expect(&d, "unreadable", &["simulate", "missing.gpm"], 2);
    let unwritable = ["simulate", &tank, "--out", "no/such/dir/t.csv"];
    expect(&d, "unwritable --out", &unwritable, 2);
    expect(
        &d,
        "bad --format (clap)",
        &["simulate", &tank, "--format", "x"],
        2,
    );
}

#[test]
fn linearize() {
    let (_keep, d) = fixtures();
    let tank = repo("tests/cases/tank_reset.gpm");
    let ok = ["linearize", &tank, "--inputs", "T.Fin", "--outputs", "T.h"];
    expect(&d, "success", &ok, 0);
    let unknown = ["linearize", &tank, "--inputs", "T.Fx", "--outputs", "T.h"];
    expect(&d, "unknown --inputs name (E302)", &unknown, 2);
    let not_input = ["linearize", &tank, "--inputs", "T.h", "--outputs", "T.h"];
    expect(&d, "not ASSIGNed (E301)", &not_input, 2);
    let negative = [&ok[..], &["--at-time=-1"]].concat();
    expect(&d, "--at-time outside the run (E420)", &negative, 2);
    let no_state = [
        "linearize",
        &tank,
        "--inputs",
        "T.Fin",
        "--outputs",
        "T.Fin",
    ];
    expect(&d, "output without a state (E304)", &no_state, 1);
    let unwritable = [&ok[..], &["--out", "no/such/dir/lin.json"]].concat();
    expect(&d, "unwritable --out", &unwritable, 2);
    expect(&d, "missing --inputs (clap)", &["linearize", &tank], 2);
}

/// `base` then `extra`.
fn with<'a>(base: &[&'a str], extra: &[&'a str]) -> Vec<&'a str> {
    [base, extra].concat()
}

#[test]
fn plot_qp_codegen_study() {
    let (_keep, d) = fixtures();
    let plot = ["plot", "results.csv", "--vars", "a", "--out", "f.svg"];
    expect(&d, "plot", &plot, 0);
    let column = ["plot", "results.csv", "--vars", "b", "--out", "f.svg"];
    expect(&d, "plot: no such column", &column, 2);
    let bad = ["plot", "bad.csv", "--vars", "a", "--out", "f.svg"];
    expect(&d, "plot: bad value", &bad, 1);
    let missing = ["plot", "none.csv", "--vars", "a", "--out", "f.svg"];
    expect(&d, "plot: unreadable", &missing, 2);
    let pdf = ["plot", "results.csv", "--vars", "a", "--out", "f.pdf"];
    expect(&d, "plot: bad --out", &pdf, 2);

    expect(&d, "qp: unreadable", &["qp", "none.json"], 2);
    expect(&d, "qp: not a problem", &["qp", "bad.json"], 1);

    let cstr = repo("examples/cstr_mpc.gpm");
    let codegen = ["codegen", cstr.as_str(), "--out", "c"];
    let unknown = ["--process", "CSTR_LMPC", "--controller", "Nope"];
    expect(
        &d,
        "codegen: unknown --controller",
        &with(&codegen, &unknown),
        2,
    );
    let process = ["--process", "Nope", "--controller", "TempCtl"];
    expect(
        &d,
        "codegen: unknown --process",
        &with(&codegen, &process),
        2,
    );
    expect(&d, "codegen: no --controller", &codegen, 2);
    let sl = ["--process", "CSTR_SLMPC", "--controller", "TempCtl"];
    let what = "codegen: SL-MPC has no fixed model (E430)";
    expect(&d, what, &with(&codegen, &sl), 1);
    let problem = ["codegen", "bad.json", "--out", "c"];
    expect(&d, "codegen: a problem file needs --name", &problem, 2);
    let named = with(&problem, &["--name", "m"]);
    expect(&d, "codegen: not a problem", &named, 1);
    assert!(!d.join("c").exists(), "nothing generated");

    let study = ["study", &cstr, "--processes", "Nope", "--out", "s"];
    expect(&d, "study: unknown PROCESS", &study, 2);
    expect(
        &d,
        "study: unreadable",
        &["study", "missing.gpm", "--out", "s"],
        2,
    );
}
