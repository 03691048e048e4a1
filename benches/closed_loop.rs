//! Closed-loop MPC throughput on the exothermic CSTR (`examples/cstr_mpc.gpm`): whole runs of
//! the schedule with the controller bank (linearise, discretise, solve, integrate per sample),
//! SL-MPC and linear MPC, condensed active set and CDAL. Samples per second = 180 / run time.
//!
//! The controller modules live in the binary crate; they are included here by path so that the
//! bench measures exactly the code `gmpc simulate` runs.

#[allow(dead_code)]
#[path = "../src/control/bank.rs"]
mod bank;
#[allow(dead_code)]
#[path = "../src/control/config.rs"]
mod config;

use bank::ControllerBank;
use gmpc_runtime::{CompiledDae, RunSettings, SampleHook};

fn main() {
    divan::main();
}

fn source(solver: &str) -> String {
    let p = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/cstr_mpc.gpm");
    std::fs::read_to_string(p)
        .unwrap()
        .replace("Solver := \"active_set\"", solver)
}

/// One closed-loop run; returns the number of samples taken.
fn closed_loop(text: &str, process: &str) -> usize {
    let lib = gmpc_compiler::Library::single("cstr_mpc.gpm", text);
    let compiled = gmpc_compiler::compile(&lib, Some(process)).expect("example compiles");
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
    bank.controllers[0].records.len()
}

#[divan::bench(args = ["CSTR_SLMPC", "CSTR_LMPC"], sample_count = 10)]
fn cstr_active_set(bencher: divan::Bencher, process: &str) {
    let text = source("Solver := \"active_set\"");
    bencher.bench(|| closed_loop(&text, process));
}

#[divan::bench(args = ["CSTR_SLMPC"], sample_count = 5)]
fn cstr_cdal(bencher: divan::Bencher, process: &str) {
    let text = source("Solver := \"cdal\"");
    bencher.bench(|| closed_loop(&text, process));
}
