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

/// A FIFO at `dir/name`, and a thread reading it to the end.
#[cfg(unix)]
fn fifo_with_reader(
    dir: &std::path::Path,
    name: &str,
) -> (std::path::PathBuf, std::thread::JoinHandle<Vec<u8>>) {
    let path = dir.join(name);
    let made = std::process::Command::new("mkfifo")
        .arg(&path)
        .status()
        .unwrap();
    assert!(made.success(), "mkfifo");
    let reading = path.clone();
    // Opening for reading waits for the writer; the read ends when the writer closes.
    let reader = std::thread::spawn(move || std::fs::read(reading).unwrap());
    (path, reader)
}

#[cfg(unix)]
fn is_fifo(path: &std::path::Path) -> bool {
    use std::os::unix::fs::FileTypeExt;
    std::fs::symlink_metadata(path)
        .unwrap()
        .file_type()
        .is_fifo()
}

/// A target that is not a regular file (a FIFO here; `/dev/null` alike) is written in place:
/// the rename of a temporary file over it would replace the device or FIFO with a regular file.
#[cfg(unix)]
#[test]
fn a_fifo_is_written_in_place_and_stays_a_fifo() {
    let dir = tempfile::tempdir().unwrap();
    let (path, reader) = fifo_with_reader(dir.path(), "results.csv");
    write_atomic(&path, b"time,x\n0,1\n").unwrap();
    // Checked first: a replaced FIFO would leave the reader waiting for a writer.
    assert!(is_fifo(&path), "the FIFO was replaced");
    assert_eq!(reader.join().unwrap(), b"time,x\n0,1\n");
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(names.len(), 1, "no temporary file may be left behind");
}

#[cfg(unix)]
#[test]
fn a_streamed_csv_into_a_fifo_is_written_in_place() {
    let dir = tempfile::tempdir().unwrap();
    let (path, reader) = fifo_with_reader(dir.path(), "stream.csv");
    let mut stream = gmpc_runtime::CsvStream::create(&path, &["x"], vec![0]).unwrap();
    stream.push(0.0, &[1.5]);
    stream.push(0.5, &[-2.0]);
    stream.finish().unwrap();
    assert!(is_fifo(&path), "the FIFO was replaced");
    assert_eq!(reader.join().unwrap(), b"time,x\n0,1.5\n0.5,-2\n");
}

/// A symbolic link is followed: its file gets the new contents and the link stays a link.
#[cfg(unix)]
#[test]
fn a_symbolic_link_is_kept_and_its_file_replaced() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("run1.csv");
    let link = dir.path().join("latest.csv");
    std::fs::write(&file, "old").unwrap();
    std::os::unix::fs::symlink(&file, &link).unwrap();
    write_atomic(&link, b"time,x\n").unwrap();
    assert!(std::fs::symlink_metadata(&link).unwrap().is_symlink());
    assert_eq!(std::fs::read(&file).unwrap(), b"time,x\n");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
}
