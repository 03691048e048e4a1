//! `gmpc simulate` stopped by SIGINT or SIGTERM: exit code 128 + the signal, a line saying where
//! the run stopped and where its rows are, the rows up to that time in the results file (CSV
//! or JSON, an earlier file replaced), the report of a closed loop, and no temporary file left.
//!
//! Deterministic on a loaded machine: each run would go on for far longer than any test
//! (1e7 reporting rows, a tenth of the runtime's `MAX_RUN_ROWS`); the signal is sent once the run is known to be integrating (its
//! MESSAGE printed, or its streamed file has rows), and every wait polls with a generous
//! timeout instead of assuming a speed.
#![cfg(unix)]

mod control_common;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Longest wait for the run to get going, or to end after the signal.
const TIMEOUT: Duration = Duration::from_secs(120);
const POLL: Duration = Duration::from_millis(20);

/// x' = w v, v' = -w x from (1, 0): x² + v² = 1 for ever. The IF (never true) makes the
/// runner integrate one reporting interval per advance, so the run has no step budget to hit.
const OSCILLATOR: &str = r#"
TYPE
  Value = 0.0 : -1E6 : 1E6 UNIT = "1"
END
MODEL Oscillator
  PARAMETER
    w AS REAL DEFAULT 10.0 UNIT = "1/s"
  VARIABLE
    x, v, y AS Value
  EQUATION
    $x = w * v ;
    $v = -w * x ;
    IF x > 2 THEN
      y = 1 ;
    ELSE
      y = 0 ;
    END
END
PROCESS Forever
  UNIT O AS Oscillator
  INITIAL O.x = 1.0 ; O.v = 0.0 ;
  SOLUTIONPARAMETERS
    RelTol := 1E-10 ;  AbsTol := 1E-12 ;  ReportingInterval := 0.1 ;  EndTime := 1E6 ;
  SCHEDULE
    SEQUENCE
      MESSAGE "running"
      CONTINUE FOR 1E6
    END
END
"#;

/// The CSTR loop of `control_common::cstr_loop` for 1e5 min (its CSV is streamed at the samples).
fn closed_loop(dir: &Path) -> PathBuf {
    control_common::cstr_loop(
        dir,
        "ReportingInterval := 0.01 ;  Solver := \"bdf\" ;  EndTime := 1E5 ;",
        "MESSAGE \"running\"
      CONTINUE FOR 1E5",
    )
}

/// A running `gmpc simulate` whose stderr is collected by a thread.
struct Running {
    child: Child,
    stderr: Arc<Mutex<String>>,
}

impl Running {
    /// `gmpc simulate ARGS --out OUT FILE`.
    fn start(args: &[&str], file: &Path, out: &Path) -> Self {
        let mut all: Vec<&std::ffi::OsStr> = vec!["simulate".as_ref()];
        all.extend(args.iter().map(std::ffi::OsStr::new));
        all.extend([
            std::ffi::OsStr::new("--out"),
            out.as_os_str(),
            file.as_os_str(),
        ]);
        Self::spawn(&all)
    }

    /// `gmpc ARGS`.
    fn spawn(args: &[&std::ffi::OsStr]) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_gmpc"))
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let stderr = Arc::new(Mutex::new(String::new()));
        let pipe = child.stderr.take().unwrap();
        let sink = Arc::clone(&stderr);
        std::thread::spawn(move || {
            for line in BufReader::new(pipe).lines() {
                let Ok(line) = line else { break };
                let mut s = sink.lock().unwrap();
                s.push_str(&line);
                s.push('\n');
            }
        });
        Running { child, stderr }
    }

    fn stderr(&self) -> String {
        self.stderr.lock().unwrap().clone()
    }

    /// Poll `ready` until it holds; the run must not end first.
    fn wait_until(&mut self, what: &str, ready: impl Fn(&Self) -> bool) {
        let started = Instant::now();
        while !ready(self) {
            if let Some(status) = self.child.try_wait().unwrap() {
                panic!("the run ended ({status}) before {what}: {}", self.stderr());
            }
            if started.elapsed() > TIMEOUT {
                self.child.kill().ok();
                panic!("no {what} after {TIMEOUT:?}: {}", self.stderr());
            }
            std::thread::sleep(POLL);
        }
    }

    fn signal(&self, name: &str) {
        let status = Command::new("kill")
            .arg(format!("-{name}"))
            .arg(self.child.id().to_string())
            .status()
            .unwrap();
        assert!(status.success(), "kill -{name} failed");
    }

    /// The exit status and the whole stderr (up to a line containing `ended`), once the
    /// process has ended.
    fn finish(mut self, ended: &str) -> (ExitStatus, String) {
        let started = Instant::now();
        let status = loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                break s;
            }
            if started.elapsed() > TIMEOUT {
                self.child.kill().ok();
                panic!("the run did not stop after the signal: {}", self.stderr());
            }
            std::thread::sleep(POLL);
        };
        // The summary (or a study's scheme errors) comes last: wait for the reader to have it.
        let started = Instant::now();
        while !self.stderr().contains(ended) && started.elapsed() < TIMEOUT {
            std::thread::sleep(POLL);
        }
        (status, self.stderr())
    }
}

/// Opens the FIFO `path` for writing once a reader has it open (non-blocking: polled, so that
/// a reader that never comes fails the test instead of hanging it).
#[cfg(target_os = "linux")]
fn open_fifo_when_read(path: &Path, run: &mut Running) -> std::fs::File {
    use std::os::unix::fs::OpenOptionsExt;
    const O_NONBLOCK: i32 = 0o4000;
    let file = std::cell::RefCell::new(None);
    run.wait_until("the model file opened", |_| {
        let opened = std::fs::OpenOptions::new()
            .write(true)
            .custom_flags(O_NONBLOCK)
            .open(path);
        *file.borrow_mut() = opened.ok();
        file.borrow().is_some()
    });
    file.into_inner().unwrap()
}

/// A signal while the command reads its model (the model file is a FIFO that never delivers:
/// the command is known to be past its start and inside `load`, deterministically) ends it at
/// once: the exit code, one line naming the signal, no results or temporary file.
#[cfg(target_os = "linux")]
#[test]
fn a_signal_before_the_run_ends_the_command_at_once_without_files() {
    for (command, signal, code) in [("simulate", "INT", 130), ("check", "TERM", 143)] {
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("model.gpm");
        let made = Command::new("mkfifo").arg(&fifo).status().unwrap();
        assert!(made.success(), "mkfifo");
        let out = dir.path().join("out.csv");
        let mut run = Running::spawn(&[
            command.as_ref(),
            fifo.as_os_str(),
            if command == "simulate" {
                "--out"
            } else {
                "--format"
            }
            .as_ref(),
            if command == "simulate" {
                out.as_os_str()
            } else {
                "human".as_ref()
            },
        ]);
        let writer = open_fifo_when_read(&fifo, &mut run);
        run.signal(signal);
        let (status, stderr) = run.finish("interrupted");
        drop(writer);
        assert_eq!(status.code(), Some(code), "{command}: {stderr}");
        assert_eq!(
            stderr.trim(),
            format!("SIG{signal}: interrupted"),
            "{command}"
        );
        assert_eq!(files_in(dir.path()), ["model.gpm"], "{command}");
    }
}

/// `(t stopped, rows, last row time)` from "interrupted by SIG at t = T: the N rows up to
/// t = L are in …".
fn interrupted_line(stderr: &str, signal: &str, out: &Path) -> (f64, usize, f64) {
    let prefix = format!("interrupted by {signal} at t = ");
    let line = stderr
        .lines()
        .find(|l| l.starts_with(&prefix))
        .unwrap_or_else(|| panic!("no '{prefix}' line: {stderr}"));
    let suffix = format!(" are in {}", out.display());
    assert!(line.ends_with(&suffix), "{line}");
    let rest = &line[prefix.len()..line.len() - suffix.len()];
    let (t, rest) = rest.split_once(": the ").unwrap();
    let (n, last) = rest.split_once(" rows up to t = ").unwrap();
    (
        t.parse().unwrap(),
        n.parse().unwrap(),
        last.parse().unwrap(),
    )
}

/// The rows of a CSV file (header checked against `header`; every row as long as the header,
/// `control_common::Table::parse`).
fn csv_rows(out: &Path, header: &[&str]) -> Vec<Vec<f64>> {
    let table = control_common::Table::parse(&std::fs::read_to_string(out).unwrap());
    for h in header {
        assert!(
            table.names.iter().any(|n| n == h),
            "{h} not in {:?}",
            table.names
        );
    }
    assert_eq!(table.names[0], "time");
    table.rows
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// The hidden temporary file of `out` has at least one byte.
fn temporary_has_rows(dir: &Path) -> bool {
    std::fs::read_dir(dir).unwrap().any(|e| {
        let e = e.unwrap();
        let name = e.file_name().to_string_lossy().into_owned();
        name.starts_with(".out.csv.")
            && name.ends_with(".tmp")
            && e.metadata().is_ok_and(|m| m.len() > 0)
    })
}

/// Times strictly increasing, ending at `last`; x² + v² = 1 within the integration error.
fn check_oscillator(times: &[f64], x: &[f64], v: &[f64], last: f64) {
    assert!(times.len() > 1);
    assert!(times.windows(2).all(|w| w[0] < w[1]), "times in order");
    assert_eq!(*times.last().unwrap(), last);
    for ((t, x), v) in times.iter().zip(x).zip(v) {
        let r = x * x + v * v;
        assert!((r - 1.0).abs() < 1e-4, "x² + v² = {r} at t = {t}");
    }
}

#[test]
fn sigint_stops_an_open_loop_run_and_keeps_its_rows_in_the_csv() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("osc.gpm");
    std::fs::write(&file, OSCILLATOR).unwrap();
    let out = dir.path().join("out.csv");
    std::fs::write(&out, "an earlier result").unwrap();
    let mut run = Running::start(&[], &file, &out);
    run.wait_until("'running'", |r| r.stderr().contains("t = 0: running"));
    run.signal("INT");
    let (status, stderr) = run.finish(" reached");
    assert_eq!(status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("SIGINT: stopping the run"), "{stderr}");
    assert!(
        !stderr.contains("error["),
        "an interrupt is no diagnostic: {stderr}"
    );
    let (t, n, last) = interrupted_line(&stderr, "SIGINT", &out);
    // The run stops at the end of an accepted step, whose row is the last one.
    assert_eq!(t, last);
    assert!(
        stderr.contains(&format!("Forever: t = {t} reached")),
        "{stderr}"
    );
    let rows = csv_rows(&out, &["O.x", "O.v", "O.y"]);
    assert_eq!(rows.len(), n);
    let column = |j: usize| rows.iter().map(|r| r[j]).collect::<Vec<f64>>();
    check_oscillator(&column(0), &column(1), &column(2), last);
    // Every row but the last is on the reporting grid (0.1), in order from the start.
    for (k, r) in rows[..n - 1].iter().enumerate() {
        assert!(
            (r[0] - 0.1 * k as f64).abs() < 1e-9 * (1.0 + r[0]),
            "row {k}: {}",
            r[0]
        );
    }
    assert_eq!(files_in(dir.path()), ["osc.gpm", "out.csv"]);
}

#[test]
fn sigterm_stops_a_json_run_and_keeps_its_rows() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("osc.gpm");
    std::fs::write(&file, OSCILLATOR).unwrap();
    let out = dir.path().join("out.json");
    let mut run = Running::start(&["--format", "json"], &file, &out);
    run.wait_until("'running'", |r| r.stderr().contains("t = 0: running"));
    run.signal("TERM");
    let (status, stderr) = run.finish(" reached");
    assert_eq!(status.code(), Some(143), "{stderr}");
    let (t, n, last) = interrupted_line(&stderr, "SIGTERM", &out);
    assert_eq!(t, last);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let numbers = |v: &serde_json::Value| -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let times = numbers(&json["time"]);
    assert_eq!(times.len(), n);
    let (x, v) = (
        numbers(&json["values"]["O.x"]),
        numbers(&json["values"]["O.v"]),
    );
    assert_eq!((x.len(), v.len()), (n, n));
    check_oscillator(&times, &x, &v, last);
    assert_eq!(files_in(dir.path()), ["osc.gpm", "out.json"]);
}

#[test]
fn sigint_stops_a_streamed_closed_loop_with_its_report_and_rows() {
    let dir = tempfile::tempdir().unwrap();
    let file = closed_loop(dir.path());
    let out = dir.path().join("out.csv");
    std::fs::write(&out, "an earlier result").unwrap();
    let mut run = Running::start(&["--process", "Loop"], &file, &out);
    run.wait_until("rows in the temporary file", |_| {
        temporary_has_rows(dir.path())
    });
    run.signal("INT");
    let (status, stderr) = run.finish(" reached");
    assert_eq!(status.code(), Some(130), "{stderr}");
    // The metrics so far.
    assert!(stderr.contains("controller TempCtl ("), "{stderr}");
    assert!(stderr.contains("IAE"), "{stderr}");
    let (t, n, last) = interrupted_line(&stderr, "SIGINT", &out);
    assert_eq!(t, last);
    let rows = csv_rows(&out, &["R1.T", "R1.Tc", "TempCtl.status"]);
    assert_eq!(rows.len(), n);
    assert_eq!(rows.last().unwrap()[0], last);
    assert!(
        rows.windows(2).all(|w| w[0][0] <= w[1][0]),
        "times in order"
    );
    // At least one sample's rows were streamed before the signal (the file had bytes).
    assert!(last > 0.5, "stopped at t = {last}");
    assert_eq!(files_in(dir.path()), ["loop.gpm", "out.csv"]);
}

#[test]
fn sigint_stops_a_study_which_keeps_the_partial_runs() {
    let dir = tempfile::tempdir().unwrap();
    let file = closed_loop(dir.path());
    let out = dir.path().join("study");
    let mut run = Running::spawn(&[
        "study".as_ref(),
        file.as_os_str(),
        "--processes".as_ref(),
        "Loop".as_ref(),
        "--figure".as_ref(),
        "temperature=R1.T".as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    run.wait_until("'running'", |r| r.stderr().contains("t = 0: running"));
    run.signal("INT");
    let (status, stderr) = run.finish("failed: interrupted");
    assert_eq!(status.code(), Some(130), "{stderr}");
    let prefix = "error: scheme Loop (PROCESS Loop) failed: interrupted by SIGINT at t = ";
    let line = stderr
        .lines()
        .find(|l| l.starts_with(prefix))
        .unwrap_or_else(|| panic!("{stderr}"));
    let t: f64 = line[prefix.len()..].parse().unwrap();
    // The scheme's rows up to the interrupt and the table naming it (a failed scheme has no
    // figure line).
    let rows = csv_rows(&out.join("Loop.csv"), &["R1.T"]);
    assert_eq!(rows.last().unwrap()[0], t);
    let table = std::fs::read_to_string(out.join("study.md")).unwrap();
    assert!(
        table.contains(&format!("FAILED: interrupted by SIGINT at t = {t}")),
        "{table}"
    );
    assert!(
        !std::fs::read_dir(&out)
            .unwrap()
            .any(|e| { e.unwrap().file_name().to_string_lossy().ends_with(".tmp") })
    );
}
