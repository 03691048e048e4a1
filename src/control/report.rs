//! What a closed-loop run reports besides the plant trajectory: the per-controller CSV columns
//! (held between samples, like the moves), the control metrics per set-point window, solver
//! statistics and the per-sample time split (`-v`: order statistics per part; `-vv`: every
//! sample).
//!
//! Metrics are computed on the sampled measurements (rectangle rule over each sample
//! interval), which is what the controller saw: per controlled variable and window of constant
//! target, IAE = Σ|y−r|·Ts, ISE = Σ(y−r)²·Ts, the largest excursion past the target in the
//! direction of the step (absolute units; 0 if none), and the settling time: from the window's
//! start to the first sample after which |y − r| stays within 2 % of the step (or of |r| when
//! the window has no step, with a floor of 1e-6), `null` if it never settles.

use super::bank::{Controller, SampleRecord};
use super::config::Linearisation;
use gmpc_mpc::SolveStatus;
use gmpc_runtime::Trajectory;
use serde_json::{Value, json};

/// Adds `<ctrl>.<cv>.target`, `<ctrl>.status`, `<ctrl>.iterations`, `<ctrl>.solve_time` for
/// every controller; each row carries the values of the last sample at or before its time
/// (NaN before the first sample; status `-1` there). Status codes: 0 solved, 1 max iterations,
/// 2 infeasible, 3 numerical error, 4 relaxed. A `Linearisation := "named"` controller also has
/// `<ctrl>.model`: the index (0-based, in `Models` order) of the model used at the sample.
/// The table is widened in place.
pub fn add_controller_columns(tr: &mut Trajectory, controllers: &[Controller]) {
    let mut cursor = ColumnCursor::new(controllers);
    tr.append_columns(controller_column_names(controllers), |_, t, extra| {
        cursor.fill(controllers, t, extra);
    });
}

/// The names of the columns [`add_controller_columns`] adds, in order.
pub fn controller_column_names(controllers: &[Controller]) -> Vec<String> {
    let mut names = Vec::new();
    for c in controllers {
        let n = &c.config.name;
        for cv in &c.config.controlled {
            names.push(format!("{n}.{}.target", cv.name));
        }
        names.push(format!("{n}.status"));
        names.push(format!("{n}.iterations"));
        names.push(format!("{n}.solve_time"));
        if named(c) {
            names.push(format!("{n}.model"));
        }
    }
    names
}

/// The controller columns of rows taken in increasing time: per controller, the number of its
/// records at or before the last row's time. Why a cursor: the same values are computed for
/// the rows of a results file written during the run (records up to the row's time are all
/// there by then) and for the table at the end.
pub struct ColumnCursor {
    passed: Vec<usize>,
}

impl ColumnCursor {
    pub fn new(controllers: &[Controller]) -> Self {
        Self {
            passed: vec![0; controllers.len()],
        }
    }

    /// Write the controller columns of the row at time `t` (at or after the previous row's)
    /// into `out` (one value per name of [`controller_column_names`]).
    pub fn fill(&mut self, controllers: &[Controller], t: f64, out: &mut [f64]) {
        let mut at = 0;
        for (c, passed) in controllers.iter().zip(&mut self.passed) {
            let recs = &c.records;
            while *passed < recs.len() && recs[*passed].time <= t {
                *passed += 1;
            }
            let ny = c.config.controlled.len();
            let width = ny + 3 + usize::from(named(c));
            let cols = &mut out[at..at + width];
            at += width;
            match passed.checked_sub(1).map(|i| &recs[i]) {
                Some(r) => {
                    cols[..ny].copy_from_slice(&r.targets);
                    cols[ny] = status_code(r.status);
                    cols[ny + 1] = r.iterations as f64;
                    cols[ny + 2] = r.solve_time;
                    if named(c) {
                        cols[ny + 3] = r.model.map_or(f64::NAN, |m| m as f64);
                    }
                }
                None => {
                    cols.fill(f64::NAN);
                    cols[ny] = -1.0;
                }
            }
        }
    }
}

fn named(c: &Controller) -> bool {
    c.config.linearisation == Linearisation::Named
}

/// The CSV status code of a solve.
pub fn status_code(s: SolveStatus) -> f64 {
    match s {
        SolveStatus::Solved => 0.0,
        SolveStatus::MaxIterations => 1.0,
        SolveStatus::Infeasible => 2.0,
        SolveStatus::NumericalError => 3.0,
        SolveStatus::Relaxed => 4.0,
    }
}

/// Metrics of one controlled variable over one window of constant target.
#[derive(Clone, Debug, PartialEq)]
pub struct WindowMetrics {
    pub start: f64,
    pub end: f64,
    pub target: f64,
    pub iae: f64,
    pub ise: f64,
    pub overshoot: f64,
    pub settling_time: Option<f64>,
}

/// The windows of constant target of controlled variable `cv` of `c`.
pub fn windows(c: &Controller, cv: usize) -> Vec<WindowMetrics> {
    windows_of(&c.records, cv, c.config.sample)
}

/// [`windows`] on bare records with sample time `ts`.
pub fn windows_of(recs: &[SampleRecord], cv: usize, ts: f64) -> Vec<WindowMetrics> {
    let samples: Vec<Measurement> = recs
        .iter()
        .map(|r| Measurement {
            time: r.time,
            target: r.targets[cv],
            output: r.outputs[cv],
        })
        .collect();
    windows_after(&samples, ts, None)
}

/// One sampled controlled variable against its target (from a controller's records or, for a
/// scheme without CONTROLLER, from its trajectory and set point).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measurement {
    pub time: f64,
    pub target: f64,
    pub output: f64,
}

/// The windows of constant target of `samples` (sample time `ts`). `before` is the target in
/// force before the first sample, when known: the first window is then a step from it too
/// (overshoot, 2 % band of the step) instead of a window without a step.
pub fn windows_after(samples: &[Measurement], ts: f64, before: Option<f64>) -> Vec<WindowMetrics> {
    let mut out = Vec::new();
    let mut i = 0;
    let mut prev_target: Option<f64> = before;
    while i < samples.len() {
        let r = samples[i].target;
        let mut j = i;
        while j < samples.len() && samples[j].target == r {
            j += 1;
        }
        out.push(window(&samples[i..j], ts, prev_target));
        prev_target = Some(r);
        i = j;
    }
    out
}

fn window(samples: &[Measurement], ts: f64, prev: Option<f64>) -> WindowMetrics {
    let r = samples[0].target;
    let step = prev.map_or(0.0, |p| r - p);
    let mut iae = 0.0;
    let mut ise = 0.0;
    let mut overshoot: f64 = 0.0;
    let band = if step != 0.0 {
        0.02 * step.abs()
    } else {
        (0.02 * r.abs()).max(1e-6)
    };
    let mut settled_from = None;
    for (k, m) in samples.iter().enumerate() {
        let err = m.output - r;
        iae += err.abs() * ts;
        ise += err * err * ts;
        if step != 0.0 {
            overshoot = overshoot.max(err * step.signum());
        }
        if err.abs() <= band {
            settled_from.get_or_insert(k);
        } else {
            settled_from = None;
        }
    }
    let start = samples[0].time;
    WindowMetrics {
        start,
        end: samples[samples.len() - 1].time + ts,
        target: r,
        iae,
        ise,
        overshoot,
        settling_time: settled_from.map(|k| samples[k].time - start),
    }
}

/// Solver statistics of one controller.
pub fn solver_stats(c: &Controller) -> Value {
    let n = c.records.len().max(1) as f64;
    let count = |s: SolveStatus| c.records.iter().filter(|r| r.status == s).count();
    let mean = |f: fn(&SampleRecord) -> f64| c.records.iter().map(f).sum::<f64>() / n;
    let max_solve = c.records.iter().map(|r| r.solve_time).fold(0.0, f64::max);
    json!({
        "samples": c.records.len(),
        "solved": count(SolveStatus::Solved),
        "max_iterations": count(SolveStatus::MaxIterations),
        "infeasible": count(SolveStatus::Infeasible),
        "numerical_error": count(SolveStatus::NumericalError),
        "mean_iterations": mean(|r| r.iterations as f64),
        "mean_solve_time_s": mean(|r| r.solve_time),
        "max_solve_time_s": max_solve,
        "mean_split_s": {
            "linearise": mean(|r| r.t_linearise),
            "discretise": mean(|r| r.t_discretise),
            "solve": mean(|r| r.t_solve),
            "integrate": mean(|r| r.t_integrate),
        },
    })
}

/// The metrics file: per controller, per controlled variable, per window; and solver stats.
pub fn metrics_json(controllers: &[Controller]) -> Value {
    let ctrls: Vec<Value> = controllers
        .iter()
        .map(|c| {
            let cvs: Vec<Value> = c
                .config
                .controlled
                .iter()
                .enumerate()
                .map(|(i, cv)| {
                    let w: Vec<Value> = windows(c, i)
                        .iter()
                        .map(|w| {
                            json!({"start": w.start, "end": w.end, "target": w.target,
                                   "iae": w.iae, "ise": w.ise, "max_overshoot": w.overshoot,
                                   "settling_time": w.settling_time})
                        })
                        .collect();
                    json!({"name": cv.name, "windows": w})
                })
                .collect();
            json!({"name": c.config.name, "controlled": cvs, "solver": solver_stats(c)})
        })
        .collect();
    json!({ "controllers": ctrls })
}

/// The metrics table printed at the end of a run.
pub fn metrics_table(controllers: &[Controller]) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    for c in controllers {
        let _ = writeln!(
            s,
            "controller {} ({} samples):",
            c.config.name,
            c.records.len()
        );
        let _ = writeln!(
            s,
            "  {:<24} {:>10} {:>10} {:>12} {:>12} {:>10} {:>10}",
            "variable", "from", "target", "IAE", "ISE", "overshoot", "settling"
        );
        for (i, cv) in c.config.controlled.iter().enumerate() {
            for w in windows(c, i) {
                let settle = w
                    .settling_time
                    .map_or_else(|| "-".to_string(), |v| format!("{v:.4}"));
                let _ = writeln!(
                    s,
                    "  {:<24} {:>10.4} {:>10.4} {:>12.5e} {:>12.5e} {:>10.4} {:>10}",
                    cv.name, w.start, w.target, w.iae, w.ise, w.overshoot, settle
                );
            }
        }
        let st = solver_stats(c);
        let _ = writeln!(
            s,
            "  solver: {} solved, {} at the iteration limit, {} infeasible, {} numerical errors; mean {:.1} iterations, mean {:.3e} s per solve",
            st["solved"],
            st["max_iterations"],
            st["infeasible"],
            st["numerical_error"],
            st["mean_iterations"].as_f64().unwrap_or(0.0),
            st["mean_solve_time_s"].as_f64().unwrap_or(0.0)
        );
    }
    s
}

/// Order statistics of one per-sample part, in seconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PartStats {
    pub median: f64,
    pub mean: f64,
    /// Nearest rank: the smallest value with at least 95 % of the values at or below it.
    pub p95: f64,
    pub max: f64,
    pub total: f64,
}

impl PartStats {
    /// The statistics of `values` (reordered in place), `None` when empty. The median of an
    /// even count is the mean of the two middle values. Order statistics by selection, not a
    /// sort: linear in the count (the report of a 15 000-sample run is on its critical path).
    pub fn of(values: &mut [f64]) -> Option<Self> {
        let n = values.len();
        let max = values.iter().copied().max_by(f64::total_cmp)?;
        let total: f64 = values.iter().sum();
        // ceil(0.95 n) in integers: the rank of the 95th percentile, 1-based.
        let rank = (95 * n).div_ceil(100).max(1);
        let p95 = *values.select_nth_unstable_by(rank - 1, f64::total_cmp).1;
        let (below, &mut middle, _) = values.select_nth_unstable_by(n / 2, f64::total_cmp);
        let median = if n % 2 == 1 {
            middle
        } else {
            // The largest value below the upper middle one is the lower middle one.
            let lower = below
                .iter()
                .copied()
                .max_by(f64::total_cmp)
                .unwrap_or(middle);
            0.5 * (lower + middle)
        };
        Some(Self {
            median,
            mean: total / n as f64,
            p95,
            max,
            total,
        })
    }
}

/// One part of a sample: its name and its seconds in a record.
type Part = (&'static str, fn(&SampleRecord) -> f64);

/// The parts of a sample in the order they run; `integrate` is the time since the previous
/// sample of the controller ended (the runner: integration, input restart, rows).
const PARTS: [Part; 4] = [
    ("linearise", |r| r.t_linearise),
    ("discretise", |r| r.t_discretise),
    ("solve", |r| r.t_solve),
    ("integrate", |r| r.t_integrate),
];

/// The `-v` per-sample time split: per controller and part, median, mean, 95th percentile,
/// maximum (µs) and total (s) over the samples, and the same for the whole sample (the sum of
/// the parts). Medians are the typical cost; the totals are what adds up to the wall time (a
/// gap between median and mean is outliers: first samples, re-initialisations, a busy machine).
pub fn time_split(controllers: &[Controller]) -> String {
    let mut s = String::new();
    for c in controllers {
        split_of_records(&mut s, &c.config.name, &c.records);
    }
    s
}

/// [`time_split`] of one controller's records, appended to `s`.
fn split_of_records(s: &mut String, name: &str, records: &[SampleRecord]) {
    use std::fmt::Write;
    let _ = writeln!(
        s,
        "controller {name}: {} samples, time per sample (µs; total in s):",
        records.len()
    );
    let _ = writeln!(
        s,
        "  {:<11} {:>10} {:>10} {:>10} {:>11} {:>9}",
        "part", "median", "mean", "p95", "max", "total"
    );
    let mut values = Vec::with_capacity(records.len());
    let mut row = |part: &str, values: &mut Vec<f64>| {
        if let Some(p) = PartStats::of(values) {
            let _ = writeln!(
                s,
                "  {:<11} {:>10.2} {:>10.2} {:>10.2} {:>11.2} {:>9.3}",
                part,
                1e6 * p.median,
                1e6 * p.mean,
                1e6 * p.p95,
                1e6 * p.max,
                p.total
            );
        }
    };
    for (part, f) in PARTS {
        values.clear();
        values.extend(records.iter().map(f));
        row(part, &mut values);
    }
    values.clear();
    values.extend(
        records
            .iter()
            .map(|r| PARTS.iter().map(|(_, f)| f(r)).sum::<f64>()),
    );
    row("sample", &mut values);
}

/// The time spent inside the controllers' samples (linearise, discretise, solve), summed over
/// every controller and sample.
pub fn controller_time(controllers: &[Controller]) -> std::time::Duration {
    let seconds: f64 = controllers
        .iter()
        .flat_map(|c| &c.records)
        .map(|r| r.t_linearise + r.t_discretise + r.t_solve)
        .sum();
    std::time::Duration::from_secs_f64(seconds.max(0.0))
}

/// The `-vv` per-sample table: every sample's time and parts (µs).
pub fn time_split_per_sample(controllers: &[Controller]) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    for c in controllers {
        let _ = writeln!(
            s,
            "controller {} per-sample time split (µs):",
            c.config.name
        );
        let _ = writeln!(
            s,
            "  {:>6} {:>10} {:>11} {:>11} {:>11} {:>11}",
            "k", "t", "linearise", "discretise", "solve", "integrate"
        );
        for (k, r) in c.records.iter().enumerate() {
            let _ = writeln!(
                s,
                "  {:>6} {:>10.4} {:>11.2} {:>11.2} {:>11.2} {:>11.2}",
                k,
                r.time,
                1e6 * r.t_linearise,
                1e6 * r.t_discretise,
                1e6 * r.t_solve,
                1e6 * r.t_integrate
            );
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(time: f64, target: f64, y: f64) -> SampleRecord {
        SampleRecord {
            time,
            targets: vec![target],
            outputs: vec![y],
            moves: vec![0.0],
            status: SolveStatus::Solved,
            iterations: 1,
            solve_time: 0.0,
            t_linearise: 0.0,
            t_discretise: 0.0,
            t_solve: 0.0,
            t_integrate: 0.0,
            model: None,
        }
    }

    #[test]
    fn window_metrics_by_hand() {
        let ts = 0.5;
        let ys = [0.0, 0.0, 0.5, 1.2, 1.01, 1.0];
        let recs: Vec<_> = ys
            .iter()
            .enumerate()
            .map(|(k, &y)| rec(k as f64 * ts, if k < 2 { 0.0 } else { 1.0 }, y))
            .collect();
        let w = windows_of(&recs, 0, ts);
        assert_eq!(w.len(), 2);
        assert_eq!(
            (w[0].iae, w[0].overshoot, w[0].settling_time),
            (0.0, 0.0, Some(0.0))
        );
        let step = &w[1];
        assert_eq!((step.start, step.end, step.target), (1.0, 3.0, 1.0));
        assert!((step.iae - (0.5 + 0.2 + 0.01) * ts).abs() < 1e-12);
        assert!((step.ise - (0.25 + 0.04 + 0.0001) * ts).abs() < 1e-12);
        assert!((step.overshoot - 0.2).abs() < 1e-12);
        // Within 2 % of the unit step from the sample at t = 2 on.
        assert_eq!(step.settling_time, Some(1.0));
    }

    #[test]
    fn the_first_window_is_a_step_from_the_target_before() {
        let m = |time: f64, output: f64| Measurement {
            time,
            target: 1.0,
            output,
        };
        let samples = [m(0.0, 0.0), m(1.0, 1.5), m(2.0, 1.0)];
        let without = windows_after(&samples, 1.0, None);
        assert_eq!(
            (without[0].overshoot, without[0].settling_time),
            (0.0, Some(2.0))
        );
        let after = windows_after(&samples, 1.0, Some(0.0));
        assert_eq!(after.len(), 1);
        assert!((after[0].overshoot - 0.5).abs() < 1e-15);
        assert!((after[0].iae - 1.5).abs() < 1e-15 && (after[0].ise - 1.25).abs() < 1e-15);
        assert_eq!(after[0].settling_time, Some(2.0));
    }

    #[test]
    fn part_stats_by_hand() {
        // 20 values 1..=20 shuffled: median 10.5, mean 10.5, p95 = the 19th value, max 20.
        let mut v: Vec<f64> = (1..=20).map(|k| f64::from((k * 7) % 20 + 1)).collect();
        let p = PartStats::of(&mut v).unwrap();
        assert_eq!(
            (p.median, p.mean, p.p95, p.max, p.total),
            (10.5, 10.5, 19.0, 20.0, 210.0)
        );
        // Odd count: the middle value; p95 of 3 values is the largest (rank ceil(2.85) = 3).
        let mut v = vec![5.0, 1.0, 3.0];
        let p = PartStats::of(&mut v).unwrap();
        assert_eq!((p.median, p.p95, p.max), (3.0, 5.0, 5.0));
        // One outlier moves the mean, not the median.
        let mut v = vec![1.0; 99];
        v.push(1001.0);
        let p = PartStats::of(&mut v).unwrap();
        assert_eq!((p.median, p.p95), (1.0, 1.0));
        assert!((p.mean - 11.0).abs() < 1e-12);
        assert_eq!(PartStats::of(&mut []), None);
    }

    #[test]
    fn part_stats_by_selection_match_a_sort() {
        // Pseudo-random values with ties, odd and even counts.
        let mut state = 12345_u64;
        for n in [1, 2, 3, 4, 19, 20, 21, 100, 1001, 15000] {
            let mut v: Vec<f64> = (0..n)
                .map(|_| {
                    state = state
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    f64::from(u32::try_from(state >> 52).unwrap()) * 1e-6
                })
                .collect();
            let mut sorted = v.clone();
            sorted.sort_unstable_by(f64::total_cmp);
            let p = PartStats::of(&mut v).unwrap();
            let median = if n % 2 == 1 {
                sorted[n / 2]
            } else {
                0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
            };
            let rank = (95 * n).div_ceil(100).max(1);
            assert_eq!(
                (p.median, p.p95, p.max),
                (median, sorted[rank - 1], sorted[n - 1]),
                "{n} values"
            );
            let total: f64 = sorted.iter().sum();
            assert!(
                (p.total - total).abs() <= 1e-12 * total.abs().max(1.0),
                "{n}"
            );
        }
    }

    #[test]
    fn the_time_split_has_one_row_per_part_and_the_sample_sum() {
        let recs: Vec<_> = (0..4)
            .map(|k| SampleRecord {
                t_linearise: 1e-6 * f64::from(k + 1),
                t_solve: 2e-6,
                ..rec(f64::from(k), 0.0, 0.0)
            })
            .collect();
        let mut text = String::new();
        split_of_records(&mut text, "C", &recs);
        let row = |name: &str| -> Vec<f64> {
            let line = text
                .lines()
                .find(|l| l.split_whitespace().next() == Some(name))
                .unwrap_or_else(|| panic!("no {name} row in {text}"));
            line.split_whitespace()
                .skip(1)
                .map(|x| x.parse().unwrap())
                .collect()
        };
        assert_eq!(row("linearise"), vec![2.5, 2.5, 4.0, 4.0, 0.0]);
        assert_eq!(row("solve"), vec![2.0, 2.0, 2.0, 2.0, 0.0]);
        assert_eq!(row("sample"), vec![4.5, 4.5, 6.0, 6.0, 0.0]);
        assert!(text.contains("4 samples"), "{text}");
    }

    #[test]
    fn a_window_that_never_settles_has_no_settling_time() {
        let recs = [rec(0.0, 0.0, 0.0), rec(1.0, 1.0, 0.0), rec(2.0, 1.0, 0.5)];
        let w = windows_of(&recs, 0, 1.0);
        assert_eq!(w[1].settling_time, None);
        assert_eq!(w[1].overshoot, 0.0);
    }
}
