//! The results file of a closed-loop run, written while it runs: the controller bank wrapped in
//! a [`SampleHook`] that, at each sample, hands the rows now final to a [`CsvStream`] (a writer
//! thread). Why: formatting and writing the table after the last sample was most of what
//! followed it (0.07 s of a 1.1 s flash SL-MPC run), on the critical path, while the second core
//! idled.
//!
//! A row before the sample time is final: the runner never changes a recorded row and no
//! sample comes before that time any more, so its controller columns (the last record at or
//! before its time) are known ([`ColumnCursor`], the one computation the table at the end uses
//! too). The rows from the last sample on go after the run ([`Streaming::finish`]). The columns
//! are `gmpc simulate`'s ([`super::column_indices`]); when they cannot be chosen (an unknown
//! `--vars` name) or the temporary file cannot be created, nothing is streamed and the file is
//! written at the end as before, with the same error.

use crate::control::bank::ControllerBank;
use crate::control::report::{self, ColumnCursor};
use gmpc_runtime::{CsvFinish, CsvStream, SampleHook, Trajectory};
use std::path::PathBuf;

/// Where and which columns to stream.
pub struct Target {
    pub path: PathBuf,
    /// `--vars`.
    pub vars: Option<Vec<String>>,
}

/// A results file with every row handed over, being finished by its writer thread.
pub struct Streamed {
    pub finish: CsvFinish,
    /// Columns of the file, `time` included.
    pub columns: usize,
}

/// The stream and what building its rows needs.
struct Writer {
    stream: CsvStream,
    cursor: ColumnCursor,
    /// The row being pushed: the trajectory's row, then the controller columns.
    row: Vec<f64>,
    /// Columns of the trajectory's rows.
    width: usize,
}

enum State {
    /// Not started: the names are known at the first sample.
    Waiting(Target),
    Writing(Writer),
    /// Not streaming (no target, or it could not be started).
    Off,
}

/// The bank as the run's hook, streaming the results file when given a target.
pub struct Streaming<'b> {
    bank: &'b mut ControllerBank,
    state: State,
}

impl<'b> Streaming<'b> {
    pub fn new(bank: &'b mut ControllerBank, target: Option<Target>) -> Self {
        Self {
            bank,
            state: target.map_or(State::Off, State::Waiting),
        }
    }

    /// After the run: stream the rows not yet sent and, when the stream holds every row of
    /// `rows`, let its writer finish the file (the caller waits for it, or drops it). A stream
    /// short of rows is discarded (its temporary file deleted).
    pub fn finish(mut self, rows: &Trajectory) -> Option<Streamed> {
        self.send(rows, f64::INFINITY);
        match self.state {
            // Without rows there is no stream (an earlier file is left alone).
            State::Writing(w) if w.stream.rows() == rows.len() => Some(Streamed {
                columns: w.stream.columns() + 1,
                finish: w.stream.finish_in_background(),
            }),
            _ => None,
        }
    }

    /// Push the rows of `rows` before time `before` not yet pushed (starting the stream first).
    fn send(&mut self, rows: &Trajectory, before: f64) {
        if rows.is_empty() {
            return;
        }
        if let State::Waiting(target) = &self.state {
            self.state = match start(target, rows, self.bank) {
                Some(w) => State::Writing(w),
                None => State::Off,
            };
        }
        let State::Writing(w) = &mut self.state else {
            return;
        };
        let controllers = &self.bank.controllers;
        let times = rows.times();
        while w.stream.rows() < rows.len() && times[w.stream.rows()] < before {
            let k = w.stream.rows();
            w.row[..w.width].copy_from_slice(rows.row(k));
            w.cursor.fill(controllers, times[k], &mut w.row[w.width..]);
            w.stream.push(times[k], &w.row);
        }
    }
}

/// The stream of `target` for rows of `rows`' columns and the bank's controller columns;
/// `None` when the columns or the temporary file are refused (the write at the end reports it).
fn start(target: &Target, rows: &Trajectory, bank: &ControllerBank) -> Option<Writer> {
    let mut names = rows.names().to_vec();
    names.extend(report::controller_column_names(&bank.controllers));
    let columns = super::column_indices(&names, target.vars.as_deref())?;
    let header: Vec<&str> = columns.iter().map(|&j| names[j].as_str()).collect();
    let stream = CsvStream::create(&target.path, &header, columns).ok()?;
    Some(Writer {
        stream,
        cursor: ColumnCursor::new(&bank.controllers),
        row: vec![0.0; names.len()],
        width: rows.names().len(),
    })
}

impl SampleHook for Streaming<'_> {
    fn activate(&mut self, index: u32, t: f64) -> Result<(), String> {
        self.bank.activate(index, t)
    }

    fn deactivate(&mut self, index: u32, t: f64) {
        self.bank.deactivate(index, t);
    }

    fn set_target(&mut self, controller: u32, variable: u32, value: f64) -> Result<(), String> {
        self.bank.set_target(controller, variable, value)
    }

    fn next_sample(&self) -> Option<f64> {
        self.bank.next_sample()
    }

    fn linearised(&mut self, task: &str, t: f64, y: &[f64], inputs: &[f64]) -> Result<(), String> {
        self.bank.linearised(task, t, y, inputs)
    }

    fn recorded(&mut self, t: f64, rows: &Trajectory) {
        self.send(rows, t);
        self.bank.recorded(t, rows);
    }

    fn sample(&mut self, t: f64, y: &[f64], inputs: &mut [f64]) -> Result<(), String> {
        self.bank.sample(t, y, inputs)
    }
}

#[cfg(test)]
mod tests {
    use super::super::{ResultFormat, SimulateArgs, execute, select, write_results};
    use std::path::{Path, PathBuf};

    /// The CSTR of `examples/cstr.gpm` under its MPC, reported every 2 ms (3 000 rows: several
    /// batches of the stream between the 0.5 s samples), a set-point step at t = 3, then
    /// `reset` at t = 4.
    fn process(dir: &Path, reset: &str) -> PathBuf {
        process_from(dir, "INITIAL STEADY_STATE", reset)
    }

    /// [`process`] with the initial condition `initial`.
    fn process_from(dir: &Path, initial: &str, reset: &str) -> PathBuf {
        let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/cstr.gpm");
        let file = dir.join("loop.gpm");
        let text = format!(
            "USE \"{}\" ;
PROCESS Loop
  UNIT   R1 AS CSTR
  ASSIGN
    WITHIN R1 DO
      F := 0.1 ;  Caf := 1.0 ;  Tf := 350.0 ;  Tc := 300.0 ;
    END
  PRESET R1.T := 350.0 ;  R1.Ca := 0.5 ;
  {initial}
  SOLUTIONPARAMETERS
    ReportingInterval := 0.002 ;  RelTol := 1E-6 ;  Solver := \"bdf\" ;
  CONTROLLER TempCtl
    SAMPLE 0.5 ;  PREDICTION 20 ;  CONTROL 4 ;
    MANIPULATED  R1.Tc  LOWER 250.0  UPPER 350.0  RATE 5.0  MOVE_WEIGHT 0.1 ;
    CONTROLLED   R1.T   TARGET Tsp := 350.0  WEIGHT 1.0 ;
  END
  SCHEDULE
    SEQUENCE
      ACTIVATE TempCtl
      CONTINUE FOR 3
      RESET TempCtl.Tsp := 352.0 ; END
      CONTINUE FOR 1
      RESET {reset} ; END
      CONTINUE FOR 2
    END
END
",
            example.display()
        );
        std::fs::write(&file, text).unwrap();
        file
    }

    fn args(file: &Path, out: &Path, vars: Option<&str>) -> SimulateArgs {
        SimulateArgs {
            file: file.to_path_buf(),
            process: Some("Loop".into()),
            out: Some(out.to_path_buf()),
            format: ResultFormat::Csv,
            vars: vars.map(|v| v.split(',').map(String::from).collect()),
            metrics: None,
            dump_qp: None,
            verbose: 0,
        }
    }

    /// Run as `gmpc simulate` does; the outcome, whether the file was streamed, and
    /// `write_results`' error flag.
    fn simulate(args: &SimulateArgs) -> (gmpc_runtime::RunOutcome, bool, bool) {
        let (lib, compiled) =
            crate::commands::compile::compile_file(&args.file, args.process.as_deref())
                .unwrap_or_else(|_| panic!("{} does not compile", args.file.display()));
        let settings = gmpc_runtime::RunSettings::from_procedure(&compiled.procedure).unwrap();
        let out = args.out.clone().unwrap();
        let Ok(mut run) = execute(&lib, &compiled, &settings, args, Some(&out), &|| {}) else {
            panic!("the run does not start");
        };
        let streamed = run.results.is_some();
        let failed = write_results(args, &run.outcome, run.results.take(), &out);
        (run.outcome, streamed, failed)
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
    fn the_streamed_file_is_the_csv_of_the_table_in_memory() {
        let dir = tempfile::tempdir().unwrap();
        let file = process(dir.path(), "R1.Tf := 352.0");
        let out = dir.path().join("out.csv");
        for vars in [None, Some("TempCtl.status,R1.T, TempCtl.R1.T.target,R1.T")] {
            let a = args(&file, &out, vars);
            let (outcome, streamed, failed) = simulate(&a);
            assert!(outcome.error.is_none(), "{:?}", outcome.error);
            assert!(streamed && !failed);
            assert!(outcome.trajectory.len() > 3000);
            // The controller columns (also the wall-clock solve times) are those of the run.
            let expected = select(&outcome.trajectory, a.vars.as_deref())
                .unwrap()
                .to_csv();
            assert_eq!(std::fs::read_to_string(&out).unwrap(), expected, "{vars:?}");
        }
        let header = std::fs::read_to_string(&out).unwrap();
        assert!(header.starts_with("time,TempCtl.status,R1.T,TempCtl.R1.T.target,R1.T\n"));
        assert_eq!(files_in(dir.path()), ["loop.gpm", "out.csv"]);
    }

    #[test]
    fn a_failed_run_leaves_its_rows_in_the_file_and_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        // 1000 K is above the Temperature type's upper bound (600 K): the run stops at t = 4.
        let file = process(dir.path(), "R1.Tf := 1000.0");
        let out = dir.path().join("out.csv");
        std::fs::write(&out, "an earlier result").unwrap();
        let a = args(&file, &out, None);
        let (outcome, streamed, failed) = simulate(&a);
        assert!(outcome.error.is_some());
        assert!(streamed && !failed, "the partial rows are written");
        let last = *outcome.trajectory.times().last().unwrap();
        assert!((last - 4.0).abs() < 1e-9, "{last}");
        let expected = select(&outcome.trajectory, None).unwrap().to_csv();
        assert_eq!(std::fs::read_to_string(&out).unwrap(), expected);
        assert!(expected.contains("TempCtl.status"));
        assert_eq!(files_in(dir.path()), ["loop.gpm", "out.csv"]);
    }

    #[test]
    fn a_run_failing_before_its_first_row_leaves_the_earlier_file_alone() {
        let dir = tempfile::tempdir().unwrap();
        // 700 K is above the Temperature type's upper bound: the initialisation fails.
        let file = process_from(
            dir.path(),
            "INITIAL R1.T = 700.0 ; R1.Ca = 0.5 ;",
            "R1.Tf := 352.0",
        );
        let out = dir.path().join("out.csv");
        std::fs::write(&out, "an earlier result").unwrap();
        let (outcome, streamed, failed) = simulate(&args(&file, &out, None));
        assert!(outcome.error.is_some() && outcome.trajectory.is_empty());
        assert!(!streamed && !failed);
        assert_eq!(std::fs::read_to_string(&out).unwrap(), "an earlier result");
        assert_eq!(files_in(dir.path()), ["loop.gpm", "out.csv"]);
    }

    #[test]
    fn an_unknown_column_is_refused_before_the_run_and_nothing_is_written() {
        let dir = tempfile::tempdir().unwrap();
        let file = process(dir.path(), "R1.Tf := 352.0");
        let out = dir.path().join("out.csv");
        let a = args(&file, &out, Some("R1.T,R1.nope"));
        let (lib, compiled) =
            crate::commands::compile::compile_file(&a.file, a.process.as_deref()).unwrap();
        let settings = gmpc_runtime::RunSettings::from_procedure(&compiled.procedure).unwrap();
        let refused = execute(&lib, &compiled, &settings, &a, Some(&out), &|| {});
        assert!(refused.is_err());
        assert_eq!(files_in(dir.path()), ["loop.gpm"]);
    }
}
