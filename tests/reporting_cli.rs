//! `gmpc simulate` of a closed loop reports at `ReportingInterval`, not at every controller
//! sample: the CSTR SL-MPC (SAMPLE 0.05) reported every 0.2 s has only grid rows, and each of
//! them (controller columns included) is the same row as in the run reported at every sample.

mod control_common;
use control_common::*;

fn with_interval(interval: &str) -> String {
    with_options(
        &cstr_short(),
        "ReportingInterval := 0.05 ;",
        &format!("ReportingInterval := {interval} ;"),
    )
}

/// The rows at time `t` (within rounding).
fn rows_at(t: &Table, time: f64) -> Vec<&Vec<f64>> {
    t.rows
        .iter()
        .filter(|r| (r[0] - time).abs() < 1e-9)
        .collect()
}

#[test]
fn a_coarse_reporting_interval_keeps_the_grid_rows_of_the_per_sample_table() {
    let (ok, err, every, _d) = run(&with_interval("0.05"), None, &[]);
    assert!(ok, "{err}");
    let (ok, err, coarse, _d) = run(&with_interval("0.2"), None, &[]);
    assert!(ok, "{err}");
    assert_eq!(every.names, coarse.names);
    let times = coarse.col("time");
    // Only grid instants (the RESET at t = 1 is one): 0, 0.2, …, 2.0.
    for &t in &times {
        let k = (t / 0.2).round();
        assert!(
            (t - 0.2 * k).abs() < 1e-9,
            "row at {t} is off the grid: {times:?}"
        );
    }
    for k in 0..=10 {
        assert!(
            !rows_at(&coarse, 0.2 * k as f64).is_empty(),
            "no row at {}",
            0.2 * k as f64
        );
    }
    // The per-sample table has rows at every sample, 0.05 apart.
    for k in 0..40 {
        let t = 0.05 * k as f64;
        assert!(!rows_at(&every, t).is_empty(), "no row at the sample {t}");
    }
    assert!(
        coarse.rows.len() * 3 < every.rows.len(),
        "{} vs {}",
        coarse.rows.len(),
        every.rows.len()
    );
    // Same rows at each grid instant, in the same order, controller columns included
    // (not the solve time: a wall-clock measurement).
    let solve_time = every
        .names
        .iter()
        .position(|n| n == "TempCtl.solve_time")
        .expect("controller columns");
    for k in 0..=10 {
        let t = 0.2 * k as f64;
        let (a, b) = (rows_at(&coarse, t), rows_at(&every, t));
        assert_eq!(a.len(), b.len(), "rows at {t}");
        for (ra, rb) in a.iter().zip(&b) {
            for (j, (x, y)) in ra.iter().zip(rb.iter()).enumerate() {
                if j == solve_time || (x.is_nan() && y.is_nan()) {
                    continue;
                }
                assert!(
                    (x - y).abs() <= 1e-9 * y.abs().max(1.0),
                    "{} at t = {t}: {x} vs {y}",
                    every.names[j]
                );
            }
        }
    }
    // The target column steps at the RESET (t = 1) in both tables.
    let target = coarse.col("TempCtl.R1.T.target");
    assert_eq!(target[0], 350.0);
    assert_eq!(*target.last().unwrap(), 355.0);
}
