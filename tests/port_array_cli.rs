//! `gmpc simulate` of three tanks draining into a mixer with an array of inlets
//! (`In AS ARRAY(N) OF INLET Liquid`, `Out.F = SIGMA(In.F)`), connected as whole arrays
//! (`T.Out -> M.In`): the mixer's outflow equals the sum of the tanks' outflow columns in every
//! row (1e-12) and the analytic mass balance `Σ (1 - exp(-k_i t))` (to the integrator's
//! tolerance); with one inlet left open, `gmpc check` reports E127 naming it, with a hint.

use assert_cmd::Command;

mod control_common;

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
    let (ok, stderr, table, _dir) = control_common::run(PLANT, None, &[]);
    assert!(ok, "{stderr}");
    let (time, total) = (table.col("time"), table.col("F.M.Out.F"));
    let inlets = ["F.M.In(1).F", "F.M.In(2).F", "F.M.In(3).F"].map(|n| table.col(n));
    let outlets = ["F.T(1).Out.F", "F.T(2).Out.F", "F.T(3).Out.F"].map(|n| table.col(n));
    assert!(time.len() >= 21, "{} rows", time.len());
    for (r, (&t, &mixer)) in time.iter().zip(&total).enumerate() {
        let sum: f64 = outlets.iter().map(|c| c[r]).sum();
        assert!(
            (mixer - sum).abs() <= 1e-12,
            "t = {t}: mixer {mixer} vs tanks {sum}"
        );
        for (i, o) in inlets.iter().zip(&outlets) {
            assert_eq!(i[r], o[r], "an inlet differs from its tank's outlet");
        }
        let exact: f64 = [1.0_f64, 2.0, 0.5]
            .iter()
            .map(|&k| 1.0 - (-k * t).exp())
            .sum();
        assert!(
            (mixer - exact).abs() <= 3e-3,
            "t = {t}: mixer {mixer} vs analytic {exact}"
        );
    }
    assert!(*total.last().unwrap() > 2.0);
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
        stderr.contains("1 of 3 inlets of `F.M.In` not connected: F.M.In(3)"),
        "{stderr}"
    );
    assert!(stderr.contains("`… .Out -> M.In(3) ;`"), "{stderr}");
}
