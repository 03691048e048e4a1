//! Closed-loop MPC throughput on the exothermic CSTR (`examples/cstr_mpc.gpm`): whole runs of
//! the schedule with the controller bank (linearise, discretise, solve, integrate per sample),
//! SL-MPC and linear MPC, condensed active set and CDAL. Samples per second = 180 / run time.
//!
//! The controller modules live in the binary crate; they are included here by path so that the
//! bench measures exactly the code `gmpc simulate` runs.

#[allow(dead_code, unused_imports)]
#[path = "../src/control/bank.rs"]
mod bank;
#[allow(dead_code, unused_imports)]
#[path = "../src/control/config.rs"]
mod config;

use bank::ControllerBank;
use gmpc_runtime::{CompiledDae, RunSettings, SampleHook};

fn main() {
    divan::main();
    // The per-sample split of one SL-MPC run (means over samples 1.., the first one builds the
    // solver and pays one-off library initialisation).
    let compiled = compile(&source("Solver := \"active_set\""), "CSTR_SLMPC");
    let bank = run_bank(&compiled);
    let recs = &bank.controllers[0].records[1..];
    let n = recs.len() as f64;
    let mean = |f: fn(&bank::SampleRecord) -> f64| 1e6 * recs.iter().map(f).sum::<f64>() / n;
    eprintln!(
        "CSTR SL-MPC per-sample split (µs): linearise {:.2}, discretise {:.2}, solve {:.2}, integrate {:.2}",
        mean(|r| r.t_linearise),
        mean(|r| r.t_discretise),
        mean(|r| r.t_solve),
        mean(|r| r.t_integrate)
    );
}

fn source(solver: &str) -> String {
    let p = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/cstr_mpc.gpm");
    std::fs::read_to_string(p)
        .unwrap()
        .replace("Solver := \"active_set\"", solver)
}

fn compile(text: &str, process: &str) -> gmpc_compiler::CompiledProcess {
    let lib = gmpc_compiler::Library::single("cstr_mpc.gpm", text);
    gmpc_compiler::compile(&lib, Some(process)).expect("example compiles")
}

/// One closed-loop run of a compiled process (controller and integrator set up inside, the
/// compilation outside); returns the number of samples taken.
fn closed_loop(compiled: &gmpc_compiler::CompiledProcess) -> usize {
    run_bank(compiled).controllers[0].records.len()
}

fn run_bank(compiled: &gmpc_compiler::CompiledProcess) -> ControllerBank {
    let settings = RunSettings::from_procedure(&compiled.procedure).unwrap();
    let model = CompiledDae::new(&compiled.dae).unwrap();
    let (configs, diags) = config::configure(&compiled.dae, &compiled.procedure.controllers);
    assert!(diags.iter().all(|d| !d.is_error()));
    let mut bank = ControllerBank::new(
        &compiled.dae,
        configs.into_iter().enumerate().collect(),
        compiled.procedure.controllers.len(),
    )
    .unwrap();
    let outcome = gmpc_runtime::run_with_hook(
        &model,
        &compiled.procedure,
        &settings,
        &mut |_| {},
        Some(&mut bank as &mut dyn SampleHook),
    );
    assert!(outcome.error.is_none());
    bank
}

#[divan::bench(args = ["CSTR_SLMPC", "CSTR_LMPC"], sample_count = 10)]
fn cstr_active_set(bencher: divan::Bencher, process: &str) {
    let compiled = compile(&source("Solver := \"active_set\""), process);
    bencher.bench(|| closed_loop(&compiled));
}

#[divan::bench(args = ["CSTR_SLMPC"], sample_count = 3)]
fn cstr_cdal(bencher: divan::Bencher, process: &str) {
    let compiled = compile(&source("Solver := \"cdal\""), process);
    bencher.bench(|| closed_loop(&compiled));
}
