//! The atomic writer: the file appears whole, readable like any document, and a bad path is an
//! error naming it.

use gmpc_runtime::{SimError, write_atomic};

#[test]
fn writes_the_whole_file_with_ordinary_permissions() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("results.csv");
    write_atomic(&path, b"time,x\n0,1\n").unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), b"time,x\n0,1\n");
    write_atomic(&path, b"time,x\n").unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), b"time,x\n");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o644);
    }
    let leftovers = std::fs::read_dir(dir.path()).unwrap().count();
    assert_eq!(leftovers, 1, "no temporary file may be left behind");
}

#[test]
fn a_missing_directory_is_an_error_naming_the_path() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("no/such/dir/results.csv");
    match write_atomic(&path, b"x") {
        Err(SimError::Io { path: p, .. }) => assert!(p.ends_with("results.csv")),
        other => panic!("expected an IO error, got {other:?}"),
    }
}
