//! The `--ext-ode` side of the shared benchmark harness (`/work/shared/bench/README.md`):
//! `odebench PROBLEM RTOL ATOL OUT.json [dense|sparse]` integrates one of the harness's problems
//! with the gmpc runtime and writes `{wall_s, construct_s, nsteps, nrhs, njac, nlu, y_final}`.
//! Exit code 2 for an unknown problem ("not supported").
//!
//! ```sh
//! cargo build --release -p gmpc-runtime --example odebench
//! python bench/run_all.py --parts B --ext-ode 'rust=target/release/examples/odebench {problem} {rtol} {atol} {out}'
//! ```

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Instant;

use gmpc_runtime::{InitSpec, LinearSolverKind, SimulationOptions, Simulator};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 5 {
        eprintln!("usage: odebench PROBLEM RTOL ATOL OUT.json [dense|sparse|auto]");
        std::process::exit(2);
    }
    let Some((model, y0, tf)) = common::bench_problem(&args[1]) else {
        eprintln!("unknown problem {}", args[1]);
        std::process::exit(2);
    };
    let parse = |s: &str| -> f64 {
        s.parse().unwrap_or_else(|_| {
            eprintln!("not a number: {s}");
            std::process::exit(2)
        })
    };
    let (rtol, atol) = (parse(&args[2]), parse(&args[3]));
    let linear_solver = match args.get(5).map(String::as_str) {
        Some("dense") => LinearSolverKind::Dense,
        Some("sparse") => LinearSolverKind::Sparse,
        _ => LinearSolverKind::Auto,
    };
    let options = SimulationOptions {
        rtol,
        atol,
        linear_solver,
        ..Default::default()
    };
    let nx = model.n_differential();
    let mut walls = Vec::new();
    let mut constructs = Vec::new();
    let started = Instant::now();
    let (mut stats, mut y_final) = (None, Vec::new());
    // Repeat for at least 3 runs and 1 s, at most 20 runs.
    while walls.len() < 3 || (started.elapsed().as_secs_f64() < 1.0 && walls.len() < 20) {
        let t0 = Instant::now();
        let mut sim = match Simulator::new(
            model.as_ref(),
            0.0,
            &y0,
            &[],
            &InitSpec::fixed(nx),
            None,
            options.clone(),
        ) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("{e}");
                std::process::exit(1);
            }
        };
        let t1 = Instant::now();
        if let Err(e) = sim.advance_to(tf) {
            eprintln!("{e}");
            std::process::exit(1);
        }
        walls.push(t1.elapsed().as_secs_f64());
        constructs.push((t1 - t0).as_secs_f64());
        stats = Some(sim.statistics());
        y_final = sim.state();
    }
    let s = stats.expect("at least one run");
    constructs.sort_by(f64::total_cmp);
    let out = serde_json::json!({
        "wall_s": walls,
        "construct_s": constructs[constructs.len() / 2],
        "nsteps": s.steps,
        "nrhs": s.residual_evaluations,
        "njac": s.jacobian_evaluations,
        "nlu": s.lu_factorisations,
        "y_final": y_final,
    });
    if let Err(e) = std::fs::write(&args[4], out.to_string()) {
        eprintln!("cannot write {}: {e}", args[4]);
        std::process::exit(1);
    }
}
