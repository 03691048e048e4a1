//! `gmpc simulate` of a plant whose equation sums over a unit array (`total = SIGMA(T.q)`): the
//! `total` column equals the sum of the three `q` columns in every row, and each tank follows
//! its analytic solution; without the reduction, `gmpc check` reports E114 with its hint.

use assert_cmd::Command;

mod control_common;

/// Three first-order tanks `$h = c - q`, `q = k h`, `h(0) = 0` (so `q = c (1 - exp(-k t))`),
/// with different `k`, and their total outflow.
const PLANT: &str = r#"
TYPE
  Level = 0.0 : -1E9 : 1E9 UNIT = "1"
  Rate1 = 0.0 : -1E9 : 1E9 UNIT = "1/s"
END
MODEL Tank
  PARAMETER
    k AS REAL DEFAULT 1.0 UNIT = "1/s"
    c AS REAL DEFAULT 1.0 UNIT = "1/s"
  VARIABLE
    h AS Level
    q AS Rate1
  EQUATION
    $h = c - q ;
    q = k * h ;
END
MODEL Plant
  UNIT
    T AS ARRAY(3) OF Tank
  SET
    T(2).k := 2.0 ;
    T(3).k := 0.5 ;
  VARIABLE
    total AS Rate1
  EQUATION
    total = SIGMA(T.q) ;
END
PROCESS P
  UNIT F AS Plant
  INITIAL
    WITHIN F DO
      T(1).h = 0 ; T(2).h = 0 ; T(3).h = 0 ;
    END
  SOLUTIONPARAMETERS
    EndTime := 2 ;
    ReportingInterval := 0.1 ;
END
"#;

fn gmpc() -> Command {
    Command::cargo_bin("gmpc").expect("binary")
}

#[test]
fn the_sum_over_a_unit_array_equals_the_sum_of_its_columns() {
    let (ok, stderr, table, _dir) = control_common::run(PLANT, None, &[]);
    assert!(ok, "{stderr}");
    let (time, total) = (table.col("time"), table.col("F.total"));
    let q = ["F.T(1).q", "F.T(2).q", "F.T(3).q"].map(|n| table.col(n));
    assert!(time.len() >= 21, "{} rows", time.len());
    assert_eq!(*time.last().unwrap(), 2.0);
    for (r, (&t, &sum_column)) in time.iter().zip(&total).enumerate() {
        let sum: f64 = q.iter().map(|c| c[r]).sum();
        assert!(
            (sum_column - sum).abs() <= 1e-12,
            "t = {t}: total {sum_column} vs sum {sum}"
        );
        // Independent reference: q_i = 1 - exp(-k_i t), to the integrator's tolerance.
        for (c, k) in q.iter().zip([1.0, 2.0, 0.5]) {
            let exact = 1.0 - (-k * t).exp();
            assert!(
                (c[r] - exact).abs() <= 1e-3,
                "t = {t}: q {} vs {exact}",
                c[r]
            );
        }
    }
    // Not trivially zero: the tanks have filled.
    assert!(*total.last().unwrap() > 2.0);
}

#[test]
fn a_unit_array_without_an_index_is_e114_with_a_hint() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("tanks.gpm");
    std::fs::write(&model, PLANT.replace("SIGMA(T.q)", "T.q")).unwrap();
    let result = gmpc().arg("check").arg(&model).output().unwrap();
    assert_eq!(result.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(stderr.contains("[E114]"), "{stderr}");
    assert!(stderr.contains("unit array `T` needs an index"), "{stderr}");
    assert!(
        stderr.contains("`T(1).q`") && stderr.contains("`SIGMA(T.q)`"),
        "{stderr}"
    );
}
