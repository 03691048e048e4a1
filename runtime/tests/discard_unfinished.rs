//! [`discard_unfinished_files`], what the command line calls before aborting on a second
//! Ctrl-C: every results file still being written (its hidden temporary file) is deleted, a
//! finished one is left alone. On its own in this binary: the call keeps the list of files
//! locked until the process ends, as an exit right after it needs.

use gmpc_runtime::{CsvStream, Trajectory, discard_unfinished_files};

fn hidden_files(dir: &std::path::Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.') && n.ends_with(".tmp"))
        .collect();
    names.sort();
    names
}

#[test]
fn the_temporary_files_being_written_are_deleted_and_finished_files_kept() {
    let dir = tempfile::tempdir().unwrap();
    let mut done = Trajectory::new(vec!["x".into()]);
    done.push(0.0, &[1.0]);
    done.write_csv(&dir.path().join("done.csv")).unwrap();
    let mut streams = Vec::new();
    for name in ["a.csv", "b.csv"] {
        let mut s = CsvStream::create(&dir.path().join(name), &["x"], vec![0]).unwrap();
        s.push(0.0, &[1.0]);
        streams.push(s);
    }
    let hidden = hidden_files(dir.path());
    assert_eq!(hidden.len(), 2, "{hidden:?}");
    assert!(hidden[0].starts_with(".a.csv.") && hidden[1].starts_with(".b.csv."));
    assert_eq!(discard_unfinished_files(), 2);
    assert!(hidden_files(dir.path()).is_empty());
    assert_eq!(
        std::fs::read_to_string(dir.path().join("done.csv")).unwrap(),
        "time,x\n0,1\n"
    );
    // As before an exit: the streams' own clean-up never runs (it would wait for the list).
    std::mem::forget(streams);
}
