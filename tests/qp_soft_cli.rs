//! `gmpc qp` on soft output bounds: the infeasible AFTI-16 L1-QP (`mpc.md` §5.1) is
//! `infeasible` with hard bounds and `relaxed` (exit 0, a positive `output_violation`) with a
//! `soft` key, with the same moves from every solver (CDAL at its default tolerance 1e-6).

use assert_cmd::Command;
use gmpc_mpc::file::problem_to_json;
use gmpc_mpc::test_problems::afti16;
use serde_json::{Value, json};

fn run(path: &std::path::Path, solver: &str) -> (bool, Value, String) {
    let out = Command::cargo_bin("gmpc")
        .unwrap()
        .args(["qp", path.to_str().unwrap(), "--solver", solver])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let v = serde_json::from_slice(&out.stdout).unwrap_or(Value::Null);
    (out.status.success(), v, stderr)
}

#[test]
fn infeasible_hard_qp_is_relaxed_with_a_soft_key() {
    let dir = tempfile::tempdir().unwrap();
    let mut j = problem_to_json(&afti16(10));
    j["x0"] = json!([0.0, 5.0, 0.0, 0.0]);
    let hard = dir.path().join("hard.json");
    std::fs::write(&hard, j.to_string()).unwrap();
    let (ok, v, _) = run(&hard, "active-set");
    assert!(!ok);
    assert_eq!(v["status"], "infeasible");

    j["soft"] = json!({"l1": [1000.0, 1000.0], "quadratic": [0.01, 0.01]});
    let soft = dir.path().join("soft.json");
    std::fs::write(&soft, j.to_string()).unwrap();
    let mut moves = Vec::new();
    for solver in ["active-set", "clarabel", "cdal"] {
        let (ok, v, err) = run(&soft, solver);
        assert!(ok, "{solver}: {err}");
        assert_eq!(v["status"], "relaxed", "{solver}: {v}");
        assert!(
            v["output_violation"].as_f64().unwrap() > 1e-3,
            "{solver}: {v}"
        );
        let du: Vec<f64> = v["du"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|r| r.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()))
            .collect();
        assert_eq!(du.len(), 20);
        moves.push(du);
    }
    let scale = moves[1].iter().fold(1.0f64, |m, x| m.max(x.abs()));
    for (k, tol) in [(0, 1e-6), (2, 1e-3)] {
        for (a, b) in moves[k].iter().zip(&moves[1]) {
            assert!((a - b).abs() < tol * scale, "solver {k}: {a} vs {b}");
        }
    }
}
