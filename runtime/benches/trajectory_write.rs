//! The results writers on a table the size of the 300 s flash SL-MPC run reported at every
//! 0.02 s sample (30 004 rows × 290 columns, ~160 MB of CSV), against the writer they replaced
//! (`f64::to_string` per value into one growing `String`), kept here as the reference.
//!
//! `cargo bench -p gmpc-runtime --bench trajectory_write`

use gmpc_runtime::Trajectory;

fn main() {
    divan::main();
}

const ROWS: usize = 30_004;
const COLUMNS: usize = 290;

/// Smooth values over several decades with full-precision digits, like simulation results.
fn table() -> Trajectory {
    let names = (0..COLUMNS).map(|j| format!("F.Unit{}.x", j)).collect();
    let mut t = Trajectory::new(names);
    let mut row = vec![0.0; COLUMNS];
    for k in 0..ROWS {
        let time = k as f64 * 0.01;
        for (j, v) in row.iter_mut().enumerate() {
            let scale = 10f64.powi((j % 9) as i32 - 3);
            *v = scale * (1.5 + (0.001 * time * (j + 1) as f64).sin());
        }
        t.push(time, &row);
    }
    t
}

/// The writer before: `to_string` per value, pushed into one `String`.
fn display_csv(t: &Trajectory) -> String {
    let mut s = String::with_capacity(16 * (t.len() + 1) * (t.names().len() + 1));
    s.push_str("time");
    for n in t.names() {
        s.push(',');
        s.push_str(n);
    }
    s.push('\n');
    for k in 0..t.len() {
        s.push_str(&t.times()[k].to_string());
        for v in t.row(k) {
            s.push(',');
            s.push_str(&v.to_string());
        }
        s.push('\n');
    }
    s
}

#[divan::bench(sample_count = 5)]
fn csv_text_display_reference(bencher: divan::Bencher) {
    let t = table();
    bencher.bench_local(|| display_csv(&t).len());
}

#[divan::bench(sample_count = 5)]
fn csv_text(bencher: divan::Bencher) {
    let t = table();
    bencher.bench_local(|| t.to_csv().len());
}

/// The whole atomic write (temporary file, fsync, rename) into the system's temp directory.
#[divan::bench(sample_count = 5)]
fn csv_file(bencher: divan::Bencher) {
    let t = table();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("results.csv");
    bencher.bench_local(|| t.write_csv(&path).unwrap());
}

#[divan::bench(sample_count = 5)]
fn json_file(bencher: divan::Bencher) {
    let t = table();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("results.json");
    bencher.bench_local(|| t.write_json(&path).unwrap());
}
