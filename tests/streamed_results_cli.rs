//! `gmpc simulate` of a closed loop writes its CSV while it runs (a writer thread streaming into
//! a temporary file renamed at the end): a run that fails part-way still leaves the rows up to
//! the failure, with the controller columns, in the file it names, and no temporary file.

use assert_cmd::Command;
use std::path::Path;

mod control_common;

/// The CSTR loop of `control_common::cstr_loop`; a RESET of the feed temperature to 1000 K
/// (above its type's 600 K) at t = 4 ends the run.
fn failing_loop(dir: &Path) -> std::path::PathBuf {
    control_common::cstr_loop(
        dir,
        "ReportingInterval := 0.002 ;  Solver := \"bdf\" ;",
        "CONTINUE FOR 4
      RESET R1.Tf := 1000.0 ; END
      CONTINUE FOR 2",
    )
}

#[test]
fn a_failed_closed_loop_leaves_its_rows_and_no_temporary_file() {
    let dir = tempfile::tempdir().unwrap();
    let file = failing_loop(dir.path());
    let out = dir.path().join("out.csv");
    std::fs::write(&out, "an earlier result").unwrap();
    let o = Command::cargo_bin("gmpc")
        .unwrap()
        .args(["simulate", "--process", "Loop", "--out"])
        .arg(&out)
        .arg(&file)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("outside its bounds"), "{stderr}");
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header[0], "time");
    assert!(header.contains(&"TempCtl.status") && header.contains(&"R1.T"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert!(
        stderr.contains(&format!("note: the {} rows up to t = 4 are in", rows.len())),
        "{stderr}"
    );
    // Every 2 ms to t = 4 (and the samples' rows twice), ending at the failed RESET.
    assert!(rows.len() > 2000, "{} rows", rows.len());
    assert!(rows.iter().all(|r| r.len() == header.len()));
    assert_eq!(rows.last().unwrap()[0], 4.0);
    assert!(
        rows.windows(2).all(|w| w[0][0] <= w[1][0]),
        "times in order"
    );
    // The controller columns are filled: the first sample is at t = 0, so every row has a
    // status code (not the -1 before a first sample).
    let status = header.iter().position(|&n| n == "TempCtl.status").unwrap();
    assert!(rows.iter().all(|r| (0.0..=4.0).contains(&r[status])));
    let mut names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["loop.gpm", "out.csv"], "no temporary file is left");
}
