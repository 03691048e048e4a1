//! Inputs outside their bounds: an ASSIGNed value is `E126` at compile time (no results file);
//! a RESET to a value outside the bounds stops `gmpc simulate` with exit code 1, an error
//! naming the variable, the value, the bounds and the time, and the rows up to the RESET.

use assert_cmd::Command;
use std::path::{Path, PathBuf};

fn case() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/cases/valve_reset_bounds.gpm")
}

fn simulate(file: &Path, process: &str, out: &Path) -> (Option<i32>, String) {
    let result = Command::cargo_bin("gmpc")
        .expect("binary")
        .arg("simulate")
        .arg(file)
        .args(["--process", process, "--out"])
        .arg(out)
        .output()
        .unwrap();
    (
        result.status.code(),
        String::from_utf8_lossy(&result.stderr).into_owned(),
    )
}

/// The data rows of a partial CSV: (time, stem) per row.
fn rows(csv: &Path) -> Vec<(f64, f64)> {
    let text = std::fs::read_to_string(csv).expect("partial results written");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    assert_eq!(header[0], "time", "{text}");
    let stem = header.iter().position(|h| *h == "V.stem").expect("V.stem");
    lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            (v[0], v[stem])
        })
        .collect()
}

#[test]
fn reset_to_a_literal_outside_the_bounds_stops_the_run_and_keeps_the_rows() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("literal.csv");
    let (code, err) = simulate(&case(), "Literal", &csv);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("RESET sets V.stem = 1.5 at t = 2, outside its bounds [0, 1]"),
        "{err}"
    );
    assert!(
        err.contains("RESET V.stem := 1.5"),
        "points at the RESET: {err}"
    );
    let rows = rows(&csv);
    // Grid 0, 0.5, …, 2: the run stopped at the RESET, the stem never took 1.5.
    assert_eq!(rows.len(), 5, "{rows:?}");
    assert_eq!(rows.last().unwrap().0, 2.0);
    assert!(rows.iter().all(|&(_, s)| s == 0.5), "{rows:?}");
}

#[test]
fn reset_with_old_outside_the_bounds_stops_the_run_after_a_reset_on_the_bound() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("relative.csv");
    let (code, err) = simulate(&case(), "Relative", &csv);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("RESET sets V.stem = 3 at t = 3, outside its bounds [0, 1]"),
        "{err}"
    );
    assert!(
        err.contains("OLD(V.stem) + 2"),
        "points at the RESET: {err}"
    );
    let rows = rows(&csv);
    // The RESET to 1 (on the upper bound) is accepted at t = 2 and the run goes on to t = 3.
    let last = *rows.last().unwrap();
    assert_eq!(last, (3.0, 1.0), "{rows:?}");
    assert!(rows.iter().any(|&(t, s)| t == 2.0 && s == 0.5), "{rows:?}");
}

#[test]
fn assigned_value_outside_the_bounds_is_e126_at_the_assign() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(case()).unwrap();
    let file = dir.path().join("assign.gpm");
    std::fs::write(
        &file,
        text.replacen("V.stem := 0.5 ;", "V.stem := 1.5 ;", 1),
    )
    .unwrap();
    let csv = dir.path().join("assign.csv");
    let (code, err) = simulate(&file, "Literal", &csv);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("E126")
            && err.contains("ASSIGNed value 1.5 of `V.stem` is outside its bounds [0, 1]"),
        "{err}"
    );
    assert!(err.contains("V.stem := 1.5"), "points at the ASSIGN: {err}");
    assert!(
        !csv.exists(),
        "no results for a model that does not compile"
    );
}
