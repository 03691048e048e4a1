//! Which instants a closed-loop run records: the reporting grid and the schedule events, not
//! every controller sample (schedule module docs, "SOLUTIONPARAMETERS and their defaults").
//! A proportional level controller on a tank, sampled every 0.02 s, reported every 0.1 s and
//! every 0.02 s; and the results written and read back bit-identical.

use gmpc_compiler::{CompiledProcess, Library, compile};
use gmpc_runtime::{CompiledDae, RunOutcome, RunSettings, SampleHook, run_with_hook};

/// A tank with a manipulated inflow `Fin` and a disturbance `Fd` the schedule RESETs at
/// t = 1.03, between two samples and off the 0.1 grid.
const TANK: &str = "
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
    RelTol := 1E-9 ;  AbsTol := 1E-12 ;  ReportingInterval := 0.1 ;  Solver := \"bdf\" ;
  SCHEDULE
    SEQUENCE
      CONTINUE FOR 1.03
      RESET T.Fd := 0.2 ; END
      CONTINUE FOR 0.97
    END
END
";

const PERIOD: f64 = 0.02;

/// `Fin = 1 + 1.5 (2 - h)` every `PERIOD` from t = 0; fails at sample `fail_at` if given.
struct LevelController {
    samples: usize,
    fail_at: Option<usize>,
}

impl SampleHook for LevelController {
    fn activate(&mut self, _index: u32, _t: f64) -> Result<(), String> {
        Ok(())
    }
    fn deactivate(&mut self, _index: u32, _t: f64) {}
    fn set_target(&mut self, _: u32, _: u32, _: f64) -> Result<(), String> {
        Ok(())
    }
    fn next_sample(&self) -> Option<f64> {
        Some(PERIOD * self.samples as f64)
    }
    fn sample(&mut self, _t: f64, y: &[f64], inputs: &mut [f64]) -> Result<(), String> {
        if self.fail_at == Some(self.samples) {
            return Err("the controller failed".into());
        }
        self.samples += 1;
        inputs[0] = 1.0 + 1.5 * (2.0 - y[0]);
        Ok(())
    }
}

fn compiled(interval: f64) -> CompiledProcess {
    let text = TANK.replace(
        "ReportingInterval := 0.1",
        &format!("ReportingInterval := {interval}"),
    );
    let mut lib = Library::new();
    lib.add("tank.gpm".to_string(), text);
    compile(&lib, None).unwrap_or_else(|d| panic!("does not compile: {d:?}"))
}

fn run(interval: f64, fail_at: Option<usize>) -> (RunOutcome, usize) {
    let p = compiled(interval);
    let model = CompiledDae::new(&p.dae).unwrap();
    let settings = RunSettings::from_procedure(&p.procedure).unwrap();
    let mut hook = LevelController {
        samples: 0,
        fail_at,
    };
    let o = run_with_hook(
        &model,
        &p.procedure,
        &settings,
        &mut |_| {},
        Some(&mut hook),
    );
    (o, hook.samples)
}

/// How many rows have time `t` (within rounding).
fn rows_at(o: &RunOutcome, t: f64) -> usize {
    o.trajectory
        .times()
        .iter()
        .filter(|&&s| (s - t).abs() < 1e-9)
        .count()
}

fn column(o: &RunOutcome, name: &str) -> Vec<f64> {
    o.trajectory.column(name).unwrap()
}

#[test]
fn samples_off_the_reporting_grid_are_not_recorded() {
    let (o, samples) = run(0.1, None);
    assert!(o.error.is_none(), "{:?}", o.error);
    // Samples at 0, 0.02, …, 1.98 (the one at the end, 2.0, is left to a next task).
    assert_eq!(samples, 100);
    let times = o.trajectory.times();
    // Two rows (before and after the move) at t = 0 and at every grid point 0.1 … 1.9 (all of
    // them samples); two at the RESET (t = 1.03); one at the end: 2 + 19·2 + 2 + 1.
    assert_eq!(times.len(), 43, "{times:?}");
    for k in 0..20 {
        let t = 0.1 * k as f64;
        assert_eq!(rows_at(&o, t), 2, "grid point {t}: {times:?}");
    }
    assert_eq!(rows_at(&o, 1.03), 2, "the RESET: {times:?}");
    assert_eq!(rows_at(&o, 2.0), 1, "the end: {times:?}");
    assert_eq!(times[0], 0.0);
    assert!((times[times.len() - 1] - 2.0).abs() < 1e-12);
    // No row at a sample off the grid.
    assert_eq!(rows_at(&o, 0.02), 0);
    assert_eq!(rows_at(&o, 1.04), 0);
    // At a grid point the rows are the two sides of the move: the inflow of the previous
    // sample, then the new one computed from the level there; the RESET steps Fd only.
    let (h, fin, fd) = (column(&o, "T.h"), column(&o, "T.Fin"), column(&o, "T.Fd"));
    let k = times.iter().position(|&t| (t - 0.5).abs() < 1e-9).unwrap();
    assert_eq!(h[k], h[k + 1], "the level is held across the move");
    assert_ne!(fin[k], fin[k + 1]);
    assert_eq!(fin[k + 1], 1.0 + 1.5 * (2.0 - h[k + 1]));
    let r = times.iter().position(|&t| (t - 1.03).abs() < 1e-9).unwrap();
    assert_eq!((fd[r], fd[r + 1]), (0.0, 0.2));
    assert_eq!(fin[r], fin[r + 1]);
}

#[test]
fn reporting_every_sample_records_both_sides_of_every_move_and_agrees_with_the_grid_rows() {
    let (every, samples) = run(PERIOD, None);
    assert!(every.error.is_none(), "{:?}", every.error);
    assert_eq!(samples, 100);
    // Two rows at each of the 100 samples, two at the RESET, one at the end.
    assert_eq!(
        every.trajectory.len(),
        203,
        "{:?}",
        every.trajectory.times()
    );
    for i in 0..samples {
        let t = PERIOD * i as f64;
        assert_eq!(rows_at(&every, t), 2, "sample {t}");
    }
    // The 0.1 run's rows are rows of this run: same instants, same values (the integrator
    // stops at the same samples either way).
    let (coarse, _) = run(0.1, None);
    let (fine_t, coarse_t) = (every.trajectory.times(), coarse.trajectory.times());
    let mut j = 0;
    for (k, &t) in coarse_t.iter().enumerate() {
        while (fine_t[j] - t).abs() > 1e-9 {
            j += 1;
        }
        let (a, b) = (coarse.trajectory.row(k), every.trajectory.row(j));
        for (x, y) in a.iter().zip(b) {
            assert!(
                (x - y).abs() <= 1e-12 * y.abs().max(1.0),
                "t = {t}: {x} vs {y}"
            );
        }
        j += 1;
    }
}

#[test]
fn a_failed_sample_keeps_the_rows_up_to_the_last_point_reached() {
    // Sample 23 (t = 0.46) fails: off the 0.1 grid, yet the last point must be in the results.
    let (o, _) = run(0.1, Some(23));
    assert!(o.error.is_some());
    let times = o.trajectory.times();
    let last = times[times.len() - 1];
    assert!((last - 0.46).abs() < 1e-9, "last row at {last}: {times:?}");
    assert_eq!(rows_at(&o, 0.4), 2);
    // The partial table is written and reads back exactly.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("partial.csv");
    o.trajectory.write_csv(&path).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), o.trajectory.len());
    for (k, row) in rows.iter().enumerate() {
        assert_eq!(row[0].to_bits(), times[k].to_bits());
        for (a, b) in row[1..].iter().zip(o.trajectory.row(k)) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
    }
}
