//! Generated C controller against the Rust CDAL, per closed-loop step (200 warm-started steps
//! of AFTI-16 with a set-point change, and of a 3-mass chain). Before the divan benches of the
//! Rust side, `main` generates the C for the same problems, builds it with `gcc -O2` together
//! with a small timing main (fed the same 200 states over stdin), prints the C time per step
//! and the `size` of the compiled controller object. Needs gcc (and binutils' `size`); without
//! them only the Rust side runs.

use gmpc_mpc::MpcProblem;
use gmpc_mpc::MpcSolver;
use gmpc_mpc::cdal::{Cdal, Settings};
use gmpc_mpc::codegen::{ControllerSpec, generate};
use gmpc_mpc::test_problems::{afti16, mass_spring_chain, next_sample};
use std::io::Write;
use std::process::{Command, Stdio};

const STEPS: usize = 200;

fn afti() -> MpcProblem {
    afti16(10)
}

fn chain() -> MpcProblem {
    let mut p = mass_spring_chain(3, 10, 3);
    p.dr = vec![0.2, -0.1, 0.0];
    p
}

/// The 200 closed-loop problems of the Rust loop (the plant is the model).
fn closed_loop(p0: &MpcProblem) -> Vec<MpcProblem> {
    let mut solver = Cdal::new(p0, Settings::default());
    let mut p = p0.clone();
    let mut out = Vec::with_capacity(STEPS);
    for t in 0..STEPS {
        if t == STEPS / 2 {
            p.dr.iter_mut().for_each(|r| *r *= -0.5);
        }
        out.push(p.clone());
        let du0 = solver.solve(&p).du[..p.nu()].to_vec();
        p = next_sample(&p, &du0);
    }
    out
}

const TIMING_MAIN: &str = r#"#include <stdio.h>
#include <time.h>
#include "@name@_mpc.h"
#define REC (@N@_MPC_NX + @N@_MPC_NU + @N@_MPC_NY)
static double recs[200][REC];
int main(void)
{
    double u[@N@_MPC_NU], sink = 0.0;
    int n = 0, i, rep, reps = 0;
    clock_t start;
    double elapsed;
    while (n < 200) {
        for (i = 0; i < REC; ++i) {
            if (scanf("%lf", &recs[n][i]) != 1) {
                goto done;
            }
        }
        n++;
    }
done:
    start = clock();
    do {
        @name@_mpc_reset();
        for (rep = 0; rep < n; ++rep) {
            (void)@name@_mpc_step(recs[rep], recs[rep] + @N@_MPC_NX,
                                  recs[rep] + @N@_MPC_NX + @N@_MPC_NU, u);
            sink += u[0];
        }
        reps++;
        elapsed = (double)(clock() - start) / CLOCKS_PER_SEC;
    } while (elapsed < 2.0);
    printf("%.3f us/step over %d steps (checksum %g)\n", 1e6 * elapsed / (reps * n), reps * n, sink);
    return 0;
}
"#;

fn c_side(name: &str, p: &MpcProblem, loop_problems: &[MpcProblem]) -> Option<()> {
    Command::new("gcc").arg("--version").output().ok()?;
    let dir = tempfile::tempdir().ok()?;
    let code = generate(&ControllerSpec::new(name, p.clone(), Settings::default())).ok()?;
    std::fs::write(dir.path().join(&code.header_name), &code.header).ok()?;
    std::fs::write(dir.path().join(&code.source_name), &code.source).ok()?;
    let main = TIMING_MAIN
        .replace("@name@", name)
        .replace("@N@", &name.to_ascii_uppercase());
    std::fs::write(dir.path().join("timing.c"), main).ok()?;
    let obj = dir.path().join("ctl.o");
    let exe = dir.path().join("timing");
    let flags = [
        "-std=c99",
        "-Wall",
        "-Wextra",
        "-Werror",
        "-pedantic",
        "-O2",
    ];
    let ok = Command::new("gcc")
        .args(flags)
        .arg("-c")
        .arg(dir.path().join(&code.source_name))
        .arg("-o")
        .arg(&obj)
        .status()
        .ok()?
        .success()
        && Command::new("gcc")
            .args(flags)
            .arg(dir.path().join("timing.c"))
            .arg(&obj)
            .arg("-o")
            .arg(&exe)
            .arg("-lm")
            .status()
            .ok()?
            .success();
    if !ok {
        eprintln!("{name}: gcc failed");
        return None;
    }
    let size = Command::new("size").arg(&obj).output().ok()?;
    println!(
        "{name}: size of the -O2 object:\n{}",
        String::from_utf8_lossy(&size.stdout)
    );
    let input: String = loop_problems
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
    let out = child.wait_with_output().ok()?;
    println!(
        "{name}: generated C (gcc -O2): {}",
        String::from_utf8_lossy(&out.stdout).trim()
    );
    Some(())
}

fn main() {
    for (name, p) in [("afti16", afti()), ("chain3", chain())] {
        if c_side(name, &p, &closed_loop(&p)).is_none() {
            println!("{name}: C side skipped (gcc, size or the generator failed)");
        }
    }
    divan::main();
}

fn rust_loop(bencher: divan::Bencher, p: MpcProblem) {
    let problems = closed_loop(&p);
    let mut solver = Cdal::new(&p, Settings::default());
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

/// Rust CDAL on the 200 AFTI-16 closed-loop problems (warm started), per loop.
#[divan::bench(sample_count = 5, sample_size = 1)]
fn rust_cdal_afti16(bencher: divan::Bencher) {
    rust_loop(bencher, afti());
}

/// Rust CDAL on the 200 chain closed-loop problems, per loop.
#[divan::bench(sample_count = 5, sample_size = 1)]
fn rust_cdal_chain3(bencher: divan::Bencher) {
    rust_loop(bencher, chain());
}
