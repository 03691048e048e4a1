//! `gmpc simulate` of three tanks draining into a mixer with an array of inlets
//! (`In AS ARRAY(N) OF INLET Liquid`, `Out.F = SIGMA(In.F)`), connected as whole arrays
//! (`T.Out -> M.In`): the mixer's outflow equals the sum of the tanks' outflow columns in every
//! row (1e-12) and the analytic mass balance `Σ (1 - exp(-k_i t))` (to the integrator's
//! tolerance); with one inlet left open, `gmpc check` reports E127 naming it, with a hint.

use assert_cmd::Command;

const PLANT: &str = r#"
TYPE
  Level = 0.0 : -1E9 : 1E9 UNIT = "1"
  Rate1 = 0.0 : -1E9 : 1E9 UNIT = "1/s"
END
PORT_TYPE Liquid
  F AS Rate1
END
MODEL Tank
  PARAMETER
    k AS REAL DEFAULT 1.0 UNIT = "1/s"
    c AS REAL DEFAULT 1.0 UNIT = "1/s"
  VARIABLE
    h AS Level
  PORT
    Out AS OUTLET Liquid
  EQUATION
    $h = c - Out.F ;
    Out.F = k * h ;
END
MODEL Mixer
  PARAMETER N AS INTEGER DEFAULT 3
  PORT
    In AS ARRAY(N) OF INLET Liquid
    Out AS OUTLET Liquid
  EQUATION
    Out.F = SIGMA(In.F) ;
END
MODEL Plant
  UNIT
    T AS ARRAY(3) OF Tank
    M AS Mixer
  SET
    T(2).k := 2.0 ;
    T(3).k := 0.5 ;
  TOPOLOGY
    T.Out -> M.In ;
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
fn the_mixer_outflow_is_the_sum_of_its_inlets_and_the_analytic_balance() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("mixer.gpm");
    std::fs::write(&model, PLANT).unwrap();
    let out = dir.path().join("mixer.csv");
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
    let (time, total) = (column("time"), column("F.M.Out.F"));
    let inlets = [
        column("F.M.In(1).F"),
        column("F.M.In(2).F"),
        column("F.M.In(3).F"),
    ];
    let outlets = [
        column("F.T(1).Out.F"),
        column("F.T(2).Out.F"),
        column("F.T(3).Out.F"),
    ];
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert!(rows.len() >= 21, "{} rows", rows.len());
    for row in &rows {
        let sum: f64 = outlets.iter().map(|&c| row[c]).sum();
        assert!(
            (row[total] - sum).abs() <= 1e-12,
            "t = {}: mixer {} vs tanks {sum}",
            row[time],
            row[total]
        );
        for (&i, &o) in inlets.iter().zip(&outlets) {
            assert_eq!(row[i], row[o], "an inlet differs from its tank's outlet");
        }
        let exact: f64 = [1.0_f64, 2.0, 0.5]
            .iter()
            .map(|&k| 1.0 - (-k * row[time]).exp())
            .sum();
        assert!(
            (row[total] - exact).abs() <= 3e-3,
            "t = {}: mixer {} vs analytic {exact}",
            row[time],
            row[total]
        );
    }
    assert!(rows.last().unwrap()[total] > 2.0);
}

#[test]
fn an_open_inlet_of_the_mixer_is_e127_with_a_hint() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("mixer.gpm");
    let text = PLANT
        .replace(
            "T.Out -> M.In ;",
            "FOR i := 1 TO 2 DO T(i).Out -> M.In(i) ; END",
        )
        .replace("ARRAY(3) OF Tank", "ARRAY(2) OF Tank")
        .replace("    T(3).k := 0.5 ;\n", "")
        .replace(" T(3).h = 0 ;", "");
    std::fs::write(&model, text).unwrap();
    let result = gmpc().arg("check").arg(&model).output().unwrap();
    assert_eq!(result.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(stderr.contains("[E127]"), "{stderr}");
    assert!(
        stderr.contains("1 of 3 inlet(s) of `F.M.In` not connected: F.M.In(3)"),
        "{stderr}"
    );
    assert!(stderr.contains("`… .Out -> M.In(3) ;`"), "{stderr}");
}
