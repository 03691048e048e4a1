//! Bad input on the flash flowsheet gives a clear error with the time and the quantity, and
//! keeps the partial results: a phase disappearing (the level leaves (0, 1) when V2 is opened
//! fully in open loop) and a failed steady state (the gas sink above the feed pressure).

use assert_cmd::Command;
use std::path::{Path, PathBuf};

/// A file that `USE`s the example and adds `process`, built from the open-loop LMPC PROCESS
/// of the example (its ASSIGN and guesses) with a new SCHEDULE and extra SET lines.
fn variant(dir: &Path, name: &str, set: &str, schedule: &str) -> PathBuf {
    let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/flash.gpm");
    let text = std::fs::read_to_string(&example).unwrap();
    let start = text.find("PROCESS FlashLMPC").unwrap();
    let end = start + text[start..].find("  CONTROLLER").unwrap();
    let body = text[start..end].replace("PROCESS FlashLMPC", &format!("PROCESS {name}"));
    let file = dir.join(format!("{name}.gpm"));
    std::fs::write(
        &file,
        format!(
            "USE \"{}\" ;\n{body}  SET\n{set}\n  SCHEDULE\n{schedule}\nEND\n",
            example.display()
        ),
    )
    .unwrap();
    file
}

fn simulate(file: &Path, process: &str, out: &Path) -> std::process::Output {
    Command::cargo_bin("gmpc")
        .unwrap()
        .arg("simulate")
        .arg(file)
        .args(["--process", process, "--out"])
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn level_leaving_the_drum_stops_with_time_and_quantity_and_keeps_results() {
    let dir = tempfile::tempdir().unwrap();
    let file = variant(
        dir.path(),
        "Drain",
        "",
        "    SEQUENCE\n      RESET F.V2.stem := 1.0 ; END\n      CONTINUE FOR 300\n    END",
    );
    let csv = dir.path().join("drain.csv");
    let out = simulate(&file, "Drain", &csv);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("F.Drum.level"), "{err}");
    assert!(err.contains("left its bounds [0, 1] at t = "), "{err}");
    // The liquid drains in about a minute with V2 fully open (18.7 kg/s capacity vs 4.4 fed).
    let at: f64 = err
        .split("left its bounds [0, 1] at t = ")
        .nth(1)
        .unwrap()
        .split(|c: char| !(c.is_ascii_digit() || c == '.'))
        .next()
        .unwrap()
        .trim_end_matches('.')
        .parse()
        .unwrap();
    assert!(at > 10.0 && at < 200.0, "{at}");
    let rows = std::fs::read_to_string(&csv).unwrap().lines().count() - 1;
    assert!(rows > 10, "partial results: {rows} rows");
}

#[test]
fn a_steady_state_that_does_not_exist_fails_at_t0_naming_the_unknowns() {
    let dir = tempfile::tempdir().unwrap();
    // Gas sink at 75 bar, above the 70 bar feed: no flow-through steady state exists.
    let file = variant(
        dir.path(),
        "NoSteady",
        "    F.GasProduct.Pset := 75.0 ;",
        "    CONTINUE FOR 1",
    );
    let out = simulate(&file, "NoSteady", &dir.path().join("r.csv"));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("initialisation failed at t = 0"), "{err}");
    assert!(err.contains("unknowns: F."), "{err}");
}
