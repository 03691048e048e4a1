//! Trajectory writers: CSV/JSON layout and atomic replacement.
use gmpc_runtime::{SimError, Trajectory};

fn sample() -> Trajectory {
    let mut t = Trajectory::new(vec!["tank.h".into(), "odd,name".into()]);
    t.push(0.0, &[1.0, 2.5]);
    t.push(0.5, &[1.25, f64::NAN]);
    t
}

#[test]
fn csv_has_time_first_and_quotes_when_needed() {
    let csv = sample().to_csv();
    assert_eq!(csv, "time,tank.h,\"odd,name\"\n0,1,2.5\n0.5,1.25,NaN\n");
}

#[test]
fn json_is_columnar_and_non_finite_is_null() {
    let v: serde_json::Value = serde_json::from_str(&sample().to_json()).unwrap();
    assert_eq!(v["names"][0], "tank.h");
    assert_eq!(v["time"][1], 0.5);
    assert_eq!(v["values"]["tank.h"][1], 1.25);
    assert!(v["values"]["odd,name"][1].is_null());
}

#[test]
fn files_are_replaced_atomically_and_errors_name_the_path() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("out.csv");
    std::fs::write(&path, "old").unwrap();
    sample().write_csv(&path).unwrap();
    assert!(std::fs::read_to_string(&path).unwrap().starts_with("time,"));
    let json = dir.path().join("out.json");
    sample().write_json(&json).unwrap();
    assert!(
        std::fs::read_to_string(&json)
            .unwrap()
            .contains("\"names\"")
    );
    // Only the two result files: no temporary left behind.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
    let missing = dir.path().join("no/such/dir/out.csv");
    match sample().write_csv(&missing) {
        Err(SimError::Io { path, .. }) => assert!(path.contains("no/such/dir")),
        other => panic!("{other:?}"),
    }
}

#[test]
fn select_keeps_the_requested_columns() {
    let s = sample().select(&["odd,name"]).unwrap();
    assert_eq!(s.names(), ["odd,name"]);
    assert_eq!(s.row(0), [2.5]);
    assert!(sample().select(&["nope"]).is_err());
}
