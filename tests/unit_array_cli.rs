//! `gmpc simulate` of a plant whose equation sums over a unit array (`total = SIGMA(T.q)`): the
//! `total` column equals the sum of the three `q` columns in every row, and each tank follows
//! its analytic solution; without the reduction, `gmpc check` reports E114 with its hint.

use assert_cmd::Command;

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
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("tanks.gpm");
    std::fs::write(&model, PLANT).unwrap();
    let out = dir.path().join("tanks.csv");
    let result = gmpc()
        .arg("simulate")
        .arg(&model)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(result.status.success(), "{stderr}");
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let column = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("no column {name} in {header:?}"))
    };
    let (time, total) = (column("time"), column("F.total"));
    let q = [column("F.T(1).q"), column("F.T(2).q"), column("F.T(3).q")];
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert!(rows.len() >= 21, "{} rows", rows.len());
    assert_eq!(rows.last().unwrap()[time], 2.0);
    for row in &rows {
        let sum: f64 = q.iter().map(|&c| row[c]).sum();
        assert!(
            (row[total] - sum).abs() <= 1e-12,
            "t = {}: total {} vs sum {sum}",
            row[time],
            row[total]
        );
        // Independent reference: q_i = 1 - exp(-k_i t), to the integrator's tolerance.
        for (&c, k) in q.iter().zip([1.0, 2.0, 0.5]) {
            let exact = 1.0 - (-k * row[time]).exp();
            assert!(
                (row[c] - exact).abs() <= 1e-3,
                "t = {}: q {} vs {exact}",
                row[time],
                row[c]
            );
        }
    }
    // Not trivially zero: the tanks have filled.
    assert!(rows.last().unwrap()[total] > 2.0);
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
