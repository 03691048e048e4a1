//! A failed open-loop run keeps its rows up to the failure in either results format: the JSON
//! file is written from the table in memory as the CSV file is (the interrupted runs of
//! `interrupt_cli.rs` take the same path).

use assert_cmd::Command;
use std::path::Path;

#[test]
fn a_failed_run_writes_its_rows_up_to_the_failure_as_json() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("nan.json");
    std::fs::write(&out, "an earlier result").unwrap();
    let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/cases/nan_residual.gpm");
    let o = Command::cargo_bin("gmpc")
        .unwrap()
        .args(["simulate", "--format", "json", "--out"])
        .arg(&out)
        .arg(&case)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("E401") && stderr.contains("SQRT(M.x)"),
        "{stderr}"
    );
    let note = format!("note: the 5 rows up to t = 1 are in {}", out.display());
    assert!(stderr.contains(&note), "{stderr}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let numbers = |v: &serde_json::Value| -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    // x' = -1 from x = 1: the reporting grid every 0.25 up to x = 0 at t = 1, where SQRT fails.
    let times = numbers(&json["time"]);
    assert_eq!(times, [0.0, 0.25, 0.5, 0.75, 1.0]);
    let x = numbers(&json["values"]["M.x"]);
    let y = numbers(&json["values"]["M.y"]);
    for ((t, x), y) in times.iter().zip(&x).zip(&y) {
        assert!((x - (1.0 - t)).abs() < 1e-9, "x({t}) = {x}");
        assert!((y - x.max(0.0).sqrt()).abs() < 1e-6, "y({t}) = {y}");
    }
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["nan.json"]);
}
