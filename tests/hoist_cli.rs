//! `gmpc simulate` with the parameter-only equations hoisted (the default) and without
//! (`HoistParameterEquations := FALSE`): a short SL-MPC run of the flash flowsheet writes the
//! same CSV to the integrator's tolerance (one ESDIRK step per sample, so both runs take the same
//! steps; the partial re-initialisation after each move leaves the untouched unknowns at the
//! integrator's own consistency), and a
//! parameter combination the hoisted solve cannot meet is reported as an initialisation error
//! naming its block and variable, with the switch in the hint.

use assert_cmd::Command;
use std::path::{Path, PathBuf};

/// `examples/flash.gpm` with the SL-MPC scenario cut to 3 × 0.5 s, hoisting on or off.
fn short_slmpc(dir: &Path, hoist: bool) -> PathBuf {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/flash.gpm");
    let text = std::fs::read_to_string(path).unwrap();
    let start = text.find("PROCESS FlashSLMPC").unwrap();
    let end = start + text[start..].find("\nEND\n").unwrap();
    let mut process = text[start..end].replace("CONTINUE FOR 100", "CONTINUE FOR 0.5");
    if !hoist {
        process = process.replace(
            "SOLUTIONPARAMETERS\n",
            "SOLUTIONPARAMETERS\n    HoistParameterEquations := FALSE ;\n",
        );
    }
    let file = dir.join(if hoist { "on.gpm" } else { "off.gpm" });
    std::fs::write(
        &file,
        format!("{}{process}{}", &text[..start], &text[end..]),
    )
    .unwrap();
    file
}

/// Column names and rows of the CSV `gmpc simulate` writes for `file`.
fn simulate(file: &Path, process: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let out = file.with_extension("csv");
    let result = Command::cargo_bin("gmpc")
        .unwrap()
        .args(["simulate", "--process", process, "--out"])
        .arg(&out)
        .arg(file)
        .output()
        .unwrap();
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    let names = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_owned)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    (names, rows)
}

#[test]
fn a_short_slmpc_run_writes_the_same_results_hoisted_or_not() {
    let dir = tempfile::tempdir().unwrap();
    let (names_on, on) = simulate(&short_slmpc(dir.path(), true), "FlashSLMPC");
    let (names_off, off) = simulate(&short_slmpc(dir.path(), false), "FlashSLMPC");
    assert_eq!(names_on, names_off);
    assert_eq!(on.len(), off.len());
    assert!(on.len() > 10, "{} rows", on.len());
    for (j, name) in names_on.iter().enumerate() {
        if name.ends_with("solve_time") {
            continue; // wall-clock time of the QP
        }
        let scale = off.iter().map(|r| r[j].abs()).fold(0.0, f64::max);
        for (k, (a, b)) in off.iter().zip(&on).enumerate() {
            assert!(
                // Both runs re-initialise after each move only downstream of the moved inputs
                // and leave the other unknowns at the integrator's own consistency (~0.2·RelTol),
                // so the two agree to the integrator's tolerance (RelTol 1e-6), not to rounding.
                (a[j] - b[j]).abs() <= 1e-6 * scale,
                "{name} row {k}: {} (all equations) vs {} (hoisted)",
                a[j],
                b[j]
            );
        }
    }
    // The feed columns are kept (and constant).
    let feed: Vec<usize> = (0..names_on.len())
        .filter(|&j| names_on[j].starts_with("F.Feed."))
        .collect();
    assert!(feed.len() >= 120);
    assert!(feed.iter().all(|&j| on.iter().all(|r| r[j] == on[0][j])));
}

#[test]
fn an_impossible_parameter_is_an_initialisation_error_with_the_switch_in_the_hint() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("bad.gpm");
    std::fs::write(
        &file,
        r#"
TYPE
  Value = 1.0 : -1E6 : 1E6
END
MODEL Bad
  PARAMETER
    a AS REAL DEFAULT 1.0
    b AS REAL DEFAULT 2.0
  VARIABLE
    w, h AS Value
  EQUATION
    w = LOG(a - b) ;
    $h = w - h ;
END
PROCESS P
  UNIT B AS Bad
  INITIAL B.h = 1.0 ;
  SOLUTIONPARAMETERS UnitCheck := "off" ;
END
"#,
    )
    .unwrap();
    let result = Command::cargo_bin("gmpc")
        .unwrap()
        .arg("simulate")
        .arg(&file)
        .arg("--out")
        .arg(dir.path().join("r.csv"))
        .output()
        .unwrap();
    assert_eq!(result.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(stderr.contains("E401"), "{stderr}");
    assert!(stderr.contains("initialisation failed"), "{stderr}");
    assert!(
        stderr.contains("B.w") && stderr.contains("block 1/1"),
        "{stderr}"
    );
    assert!(stderr.contains("HoistParameterEquations"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}
