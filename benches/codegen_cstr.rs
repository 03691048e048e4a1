//! `gmpc codegen` on the CSTR's linear MPC (`examples/cstr_mpc.gpm`, PROCESS CSTR_LMPC): the
//! generated C controller against the Rust CDAL, per closed-loop step, on the 200 states of a
//! `gmpc simulate` run of the process with `Solver := "cdal"` (its last set-point held 5 s
//! instead of 4, so that it has 200 samples; the generated code is the example's).
//!
//! `main` runs the `gmpc` binary of this build, or `$GMPC_BIN` (simulate with `--dump-qp 0`,
//! codegen), builds
//! the generated `.c` with `gcc -std=c99 -Wall -Wextra -Werror -pedantic -O2` together with a
//! timing main fed the 200 absolute states (x, u_prev, r) over stdin (reset + 200 warm-started
//! steps, repeated for at least 2 s, `clock()`), and prints the C time per step and `size` of
//! the controller object. The divan bench times the Rust CDAL (`Cdal::solve`, default settings
//! as the C) on the same 200 deviation problems. Without gcc or `size` only the Rust side runs.

use gmpc_mpc::cdal::{Cdal, Settings};
use gmpc_mpc::{MpcProblem, MpcSolver};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

#[path = "../mpc/benches/common/c_timing.rs"]
mod c_timing;
use c_timing::time_generated_c;

const STEPS: usize = 200;

/// The 200 sampled states (absolute x, u_prev, r), the loop's problem and the C directory.
struct Setup {
    records: Vec<Vec<f64>>,
    problem: MpcProblem,
    x_lin: Vec<f64>,
    u_lin: Vec<f64>,
    y_lin: Vec<f64>,
    dir: PathBuf,
}

fn gmpc(dir: &Path, args: &[&str]) {
    // `GMPC_BIN` runs another build of gmpc (the files it writes are what is timed here).
    let bin = std::env::var_os("GMPC_BIN")
        .map_or_else(|| env!("CARGO_BIN_EXE_gmpc").into(), PathBuf::from);
    let out = Command::new(bin)
        .current_dir(dir)
        .args(args)
        .output()
        .expect("gmpc runs");
    assert!(
        out.status.success(),
        "gmpc {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The `lin` value of each header line starting with ` *   {slot}[`.
fn lin(header: &str, slot: char) -> Vec<f64> {
    header
        .lines()
        .filter(|l| l.starts_with(&format!(" *   {slot}[")))
        .map(|l| {
            let w: Vec<&str> = l.split_whitespace().collect();
            let k = w.iter().position(|x| *x == "lin").expect("lin");
            w[k + 1].parse().expect("number")
        })
        .collect()
}

fn setup() -> &'static Setup {
    static SETUP: OnceLock<Setup> = OnceLock::new();
    SETUP.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("gmpc_codegen_cstr_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/cstr_mpc.gpm");
        let text = std::fs::read_to_string(&example).unwrap();
        let (head, tail) = text.rsplit_once("CONTINUE FOR 4").unwrap();
        let cdal = format!("{head}CONTINUE FOR 5{tail}").replace(
            "Linearisation := \"at_start\" ;  Solver := \"active_set\"",
            "Linearisation := \"at_start\" ;  Solver := \"cdal\"",
        );
        std::fs::write(dir.join("cstr_cdal.gpm"), cdal).unwrap();
        let ex = example.display().to_string();
        gmpc(
            &dir,
            &[
                "codegen",
                &ex,
                "--controller",
                "TempCtl",
                "--name",
                "cstr",
                "--out",
                ".",
            ],
        );
        gmpc(
            &dir,
            &[
                "simulate",
                "cstr_cdal.gpm",
                "--process",
                "CSTR_LMPC",
                "--dump-qp",
                "0",
                "--out",
                "run.csv",
            ],
        );
        let header = std::fs::read_to_string(dir.join("cstr_mpc.h")).unwrap();
        let qp = std::fs::read_to_string(dir.join("qp_TempCtl_0.json")).unwrap();
        let problem = gmpc_mpc::file::parse_problem(&qp).unwrap();
        // The first row at each sample time is the state the controller saw, with the input
        // held before its move.
        let csv = std::fs::read_to_string(dir.join("run.csv")).unwrap();
        let mut lines = csv.lines();
        let names: Vec<&str> = lines.next().unwrap().split(',').collect();
        let col = |n: &str| names.iter().position(|x| *x == n).unwrap();
        let cols = [
            col("R1.Ca"),
            col("R1.T"),
            col("R1.Tc"),
            col("TempCtl.R1.T.target"),
        ];
        let mut records = Vec::with_capacity(STEPS);
        for line in lines {
            let row: Vec<f64> = line.split(',').map(|v| v.parse().unwrap()).collect();
            let k = records.len() as f64;
            if records.len() < STEPS && (row[0] - 0.05 * k).abs() < 1e-9 {
                records.push(cols.iter().map(|&c| row[c]).collect());
            }
        }
        assert_eq!(records.len(), STEPS);
        Setup {
            records,
            problem,
            x_lin: lin(&header, 'x'),
            u_lin: lin(&header, 'u'),
            y_lin: lin(&header, 'r'),
            dir,
        }
    })
}

fn c_side(s: &Setup) -> Option<()> {
    time_generated_c(&s.dir, "cstr", &s.records)
}

fn main() {
    if c_side(setup()).is_none() {
        println!("cstr: C side skipped (gcc or size missing, or the build failed)");
    }
    divan::main();
    let _ = std::fs::remove_dir_all(&setup().dir);
}

/// Rust CDAL on the 200 CSTR closed-loop states (warm started, reset per loop), per loop.
#[divan::bench(sample_count = 5, sample_size = 1)]
fn rust_cdal_cstr(bencher: divan::Bencher) {
    let s = setup();
    let problems: Vec<MpcProblem> = s
        .records
        .iter()
        .map(|r| {
            let mut p = s.problem.clone();
            let nx = s.x_lin.len();
            for (x0, (x, x_lin)) in p.x0.iter_mut().zip(r.iter().zip(&s.x_lin)) {
                *x0 = x - x_lin;
            }
            p.u_prev[0] = r[nx] - s.u_lin[0];
            p.dr[0] = r[nx + 1] - s.y_lin[0];
            p
        })
        .collect();
    let mut solver = Cdal::new(&s.problem, Settings::default());
    bencher
        .counter(divan::counter::ItemsCount::new(STEPS))
        .bench_local(|| {
            solver.reset_warm_start();
            let mut sink = 0.0;
            for q in &problems {
                sink += solver.solve(q).du[0];
            }
            sink
        });
}
