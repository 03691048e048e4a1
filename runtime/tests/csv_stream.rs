//! The CSV file written while a run goes on ([`CsvStream`]) is byte for byte the file the
//! whole-table writer makes of the same rows; it appears only when finished (replacing the old
//! file, no temporary left behind), and the rows the runner shows a hook before a sample
//! ([`SampleHook::recorded`]) are final: streamed as they come, they make the run's file, also
//! when the run fails.

use gmpc_compiler::{Library, compile};
use gmpc_runtime::{
    CompiledDae, CsvStream, RunSettings, SampleHook, SimError, Trajectory, run_with_hook,
};
use std::path::Path;

/// A table with awkward names (a separator, a quote) and values (non-finite, signed zero,
/// whole numbers, extremes), long enough for several batches of the stream.
fn awkward_table(rows: usize) -> Trajectory {
    let names: Vec<String> = ["x", "a,b", "say \"hi\"", "$x", "big", "tiny"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let mut tr = Trajectory::new(names);
    let special = [
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        -0.0,
        0.0,
        43210.0,
    ];
    for k in 0..rows {
        let t = k as f64 * 0.1;
        let x = (k as f64 * 0.37).sin() * 1e3;
        let row = [
            x,
            special[k % special.len()],
            -(k as f64),
            1.0 / (k as f64 + 3.0),
            f64::MAX / (k as f64 + 1.0),
            f64::MIN_POSITIVE * k as f64,
        ];
        tr.push(t, &row);
    }
    tr
}

/// Stream `tr`'s columns `names` row by row and finish the file.
fn stream(tr: &Trajectory, names: &[&str], path: &Path) -> Result<(), SimError> {
    let columns = names.iter().map(|n| tr.column_index(n).unwrap()).collect();
    let mut s = CsvStream::create(path, names, columns)?;
    for k in 0..tr.len() {
        s.push(tr.times()[k], tr.row(k));
    }
    assert_eq!((s.rows(), s.columns()), (tr.len(), names.len()));
    s.finish()
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn the_stream_writes_the_bytes_of_the_whole_table_writer() {
    let dir = tempfile::tempdir().unwrap();
    let tr = awkward_table(7000);
    let path = dir.path().join("out.csv");
    for names in [
        vec!["x", "a,b", "say \"hi\"", "$x", "big", "tiny"],
        vec!["tiny", "x", "x"],
        vec![],
    ] {
        stream(&tr, &names, &path).unwrap();
        let expected = tr.view(&names).unwrap().to_csv();
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            expected,
            "{names:?}"
        );
    }
    // One row, and a table without rows (the header only).
    let one = {
        let mut t = Trajectory::new(vec!["y".into()]);
        t.push(0.5, &[f64::NAN]);
        t
    };
    stream(&one, &["y"], &path).unwrap();
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "time,y\n0.5,NaN\n");
    stream(&Trajectory::new(vec!["y".into()]), &["y"], &path).unwrap();
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "time,y\n");
    assert_eq!(files_in(dir.path()), ["out.csv"]);
}

#[test]
fn the_file_appears_only_when_finished_and_replaces_the_old_one() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("out.csv");
    std::fs::write(&path, "old").unwrap();
    let tr = awkward_table(3000);
    let columns = vec![0, 1];
    let mut s = CsvStream::create(&path, &["x", "a,b"], columns.clone()).unwrap();
    for k in 0..tr.len() {
        s.push(tr.times()[k], tr.row(k));
    }
    // While the stream is open the old file is untouched; a hidden temporary sits beside it.
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "old");
    let during = files_in(dir.path());
    assert_eq!(during.len(), 2, "{during:?}");
    assert!(
        during[0].starts_with(".out.csv.") && during[0].ends_with(".tmp"),
        "{during:?}"
    );
    drop(s);
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "old");
    assert_eq!(
        files_in(dir.path()),
        ["out.csv"],
        "dropped: no temporary left"
    );

    let s = CsvStream::create(&path, &["x", "a,b"], columns).unwrap();
    s.finish_in_background().wait().unwrap();
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "time,x,\"a,b\"\n");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o644);
    }
    assert_eq!(files_in(dir.path()), ["out.csv"]);
}

#[test]
fn a_missing_directory_or_a_bad_column_list_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("no/such/dir/out.csv");
    match CsvStream::create(&missing, &["x"], vec![0]) {
        Err(SimError::Io { path, .. }) => assert!(path.contains("no/such/dir"), "{path}"),
        Err(e) => panic!("expected an IO error, got {e}"),
        Ok(_) => panic!("expected an IO error"),
    }
    let path = dir.path().join("out.csv");
    assert!(matches!(
        CsvStream::create(&path, &["x", "y"], vec![0]),
        Err(SimError::InvalidArgument { .. })
    ));
    assert!(files_in(dir.path()).is_empty());
}

/// A tank whose inflow a proportional controller sets every 0.02 s, reported every 0.05 s,
/// with a disturbance RESET between samples; `RESET T.Fd := 500` (out of bounds) ends the
/// run early when `failing`.
fn tank(failing: bool) -> gmpc_compiler::CompiledProcess {
    let reset = if failing { "500.0" } else { "0.2" };
    let text = format!(
        "
TYPE
  Level = 1.0 : 0.0 : 100.0 UNIT = \"m\"
  VolFlow = 1.0 : -100.0 : 100.0 UNIT = \"m3/s\"
END
MODEL Tank
  PARAMETER
    A AS REAL DEFAULT 2.0 UNIT = \"m2\"
    k AS REAL DEFAULT 0.5 UNIT = \"m2/s\"
  VARIABLE
    h AS Level
    Fin, Fd, Fout AS VolFlow
  EQUATION
    A * $h = Fin + Fd - Fout ;
    Fout = k * h ;
END
PROCESS LevelLoop
  UNIT T AS Tank
  ASSIGN T.Fin := 1.0 ; T.Fd := 0.0 ;
  INITIAL T.h = 1.0 ;
  SOLUTIONPARAMETERS
    ReportingInterval := 0.05 ;  Solver := \"bdf\" ;
  SCHEDULE
    SEQUENCE
      CONTINUE FOR 41.03
      RESET T.Fd := {reset} ; END
      CONTINUE FOR 20
    END
END
"
    );
    let mut lib = Library::new();
    lib.add("tank.gpm".to_string(), text);
    compile(&lib, None).unwrap_or_else(|d| panic!("does not compile: {d:?}"))
}

/// The controller; before each sample it streams the rows before the sample time and checks
/// that the rows it saw earlier are unchanged.
struct Streaming {
    samples: usize,
    stream: CsvStream,
    /// A copy of the rows shown so far.
    seen: Option<Trajectory>,
}

impl SampleHook for Streaming {
    fn activate(&mut self, _: u32, _: f64) -> Result<(), String> {
        Ok(())
    }
    fn deactivate(&mut self, _: u32, _: f64) {}
    fn set_target(&mut self, _: u32, _: u32, _: f64) -> Result<(), String> {
        Ok(())
    }
    fn next_sample(&self) -> Option<f64> {
        Some(0.02 * self.samples as f64)
    }
    fn recorded(&mut self, t: f64, rows: &Trajectory) {
        let seen = self
            .seen
            .get_or_insert_with(|| Trajectory::new(rows.names().to_vec()));
        assert!(rows.len() >= seen.len());
        for k in 0..seen.len() {
            assert_eq!(rows.times()[k], seen.times()[k], "row {k} changed");
            assert_eq!(rows.row(k), seen.row(k), "row {k} changed");
        }
        for k in seen.len()..rows.len() {
            seen.push(rows.times()[k], rows.row(k));
        }
        while self.stream.rows() < rows.len() && rows.times()[self.stream.rows()] < t {
            let k = self.stream.rows();
            self.stream.push(rows.times()[k], rows.row(k));
        }
    }
    fn sample(&mut self, _: f64, y: &[f64], inputs: &mut [f64]) -> Result<(), String> {
        self.samples += 1;
        inputs[0] = 1.0 + 1.5 * (2.0 - y[0]);
        Ok(())
    }
}

#[test]
fn rows_streamed_before_each_sample_make_the_file_of_the_run() {
    let dir = tempfile::tempdir().unwrap();
    for failing in [false, true] {
        let p = tank(failing);
        let model = CompiledDae::new(&p.dae).unwrap();
        let settings = RunSettings::from_procedure(&p.procedure).unwrap();
        let path = dir.path().join(format!("failing_{failing}.csv"));
        let names: Vec<String> = ["T.h", "T.Fout", "T.Fin", "T.Fd"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        // The columns are only known once the runner names them: a first run for the names.
        let columns = {
            let o = run_with_hook(&model, &p.procedure, &settings, &mut |_| {}, None);
            let tr = &o.trajectory;
            names.iter().map(|n| tr.column_index(n).unwrap()).collect()
        };
        let refs: Vec<&str> = names.iter().map(String::as_str).collect();
        let mut hook = Streaming {
            samples: 0,
            stream: CsvStream::create(&path, &refs, columns).unwrap(),
            seen: None,
        };
        let o = run_with_hook(
            &model,
            &p.procedure,
            &settings,
            &mut |_| {},
            Some(&mut hook),
        );
        assert_eq!(o.error.is_some(), failing, "{:?}", o.error);
        let tr = &o.trajectory;
        // Most rows went out during the run: those from the last sample on are left.
        let streamed = hook.stream.rows();
        assert!(
            tr.len() > 1000 && tr.len() - streamed <= 3,
            "{streamed} of {}",
            tr.len()
        );
        for k in streamed..tr.len() {
            hook.stream.push(tr.times()[k], tr.row(k));
        }
        hook.stream.finish().unwrap();
        let expected = tr.view(&refs).unwrap().to_csv();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), expected);
        let last = *tr.times().last().unwrap();
        if failing {
            assert!(
                (last - 41.03).abs() < 1e-9,
                "the rows end at the RESET: {last}"
            );
        } else {
            assert!((last - 61.03).abs() < 1e-9, "{last}");
        }
    }
    assert_eq!(
        files_in(dir.path()),
        ["failing_false.csv", "failing_true.csv"]
    );
}
