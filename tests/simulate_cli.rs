//! `gmpc simulate` end to end: the results file (header, shape, formats, `--vars`), the summary
//! line, exit code 1 with partial results for bad input, 2 for usage and IO errors.

use assert_cmd::Command;
use std::path::{Path, PathBuf};

fn case(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/cases")
        .join(name)
}

fn gmpc() -> Command {
    Command::cargo_bin("gmpc").expect("binary")
}

fn stderr(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn csv_has_time_first_then_every_variable_and_input() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("tank.csv");
    let result = gmpc()
        .arg("simulate")
        .arg(case("tank_reset.gpm"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(result.status.success(), "{}", stderr(&result));
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("time,T.h,T.Fout,T.Fin"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert!(rows.iter().all(|r| r.len() == 4));
    // Grid 0, 0.5, …, 10.5 (22 rows), the second row at the RESET, the root of the
    // CONTINUE UNTIL and the STOP time: 25 rows.
    assert_eq!(rows.len(), 25, "{text}");
    assert_eq!(rows[0][0], 0.0);
    assert!(rows.windows(2).all(|w| w[1][0] >= w[0][0]), "time ascends");
    let err = stderr(&result);
    assert!(err.contains("t = 5: inflow stepped"), "{err}");
    assert!(
        err.contains("steps") && err.contains("Jacobian evaluations") && err.contains(" s"),
        "summary line: {err}"
    );
}

#[test]
fn vars_selects_columns_and_json_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("tank.json");
    let result = gmpc()
        .arg("simulate")
        .arg(case("tank_reset.gpm"))
        .args(["--format", "json", "--vars", "T.Fin,$T.h"])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(result.status.success(), "{}", stderr(&result));
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(doc["names"], serde_json::json!(["T.Fin", "$T.h"]));
    let times = doc["time"].as_array().unwrap();
    assert_eq!(times.len(), 25);
    // $h(0) = (Fin - k h) / A = (1 - 0.5) / 2.
    let dh0 = doc["values"]["$T.h"][0].as_f64().unwrap();
    assert!((dh0 - 0.25).abs() < 1e-12, "{dh0}");
}

#[test]
fn unknown_variable_in_vars_is_an_error_listing_the_variables() {
    let dir = tempfile::tempdir().unwrap();
    let result = gmpc()
        .arg("simulate")
        .arg(case("tank_reset.gpm"))
        .args(["--vars", "T.nope"])
        .arg("--out")
        .arg(dir.path().join("x.csv"))
        .output()
        .unwrap();
    assert_eq!(result.status.code(), Some(2), "a usage error");
    let err = stderr(&result);
    assert!(
        err.contains("T.nope") && err.contains("T.h, T.Fout, T.Fin"),
        "{err}"
    );
}

#[test]
fn nan_residual_exits_1_with_the_rows_up_to_the_failure() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("nan.csv");
    let result = gmpc()
        .arg("simulate")
        .arg(case("nan_residual.gpm"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(result.status.code(), Some(1));
    let err = stderr(&result);
    assert!(
        err.contains("E401") && err.contains("t = 1") && err.contains("SQRT(M.x)"),
        "{err}"
    );
    let text = std::fs::read_to_string(&out).expect("partial results written");
    assert_eq!(text.lines().next(), Some("time,M.x,M.y"));
    assert_eq!(text.lines().count(), 1 + 5, "{text}");
}

#[test]
fn failed_initialisation_and_never_triggering_until_exit_1() {
    let dir = tempfile::tempdir().unwrap();
    let result = gmpc()
        .arg("simulate")
        .arg(case("init_fail.gpm"))
        .arg("--out")
        .arg(dir.path().join("init.csv"))
        .output()
        .unwrap();
    assert_eq!(result.status.code(), Some(1));
    let err = stderr(&result);
    assert!(
        err.contains("initialisation failed") && err.contains("M.z"),
        "{err}"
    );

    let out = dir.path().join("never.csv");
    let result = gmpc()
        .arg("simulate")
        .arg(case("until_never.gpm"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(result.status.code(), Some(1));
    let err = stderr(&result);
    assert!(
        err.contains("did not become true before EndTime = 20"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_to_string(&out).unwrap().lines().count(),
        1 + 21
    );
}

#[test]
fn unwritable_output_exits_2() {
    let result = gmpc()
        .arg("simulate")
        .arg(case("tank_reset.gpm"))
        .args(["--out", "/nonexistent-dir/results.csv"])
        .output()
        .unwrap();
    assert_eq!(result.status.code(), Some(2), "an IO error");
    assert!(stderr(&result).contains("cannot write /nonexistent-dir/results.csv"));
}

#[test]
fn open_loop_cstr_simulates() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cstr.csv");
    let result = gmpc()
        .arg("simulate")
        .arg(case("cstr_open_loop.gpm"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(result.status.success(), "{}", stderr(&result));
    let text = std::fs::read_to_string(&out).unwrap();
    assert_eq!(
        text.lines().next(),
        Some("time,R1.Ca,R1.T,R1.k,R1.r,R1.Q,R1.F,R1.Caf,R1.Tf,R1.Tc")
    );
}

#[test]
fn readme_main_job_simulates_the_tank_example() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("tank.csv");
    let result = gmpc()
        .arg("simulate")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/tank.gpm"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(result.status.success(), "{}", stderr(&result));
    let text = std::fs::read_to_string(&out).unwrap();
    assert_eq!(text.lines().next(), Some("time,T.h,T.Fout,T.Fin"));
    assert!(stderr(&result).contains("(STOP)"));
}
