//! The timing harness for generated C shared by `mpc/benches/codegen.rs` and the root
//! `benches/codegen_cstr.rs` (included by path): compile `<name>_mpc.c` with the strict C99
//! flags at -O2, print the object's `size`, and time `<name>_mpc_step` over given records
//! `[x, u_prev, r]` (repeated for at least 2 s) by a small `main` read from stdin.
//!
//! Why a C-side clock: the Rust benches time CDAL in-process; the generated code is timed the
//! same way, without process start-up, so the two per-step figures compare.

use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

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
    printf("%.3f us/step over %d steps (checksum %.17g)\n", 1e6 * elapsed / (reps * n), reps * n, sink);
    return 0;
}
"#;

/// Compiles and times the controller `name` whose `<name>_mpc.{h,c}` are in `dir`, on
/// `records` (each `[x, u_prev, r]`, at most 200); prints the object size and the per-step time.
/// `None` when gcc is missing or a step fails (the reason is printed).
pub fn time_generated_c(dir: &Path, name: &str, records: &[Vec<f64>]) -> Option<()> {
    Command::new("gcc").arg("--version").output().ok()?;
    let main = TIMING_MAIN
        .replace("@name@", name)
        .replace("@N@", &name.to_ascii_uppercase());
    std::fs::write(dir.join("timing.c"), main).ok()?;
    let (obj, exe) = (dir.join(format!("{name}_mpc.o")), dir.join("timing"));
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
        .arg(dir.join(format!("{name}_mpc.c")))
        .arg("-o")
        .arg(&obj)
        .status()
        .ok()?
        .success()
        && Command::new("gcc")
            .args(flags)
            .arg(dir.join("timing.c"))
            .arg(&obj)
            .arg("-o")
            .arg(&exe)
            .arg("-lm")
            .status()
            .ok()?
            .success();
    if !ok {
        println!("{name}: gcc failed");
        return None;
    }
    let size = Command::new("size").arg(&obj).output().ok()?;
    println!(
        "{name}: size of the -O2 object:\n{}",
        String::from_utf8_lossy(&size.stdout)
    );
    let input: String = records
        .iter()
        .map(|r| {
            r.iter()
                .map(|v| format!("{v:e}"))
                .collect::<Vec<_>>()
                .join(" ")
                + "\n"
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
