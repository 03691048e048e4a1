//! What `-v` tells (issue 7): `gmpc compile -v` and `gmpc simulate -v` say how many unknowns
//! were hoisted, `--emit hoisted` prints the DAE a run integrates, and the closed-loop `-v`
//! prints per-part sample statistics and a wall-time account that adds up. On a short SL-MPC
//! run of the flash flowsheet (hoisting on and off).
//!
//! References: the number of unknowns M is read from the DAE dump's own `counts:` line; the
//! structural count of `compile --emit dae -v` (parameter-only BLT blocks, no numerics) must
//! equal what the numerical hoisting of `--emit hoisted -v` and of `simulate -v` solved, and
//! each hoisted unknown's residual in `--emit hoisted` must be `var - value` with the value
//! the unknown carries in the dump.

use assert_cmd::Command;
use std::path::{Path, PathBuf};

/// `examples/flash.gpm` with the SL-MPC scenario cut to 3 × 0.2 s, hoisting on or off.
fn short_slmpc(dir: &Path, hoist: bool) -> PathBuf {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/flash.gpm");
    let text = std::fs::read_to_string(path).unwrap();
    let start = text.find("PROCESS FlashSLMPC").unwrap();
    let end = start + text[start..].find("\nEND\n").unwrap();
    let mut process = text[start..end].replace("CONTINUE FOR 100", "CONTINUE FOR 0.2");
    if !hoist {
        process = process.replace(
            "SOLUTIONPARAMETERS\n",
            "SOLUTIONPARAMETERS\n    HoistParameterEquations := FALSE ;\n",
        );
    }
    let file = dir.join(if hoist { "on.gpm" } else { "off.gpm" });
    let text = format!("{}{process}{}", &text[..start], &text[end..]);
    std::fs::write(&file, text).unwrap();
    file
}

/// (stdout, stderr) of a successful `gmpc` run.
fn gmpc(args: &[&str], file: &Path) -> (String, String) {
    let out = Command::cargo_bin("gmpc")
        .unwrap()
        .args(args)
        .arg(file)
        .output()
        .unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    );
    assert!(out.status.success(), "{args:?}: {stderr}");
    (stdout, stderr)
}

/// (N, M, K) of the line "hoisted N of M unknowns (K parameter blocks)".
fn hoisted_line(stderr: &str) -> (usize, usize, usize) {
    let line = stderr
        .lines()
        .find(|l| l.starts_with("hoisted "))
        .unwrap_or_else(|| panic!("no hoisting line in {stderr}"));
    let n: Vec<usize> = line
        .split(|c: char| !c.is_ascii_digit())
        .filter(|w| !w.is_empty())
        .map(|w| w.parse().unwrap())
        .collect();
    (n[0], n[1], n[2])
}

/// States plus algebraics from the dump's `counts:` line.
fn unknowns_of_dump(dump: &str) -> usize {
    let counts = dump.lines().find(|l| l.starts_with("counts:")).unwrap();
    let field = |name: &str| -> usize {
        let at = counts.find(name).unwrap() + name.len();
        counts[at..]
            .trim_start()
            .split(|c: char| !c.is_ascii_digit())
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    field("states") + field("algebraic")
}

#[test]
fn compile_and_simulate_say_how_many_unknowns_are_hoisted() {
    let dir = tempfile::tempdir().unwrap();
    let on = short_slmpc(dir.path(), true);
    let process = ["--process", "FlashSLMPC"];
    let (dae, err) = gmpc(
        &[&["compile", "--emit", "dae", "-v"][..], &process].concat(),
        &on,
    );
    let (n, m, k) = hoisted_line(&err);
    assert_eq!(m, unknowns_of_dump(&dae));
    assert!(n > 100 && n < m && k > 0 && k <= n, "{err}");
    // The structural count is what the numerical hoisting solves.
    let (hoisted, err) = gmpc(
        &[&["compile", "--emit", "hoisted", "-v"][..], &process].concat(),
        &on,
    );
    assert_eq!(hoisted_line(&err), (n, m, k));
    assert_eq!(unknowns_of_dump(&hoisted), m);
    let csv = dir.path().join("on.csv");
    let out = ["--out", csv.to_str().unwrap(), "-v"];
    let (_, err) = gmpc(&[&["simulate"][..], &process, &out].concat(), &on);
    assert_eq!(hoisted_line(&err), (n, m, k));
    // Without `-v` nothing of it.
    let (_, quiet) = gmpc(&[&["compile", "--emit", "dae"][..], &process].concat(), &on);
    assert!(!quiet.contains("hoisted"), "{quiet}");
    // Switched off: nothing hoisted, the count of what could be is still given.
    let off = short_slmpc(dir.path(), false);
    let (_, err) = gmpc(&[&["simulate"][..], &process, &out].concat(), &off);
    let line = err.lines().find(|l| l.starts_with("hoisted ")).unwrap();
    assert_eq!(
        line,
        format!(
            "hoisted 0 of {m} unknowns (HoistParameterEquations := FALSE; {n} are parameter-only in {k} blocks)"
        )
    );
}

/// `(name, value)` of each `name : Type = value …` variable line of a DAE dump.
fn values(dump: &str) -> Vec<(String, f64)> {
    dump.lines()
        .filter_map(|l| {
            let (name, rest) = l.trim().split_once(" : ")?;
            let value = rest.split_once(" = ")?.1.split_whitespace().next()?;
            Some((name.to_owned(), value.parse().ok()?))
        })
        .collect()
}

#[test]
fn emit_hoisted_fixes_the_parameter_only_unknowns_at_their_solved_values() {
    let dir = tempfile::tempdir().unwrap();
    let on = short_slmpc(dir.path(), true);
    let process = ["--process", "FlashSLMPC"];
    let (dae, _) = gmpc(&[&["compile", "--emit", "dae"][..], &process].concat(), &on);
    let (hoisted, _) = gmpc(
        &[&["compile", "--emit", "hoisted"][..], &process].concat(),
        &on,
    );
    assert_ne!(dae, hoisted);
    // The feed's temperature is parameter-only (the feed flash): its guess in `dae`, its
    // solved value in `hoisted`, and its own residual `F.Feed.T - value` there.
    let value = |dump: &str| {
        values(dump)
            .into_iter()
            .find(|(n, _)| n == "F.Feed.T")
            .unwrap()
            .1
    };
    let (guess, solved) = (value(&dae), value(&hoisted));
    assert!(
        guess != solved && (solved - guess).abs() < 1.0,
        "{guess} {solved}"
    );
    let residual = format!("F.Feed.T - {solved}");
    assert!(
        hoisted.lines().any(|l| l.contains(&residual)),
        "no residual {residual:?} in the hoisted DAE"
    );
    assert!(!dae.lines().any(|l| l.contains(&residual)));
}

/// The value of the account line `what` (its last field).
fn account_line(err: &str, what: &str) -> f64 {
    let l = err
        .lines()
        .find(|l| l.trim_start().starts_with(what))
        .unwrap_or_else(|| panic!("no {what} in {err}"));
    l.split_whitespace().last().unwrap().parse().unwrap()
}

#[test]
fn the_closed_loop_time_split_and_account_add_up() {
    let dir = tempfile::tempdir().unwrap();
    let on = short_slmpc(dir.path(), true);
    let csv = dir.path().join("on.csv");
    let args = [
        "simulate",
        "--process",
        "FlashSLMPC",
        "--out",
        csv.to_str().unwrap(),
        "-v",
    ];
    let (_, err) = gmpc(&args, &on);
    // 0.6 s at Ts = 0.02: 30 samples.
    assert!(err.contains("controller DrumMPC: 30 samples"), "{err}");
    let row = |part: &str| -> Vec<f64> {
        let l = err
            .lines()
            .find(|l| l.split_whitespace().next() == Some(part))
            .unwrap_or_else(|| panic!("no {part} row in {err}"));
        l.split_whitespace()
            .skip(1)
            .map(|v| v.parse().unwrap())
            .collect()
    };
    for part in ["linearise", "discretise", "solve", "integrate", "sample"] {
        let [median, mean, p95, max, _total] = row(part)[..] else {
            panic!("{part}: five figures")
        };
        assert!(median <= p95 && p95 <= max && mean <= max, "{part}: {err}");
    }
    // The parts' totals add up to the sample row (3 decimals each).
    let total = |part: &str| row(part)[4];
    let parts: f64 = ["linearise", "discretise", "solve", "integrate"]
        .iter()
        .map(|p| total(p))
        .sum();
    assert!((parts - total("sample")).abs() <= 2.5e-3, "{err}");
    // The account's stages and `other` add up to its total (4 decimals each).
    let stages = [
        "read, parse, compile",
        "hoisting",
        "runtime model",
        "controller set-up",
        "run up to the first sample",
        "samples: controllers",
        "samples: runner between them",
        "run after the last sample",
        "controller columns",
        "metrics, time split",
        "results file",
        "other",
    ];
    let sum: f64 = stages.iter().map(|s| account_line(&err, s)).sum();
    assert!((sum - account_line(&err, "total")).abs() <= 7e-4, "{err}");
    // The samples in the account are the samples of the split: the sum of the per-sample
    // parts lies within the span from the first sample's start to the last one's end.
    let span = account_line(&err, "samples: controllers")
        + account_line(&err, "samples: runner between them");
    assert!(total("sample") <= span + 2e-3, "{err}");
    // Without -vv there is no per-sample table.
    assert!(!err.contains("per-sample time split"), "{err}");
    let vv = [&args[..5], &["-vv"]].concat();
    let (_, err) = gmpc(&vv, &on);
    assert!(err.contains("per-sample time split"), "{err}");
    assert_eq!(
        err.lines()
            .filter(|l| l.split_whitespace().count() == 6
                && l.split_whitespace()
                    .next()
                    .is_some_and(|k| k.parse::<usize>().is_ok()))
            .count(),
        30,
        "one row per sample: {err}"
    );
}
