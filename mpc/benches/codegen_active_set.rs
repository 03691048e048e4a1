//! The generated active-set C controller (`generate_active_set`) per closed-loop QP, on the
//! AFTI-16 sequence of the shared benchmark harness (`/work/shared/bench`, problem
//! `afti16_T10`: Wy = 100·I, WΔu = 0.1·I, |Δu| ≤ 5, |u| ≤ 25, |α| ≤ 0.5, |θ| ≤ 100, T = 10,
//! x0 = 0, r = (0, 10) for 100 samples then (0, 0), plant = model, 200 samples).
//!
//! `main` runs the Rust condensed loop once for the 200 states, generates the C, builds it with
//! `gcc -std=c99 -O2` and a timing main that replays the 200 warm-started steps 20 times from a
//! reset, timing each step with `clock_gettime` (per QP the minimum over replays, then median and
//! p95 over the warm QPs 1..199: the harness's statistic), and prints the largest C/Rust move
//! difference. With `DAQP_PYTHON=<python with daqp and numpy>` it also exports the same 200
//! condensed QPs and times DAQP on them in the same run (`daqp.Model`, hot start, its internal
//! `solve_time`, the harness's `Daqp` class). The divan bench times the Rust `CondensedSolver`
//! on the same loop. Needs gcc; without it only the Rust side runs.

use gmpc_mpc::codegen::{ControllerSpec, generate_active_set};
use gmpc_mpc::condensed::{CondensedQp, CondensedSolver, Settings};
use gmpc_mpc::test_problems::{afti16, diag, next_sample};
use gmpc_mpc::{MpcProblem, MpcSolver};
use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

const STEPS: usize = 200;

/// The harness's AFTI-16 at T = 10.
fn harness_afti() -> MpcProblem {
    let mut p = afti16(10);
    p.Wy = diag(&[100.0, 100.0]);
    p.du_min = vec![-5.0; 2];
    p.du_max = vec![5.0; 2];
    p
}

/// The 200 closed-loop problems and the Rust moves.
fn closed_loop(p0: &MpcProblem) -> (Vec<MpcProblem>, Vec<Vec<f64>>) {
    let mut solver = CondensedSolver::new(p0, Settings::default()).expect("valid problem");
    let mut p = p0.clone();
    let (mut problems, mut moves) = (Vec::new(), Vec::new());
    for t in 0..STEPS {
        if t == STEPS / 2 {
            p.dr = vec![0.0, 0.0];
        }
        problems.push(p.clone());
        let du = solver.solve(&p).du.clone();
        p = next_sample(&p, &du[..p.nu()]);
        moves.push(du);
    }
    (problems, moves)
}

const TIMING_MAIN: &str = r#"#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>
#include "@name@_mpc.h"
#define REC (@N@_MPC_NX + @N@_MPC_NU + @N@_MPC_NY)
#define NMOV (@N@_MPC_NH * @N@_MPC_NU)
#define REPLAYS 20
static double recs[200][REC], best[200], moves[200][NMOV];
static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}
static int cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : (x > y);
}
#include <stdlib.h>
int main(void)
{
    double u[@N@_MPC_NU];
    int n = 0, i, k, rep, status, bad = 0;
    long iters = 0, max_iters = 0;
    while (n < 200) {
        for (i = 0; i < REC; ++i) {
            if (scanf("%lf", &recs[n][i]) != 1) {
                goto done;
            }
        }
        best[n] = 1e30;
        n++;
    }
done:
    for (rep = 0; rep < REPLAYS; ++rep) {
        @name@_mpc_reset();
        for (k = 0; k < n; ++k) {
            double t0 = now(), dt;
            status = @name@_mpc_step(recs[k], recs[k] + @N@_MPC_NX,
                                     recs[k] + @N@_MPC_NX + @N@_MPC_NU, u);
            dt = now() - t0;
            if (dt < best[k]) {
                best[k] = dt;
            }
            if (rep == 0) {
                const double *m = @name@_mpc_moves();
                bad += status != 0;
                iters += @name@_mpc_iterations();
                if (@name@_mpc_iterations() > max_iters) {
                    max_iters = @name@_mpc_iterations();
                }
                for (i = 0; i < NMOV; ++i) {
                    moves[k][i] = m[i];
                }
            }
        }
    }
    for (k = 0; k < n; ++k) {
        for (i = 0; i < NMOV; ++i) {
            printf("%.17g ", moves[k][i]);
        }
        printf("\n");
    }
    printf("cold %.3f\n", 1e6 * best[0]);
    qsort(best + 1, n - 1, sizeof(double), cmp);
    printf("stats %.3f %.3f %ld %ld %d\n", 1e6 * best[1 + (n - 1) / 2],
           1e6 * best[1 + (95 * (n - 1)) / 100], iters, max_iters, bad);
    return 0;
}
"#;

/// Builds and runs the timing main; prints the C figures and the C/Rust move difference.
fn c_side(dir: &Path, p: &MpcProblem, problems: &[MpcProblem], rust: &[Vec<f64>]) -> Option<()> {
    let name = "afti";
    let spec = ControllerSpec::new(name, p.clone(), gmpc_mpc::cdal::Settings::default());
    let code = generate_active_set(&spec, &Settings::default()).ok()?;
    std::fs::write(dir.join(&code.header_name), &code.header).ok()?;
    std::fs::write(dir.join(&code.source_name), &code.source).ok()?;
    let main = TIMING_MAIN.replace("@name@", name).replace("@N@", "AFTI");
    std::fs::write(dir.join("timing.c"), main).ok()?;
    let exe = dir.join("timing");
    let ok = Command::new("gcc")
        .args(["-std=c99", "-O2"])
        .arg(dir.join(&code.source_name))
        .arg(dir.join("timing.c"))
        .arg("-o")
        .arg(&exe)
        .arg("-lm")
        .status()
        .ok()?
        .success();
    if !ok {
        return None;
    }
    let input: String = problems
        .iter()
        .map(|q| {
            let v: Vec<String> =
                q.x0.iter()
                    .chain(&q.u_prev)
                    .chain(&q.dr)
                    .map(|x| format!("{x:e}"))
                    .collect();
            v.join(" ") + "\n"
        })
        .collect();
    let mut child = Command::new(&exe)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .ok()?;
    child.stdin.take()?.write_all(input.as_bytes()).ok()?;
    let out = String::from_utf8(child.wait_with_output().ok()?.stdout).ok()?;
    let lines: Vec<&str> = out.lines().collect();
    let mut worst = 0.0f64;
    for (line, r) in lines.iter().zip(rust) {
        for (c, x) in line.split_whitespace().zip(r) {
            let c: f64 = c.parse().ok()?;
            worst = worst.max((c - x).abs() / x.abs().max(1.0));
        }
    }
    let stats: Vec<&str> = lines.last()?.split_whitespace().collect();
    let cold = lines.get(lines.len() - 2)?;
    println!(
        "generated active-set C (gcc -O2), AFTI-16 T = 10, 200 QPs: warm median {} us, p95 {} us, \
         QP 0 ({cold} us); {} working-set changes in all (max {} per QP), {} not solved; \
         largest C/Rust move difference {worst:.1e}",
        stats[1], stats[2], stats[3], stats[4], stats[5]
    );
    Some(())
}

const DAQP_SCRIPT: &str = r#"
import json, sys, numpy as np, daqp
d = json.load(open(sys.argv[1]))
H, G = np.array(d["H"]), np.array(d["G"])
vlo, vhi = np.array(d["vlo"]), np.array(d["vhi"])
n = len(d["f"])
best = [1e30] * n
worst_err = 0.0
for rep in range(5):
    m = daqp.Model()
    for k in range(n):
        f = np.array(d["f"][k])
        bu = np.ascontiguousarray(np.concatenate([vhi, np.minimum(d["ghi"][k], 1e30)]))
        bl = np.ascontiguousarray(np.concatenate([vlo, np.maximum(d["glo"][k], -1e30)]))
        if k == 0:
            m.setup(H, f, G, bu, bl, np.zeros(bu.size, dtype=np.int32))
        else:
            m.update(f=f, bupper=bu, blower=bl)
        x, fval, flag, info = m.solve()
        best[k] = min(best[k], info["solve_time"] + info.get("setup_time", 0.0))
        ref = np.array(d["rust"][k])
        worst_err = max(worst_err, np.max(np.abs(np.array(x) - ref)) / max(1.0, np.max(np.abs(ref))))
w = sorted(best[1:])
print("DAQP %s (same QPs, solver-internal time): warm median %.3f us, p95 %.3f us, QP 0 %.3f us; largest DAQP/Rust move difference %.1e"
      % (daqp.__version__ if hasattr(daqp, "__version__") else "", 1e6 * w[(n - 1) // 2], 1e6 * w[(95 * (n - 1)) // 100], 1e6 * best[0], worst_err))
"#;

/// Exports the condensed QPs and times DAQP on them (when `DAQP_PYTHON` is set).
fn daqp_side(dir: &Path, problems: &[MpcProblem], rust: &[Vec<f64>]) -> Option<()> {
    let python = std::env::var("DAQP_PYTHON").ok()?;
    let mut qp = CondensedQp::new(&problems[0]);
    let (n, m) = (qp.n, qp.m);
    let (mut f, mut glo, mut ghi) = (Vec::new(), Vec::new(), Vec::new());
    let inf = |v: &[f64]| -> Vec<f64> { v.iter().map(|x| x.clamp(-1e30, 1e30)).collect() };
    for p in problems {
        qp.update(p);
        f.push(qp.g.clone());
        glo.push(inf(&qp.lba));
        ghi.push(inf(&qp.uba));
    }
    let h: Vec<Vec<f64>> = (0..n).map(|i| qp.h[i * n..(i + 1) * n].to_vec()).collect();
    let g: Vec<Vec<f64>> = (0..m).map(|i| qp.a[i * n..(i + 1) * n].to_vec()).collect();
    let json = serde_json::json!({
        "H": h, "G": g, "vlo": inf(&qp.lb), "vhi": inf(&qp.ub),
        "f": f, "glo": glo, "ghi": ghi, "rust": rust,
    });
    let file = dir.join("qps.json");
    std::fs::write(&file, json.to_string()).ok()?;
    std::fs::write(dir.join("daqp_time.py"), DAQP_SCRIPT).ok()?;
    let out = Command::new(python)
        .arg(dir.join("daqp_time.py"))
        .arg(&file)
        .output()
        .ok()?;
    print!("{}", String::from_utf8_lossy(&out.stdout));
    eprint!("{}", String::from_utf8_lossy(&out.stderr));
    Some(())
}

fn main() {
    let p = harness_afti();
    let (problems, rust) = closed_loop(&p);
    if let Ok(dir) = tempfile::tempdir() {
        if c_side(dir.path(), &p, &problems, &rust).is_none() {
            println!("C side skipped (gcc or the generator failed)");
        }
        if std::env::var("DAQP_PYTHON").is_ok() && daqp_side(dir.path(), &problems, &rust).is_none()
        {
            println!("DAQP side failed");
        }
    }
    divan::main();
}

/// Rust condensed active set on the 200 AFTI-16 closed-loop problems (warm started), per loop.
#[divan::bench(sample_count = 20, sample_size = 1)]
fn rust_condensed_afti16(bencher: divan::Bencher) {
    let p = harness_afti();
    let (problems, _) = closed_loop(&p);
    let mut solver = CondensedSolver::new(&p, Settings::default()).expect("valid problem");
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
