//! Bad input on the flash flowsheet gives a clear error with the time and the quantity, and
//! keeps the partial results: a phase disappearing (the level leaves (0, 1) when V2 is opened
//! fully in open loop), a failed steady state (the gas sink above the feed pressure), a trivial
//! VLE solution (identical guesses for the drum's two phases: the error names `F.Drum.Zgap`,
//! whose lower bound excludes it; at t = 0 there are no rows to keep) and a stem outside
//! [0, 1] requested by a RESET.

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

/// Like [`variant`], with the open-loop PROCESS's PRESET lines of the drum's liquid phase
/// replaced by those of its vapour phase (the same guesses for both phases).
fn identical_phase_guesses(dir: &Path, name: &str, schedule: &str) -> PathBuf {
    let file = variant(dir, name, "", schedule);
    let text = std::fs::read_to_string(&file).unwrap();
    let mut vapour = std::collections::HashMap::new();
    for statement in text.split(';') {
        if let Some((lhs, rhs)) = statement.trim().split_once(":=")
            && let Some(property) = lhs.trim().strip_prefix("Drum.Vap.")
        {
            vapour.insert(property.to_string(), rhs.trim().to_string());
        }
    }
    let replaced: Vec<String> = text
        .split(';')
        .map(|statement| {
            let Some((lhs, _)) = statement.split_once(":=") else {
                return statement.to_string();
            };
            match lhs
                .trim()
                .strip_prefix("Drum.Liq.")
                .and_then(|p| vapour.get(p))
            {
                Some(value) => format!("{lhs}:= {value} "),
                None => statement.to_string(),
            }
        })
        .collect();
    assert!(vapour.len() > 40, "the vapour guesses were found");
    std::fs::write(&file, replaced.join(";")).unwrap();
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

#[test]
fn identical_phase_guesses_give_the_trivial_vle_error_naming_the_phase_gap() {
    let dir = tempfile::tempdir().unwrap();
    let file = identical_phase_guesses(dir.path(), "Trivial", "    CONTINUE FOR 1");
    let text = std::fs::read_to_string(&file).unwrap();
    assert!(text.contains("Drum.Liq.Z := 0.684938"), "{text}");
    let csv = dir.path().join("r.csv");
    let out = simulate(&file, "Trivial", &csv);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("initialisation failed at t = 0"), "{err}");
    // The phases' compressibilities coincide at the failing iterate: Z_V - Z_L ~ 0.
    let gap: f64 = err
        .split("F.Drum.Zgap = ")
        .nth(1)
        .unwrap_or_else(|| panic!("no Zgap in: {err}"))
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(gap.abs() < 1e-6, "{gap}: {err}");
    assert!(err.contains("outside its bounds [0.05, 10]"), "{err}");
    assert!(
        !csv.exists(),
        "no rows exist before a consistent initial point"
    );
}

#[test]
fn the_normal_guesses_are_far_from_the_trivial_bound() {
    // The same open-loop PROCESS with its own guesses runs; the gap stays near 0.46.
    let dir = tempfile::tempdir().unwrap();
    let file = variant(dir.path(), "Normal", "", "    CONTINUE FOR 2");
    let csv = dir.path().join("r.csv");
    let out = simulate(&file, "Normal", &csv);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "F.Drum.Zgap").unwrap();
    for line in lines {
        let gap: f64 = line.split(',').nth(col).unwrap().parse().unwrap();
        assert!((gap - 0.456).abs() < 0.01, "{gap}");
    }
}

#[test]
fn a_reset_of_a_stem_outside_zero_one_stops_with_time_and_keeps_rows() {
    let dir = tempfile::tempdir().unwrap();
    let file = variant(
        dir.path(),
        "Overopen",
        "",
        "    SEQUENCE\n      CONTINUE FOR 1\n      RESET F.V2.stem := 1.2 ; END\n      CONTINUE FOR 1\n    END",
    );
    let csv = dir.path().join("r.csv");
    let out = simulate(&file, "Overopen", &csv);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("RESET sets F.V2.stem = 1.2 at t = 1, outside its bounds [0, 1]"),
        "{err}"
    );
    let rows = std::fs::read_to_string(&csv).unwrap().lines().count() - 1;
    assert!(rows >= 10, "the rows up to t = 1 are kept: {rows}");
}
