//! The port-connected flowsheet example initialises at its STEADY_STATE (the drum's
//! `L = Cv * SQRT(ML)` block used to be clamped onto `ML = 0`, where the derivative is infinite)
//! and the run stays at that steady state until the first input change; its controller then
//! runs to the end of the schedule.

use assert_cmd::Command;
use std::path::Path;

#[test]
fn flowsheet_steady_state_run_succeeds() {
    let dir = tempfile::tempdir().unwrap();
    let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/flowsheet.gpm");
    let out = dir.path().join("results.csv");
    let output = Command::cargo_bin("gmpc")
        .unwrap()
        .current_dir(dir.path()) // LINEARISE writes tc_t.json relative to the working directory
        .arg("simulate")
        .arg(&example)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    assert!(!stderr.contains("initialisation failed"), "{stderr}");
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    let (ml, l, t) = (col("P.V201.ML"), col("P.V201.L"), col("time"));
    let first = &rows[0];
    assert_eq!(first[t], 0.0);
    // Steady state of the drum: L = Cv * SQRT(ML) with Cv = 0.4, ML strictly positive.
    assert!(first[ml] > 0.0, "ML = {}", first[ml]);
    assert!(
        (first[l] - 0.4 * first[ml].sqrt()).abs() < 1e-8,
        "L = {}, ML = {}",
        first[l],
        first[ml]
    );
    // Nothing changes before the controller is activated at t = 30 (its first move applies
    // at t = 30): it is a steady state.
    for row in rows.iter().filter(|r| r[t] < 30.0) {
        for (k, (a, b)) in row.iter().zip(first).enumerate() {
            if !header[k].starts_with("P.") {
                continue; // time and the controller's (not yet active) columns
            }
            assert!(
                (a - b).abs() <= 1e-6 * (1.0 + b.abs()),
                "{} moved from {b} to {a} at t = {}",
                header[k],
                row[t]
            );
        }
    }
    assert!(dir.path().join("tc_t.json").exists());
    // The controller (PurityCtl, active from t = 30) runs to the end of the schedule with
    // finite inputs (it used to stop at t = 232 on a NaN coolant temperature).
    let (tc, qf) = (col("P.R101.Tc"), col("P.V201.Qf"));
    assert_eq!(rows.last().unwrap()[t], 270.0);
    assert!(rows.iter().all(|r| r[tc].is_finite() && r[qf].is_finite()));
    // Every QP (ZOH model over 60 samples, soft bound, CONTROL 10) is solved (status 0) or
    // relaxed (4); with Euler at this SAMPLE most ended NumericalError.
    let status = col("PurityCtl.status");
    let sampled: Vec<f64> = rows
        .iter()
        .filter(|r| r[t] >= 30.0 && r[status].is_finite())
        .map(|r| r[status])
        .collect();
    assert!(!sampled.is_empty());
    assert!(
        sampled.iter().all(|&s| s == 0.0 || s == 4.0),
        "statuses {sampled:?}"
    );
}
