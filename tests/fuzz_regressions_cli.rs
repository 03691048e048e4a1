//! Bad input a user gives `gmpc` that crashed, hung or exhausted the machine (brief "bad input
//! never panics"), each kept as the diagnostic it must now give: a run horizon or a reporting
//! interval that plans more rows than a run can hold, an MPC horizon whose condensed matrices
//! do not fit in memory (from a problem file and from a CONTROLLER), and results files for
//! `gmpc plot` with ragged rows or values spanning more than a float axis. All files are
//! written under a temp dir; every command ends in well under a second.

use assert_cmd::Command;
use std::path::{Path, PathBuf};

/// A first-order tank: `A dh/dt = Fin - k h`, with `settings` and `schedule` spliced in.
fn tank(dir: &Path, name: &str, settings: &str, schedule: &str) -> PathBuf {
    let text = format!(
        "TYPE\n  Level = 1.0 : 0.0 : 100.0 UNIT = \"m\"\n  Flow = 1.0 : -100.0 : 100.0 UNIT = \"m3/s\"\nEND\n\
         MODEL Tank\n  PARAMETER\n    A AS REAL DEFAULT 2.0 UNIT = \"m2\"\n    k AS REAL DEFAULT 0.5 UNIT = \"m2/s\"\n\
         \x20 VARIABLE\n    h AS Level\n    Fin, Fout AS Flow\n\
         \x20 EQUATION\n    A * $h = Fin - Fout ;\n    Fout = k * h ;\nEND\n\
         PROCESS TankRun\n  UNIT T AS Tank\n  ASSIGN T.Fin := 1.0 ;\n  INITIAL T.h = 1.0 ;\n\
         \x20 SOLUTIONPARAMETERS\n    {settings}\n  SCHEDULE\n    {schedule}\nEND\n"
    );
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn gmpc(args: &[&str]) -> (Option<i32>, String) {
    let out = Command::cargo_bin("gmpc")
        .unwrap()
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// `gmpc simulate file --out csv`, asserting its exit code; its stderr.
fn simulate(file: &Path, csv: &Path, code: i32) -> String {
    let (status, err) = gmpc(&["simulate", path(file), "--out", path(csv)]);
    assert_eq!(status, Some(code), "{err}");
    err
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn a_continue_for_of_1e300_is_refused_before_it_runs_instead_of_exhausting_memory() {
    // Grew the results by 24 GB in a minute, until the kernel killed it (and others' jobs).
    let dir = tempfile::tempdir().unwrap();
    // Without a ReportingInterval (EndTime / 100 = 1): refused at the task, after the first.
    let file = tank(
        dir.path(),
        "long.gpm",
        "RelTol := 1E-6 ;",
        "SEQUENCE CONTINUE FOR 2 CONTINUE FOR 1E300 END",
    );
    let csv = dir.path().join("out.csv");
    let err = simulate(&file, &csv, 1);
    assert!(
        err.contains(
            "[E401] Error: CONTINUE FOR to t = 1e300 with ReportingInterval = 1 would record \
             1.000e300 rows, more than the 1e8 a run keeps"
        ),
        "{err}"
    );
    assert!(err.contains("long.gpm:23:29"), "{err}");
    assert!(err.contains("raise ReportingInterval"), "{err}");
    // The first CONTINUE FOR ran: its rows (t = 0, 1, 2) are kept.
    let rows = std::fs::read_to_string(&csv).unwrap().lines().count();
    assert_eq!(rows, 1 + 3);
    // With one: refused at the setting, before any work.
    let file = tank(
        dir.path(),
        "long2.gpm",
        "ReportingInterval := 0.5 ;",
        "SEQUENCE CONTINUE FOR 2 CONTINUE FOR 1E300 END",
    );
    let err = simulate(&file, &csv, 1);
    assert!(
        err.contains(
            "[E401] Error: the schedule to t = 1e300 with ReportingInterval = 0.5 would record \
             2.000e300 rows"
        ),
        "{err}"
    );
    assert!(err.contains("long2.gpm:21:5"), "{err}");
}

#[test]
fn a_reporting_interval_of_1e_300_is_refused_at_the_setting_instead_of_hanging() {
    // Looped forever stepping through the grid points near t = 0 (and ignored SIGTERM there).
    let dir = tempfile::tempdir().unwrap();
    let file = tank(
        dir.path(),
        "fine.gpm",
        "ReportingInterval := 1E-300 ;",
        "CONTINUE FOR 5",
    );
    let csv = dir.path().join("out.csv");
    let err = simulate(&file, &csv, 1);
    assert!(
        err.contains(
            "[E401] Error: the schedule to t = 5 with ReportingInterval = 1e-300 would record \
             5.000e300 rows"
        ),
        "{err}"
    );
    assert!(err.contains("fine.gpm:21:5"), "{err}");
}

#[test]
fn a_reporting_interval_within_the_row_limit_still_runs() {
    let dir = tempfile::tempdir().unwrap();
    let file = tank(
        dir.path(),
        "ok.gpm",
        "ReportingInterval := 0.001 ;",
        "CONTINUE FOR 2",
    );
    let csv = dir.path().join("out.csv");
    simulate(&file, &csv, 0);
    assert_eq!(
        std::fs::read_to_string(&csv).unwrap().lines().count(),
        1 + 2001
    );
}

/// A valid one-state problem file with `horizon` replaced.
fn qp_file(dir: &Path, horizon: u64) -> PathBuf {
    let text = format!(
        "{{\"Ad\": [[0.9]], \"Bd\": [[0.1]], \"Cd\": [[1.0]], \"e\": [0.0], \"horizon\": {horizon}, \
         \"Wy\": [[1.0]], \"Wdu\": [[0.1]], \"x0\": [0.0], \"u_prev\": [0.0], \"dr\": [1.0]}}"
    );
    let path = dir.join(format!("h{horizon}.json"));
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn a_qp_file_whose_condensed_matrices_cannot_fit_names_the_horizon_for_every_solver() {
    // horizon 100 000 aborted the active-set solver on an 80 GB allocation; 1e12 every solver.
    let dir = tempfile::tempdir().unwrap();
    for (horizon, entries) in [(100_000, "2.000e10"), (1_000_000_000_000, "2.000e24")] {
        let file = qp_file(dir.path(), horizon);
        for solver in ["cdal", "active-set", "clarabel"] {
            let (code, err) = gmpc(&["qp", path(&file), "--solver", solver]);
            assert_eq!(code, Some(1), "{solver}: {err}");
            assert!(
                err.contains(&format!(
                    "`horizon` = {horizon} with 1 inputs and 1 outputs makes a condensed matrix \
                     of {entries} entries, more than 5e7: shorten the horizon"
                )),
                "{solver}: {err}"
            );
        }
    }
    let (code, err) = gmpc(&["qp", path(&qp_file(dir.path(), 20))]);
    assert_eq!(code, Some(0), "{err}");
}

#[test]
fn a_controller_prediction_of_100000_is_an_error_not_an_allocation_abort() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/user_models/mpc_tank.gpm"),
    )
    .unwrap();
    let text = text.replace("PREDICTION 20", "PREDICTION 100000");
    assert!(text.contains("PREDICTION 100000"));
    let file = dir.path().join("mpc.gpm");
    std::fs::write(&file, text).unwrap();
    let csv = dir.path().join("out.csv");
    let err = simulate(&file, &csv, 1);
    assert!(
        err.contains("[E401] Error: CONTROLLER LC at t = 0: `horizon` = 100000"),
        "{err}"
    );
    assert!(!err.contains("memory allocation"), "{err}");
}

fn plot(dir: &Path, csv: &str) -> (Option<i32>, String) {
    let file = dir.join("in.csv");
    std::fs::write(&file, csv).unwrap();
    let out = dir.join("out.svg");
    gmpc(&["plot", path(&file), "--vars", "a", "--out", path(&out)])
}

#[test]
fn plot_refuses_a_ragged_row_naming_it() {
    // Was drawn without a word, the short row's values taken from the wrong columns.
    let dir = tempfile::tempdir().unwrap();
    let (code, err) = plot(dir.path(), "time,a,b\n0,1,2\n1,2\n2,3,4\n");
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("in.csv: row 3: 2 fields, but the header has 3"),
        "{err}"
    );
    let (code, err) = plot(dir.path(), "time,a,b\n0,1,2\n1,2,3,4\n");
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("in.csv: row 3: 4 fields, but the header has 3"),
        "{err}"
    );
}

#[test]
fn plot_of_values_spanning_beyond_a_float_axis_is_an_error_not_a_hang() {
    // The axis from -inf to inf never finished laying out its ticks.
    let dir = tempfile::tempdir().unwrap();
    let (code, err) = plot(dir.path(), "time,a\n0,1e308\n1,-1e308\n");
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("a: the values from -1e308 to 1e308 span more than a float axis can"),
        "{err}"
    );
    let (code, err) = plot(dir.path(), "time,a\n0,1e300\n1,-1e300\n");
    assert_eq!(code, Some(0), "{err}");
}

#[test]
fn a_controller_sample_of_1e_300_is_refused_instead_of_running_for_ever() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/user_models/mpc_tank.gpm"),
    )
    .unwrap();
    let text = text.replace("SAMPLE 0.5 ;", "SAMPLE 1E-300 ;");
    assert!(text.contains("SAMPLE 1E-300"));
    let file = dir.path().join("mpc.gpm");
    std::fs::write(&file, text).unwrap();
    let csv = dir.path().join("out.csv");
    let err = simulate(&file, &csv, 1);
    assert!(
        err.contains("[E410] Error: CONTROLLER LC: SAMPLE 1e-300 makes"),
        "{err}"
    );
    assert!(err.contains("more than the 1e8 a run takes"), "{err}");
    assert!(err.contains("raise SAMPLE"), "{err}");
}
