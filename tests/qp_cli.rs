//! `gmpc qp`: the problem file round trip through the binary, for every solver, and the exit
//! codes and messages on bad input.

use assert_cmd::Command;
use gmpc_mpc::file::problem_to_json;
use gmpc_mpc::test_problems::afti16;
use serde_json::Value;

fn write(dir: &tempfile::TempDir, name: &str, text: &str) -> std::path::PathBuf {
    let path = dir.path().join(name);
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn solves_the_afti16_reference_qp_with_every_solver() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(&dir, "afti.json", &problem_to_json(&afti16(10)).to_string());
    for solver in ["cdal", "active-set", "clarabel"] {
        let out = Command::cargo_bin("gmpc")
            .unwrap()
            .args(["qp", path.to_str().unwrap(), "--solver", solver])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{solver}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["status"], "solved", "{solver}");
        let du = v["du"].as_array().unwrap();
        assert_eq!(du.len(), 10);
        // mpc.md §2.3: Δu₀* = (−19.130074, 25.000000); CDAL at its default tolerance 1e-6.
        let tol = if solver == "cdal" { 1e-3 } else { 2e-6 };
        assert!(
            (du[0][0].as_f64().unwrap() + 19.130074).abs() < tol,
            "{solver}: {v}"
        );
        assert!(
            (du[0][1].as_f64().unwrap() - 25.0).abs() < tol,
            "{solver}: {v}"
        );
        assert!(v["objective"].as_f64().unwrap() > 0.0);
        assert!(v["iterations"].as_u64().unwrap() > 0);
        assert!(v["solve_time_s"].as_f64().unwrap() > 0.0);
    }
}

#[test]
fn bad_files_name_the_field_and_fail() {
    let dir = tempfile::tempdir().unwrap();
    let mut j = problem_to_json(&afti16(5));
    j["Wdu"] = serde_json::json!([[0.1, 0.2], [0.0, 0.1]]);
    let path = write(&dir, "bad.json", &j.to_string());
    let out = Command::cargo_bin("gmpc")
        .unwrap()
        .args(["qp", path.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("`Wdu`"));
    let out = Command::cargo_bin("gmpc")
        .unwrap()
        .args(["qp", dir.path().join("missing.json").to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn an_infeasible_problem_reports_infeasible() {
    let dir = tempfile::tempdir().unwrap();
    let mut j = problem_to_json(&afti16(10));
    j["x0"] = serde_json::json!([0.0, 3.0, 0.0, 0.0]);
    j["du_min"] = serde_json::json!([-0.1, -0.1]);
    j["du_max"] = serde_json::json!([0.1, 0.1]);
    let path = write(&dir, "infeasible.json", &j.to_string());
    for solver in ["cdal", "clarabel"] {
        let out = Command::cargo_bin("gmpc")
            .unwrap()
            .args(["qp", path.to_str().unwrap(), "--solver", solver])
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(1), "{solver}");
        let v: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["status"], "infeasible", "{solver}");
    }
}
