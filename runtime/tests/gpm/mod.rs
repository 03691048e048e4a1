//! The runtime tests that run `.gpm` text through the compiler share these: compile one file,
//! run its PROCESS's schedule, read a results column by name.
#![allow(dead_code)]

use gmpc_compiler::{CompiledProcess, Library, compile};
use gmpc_runtime::{CompiledDae, RunOutcome, RunSettings, run};

/// `text` compiled as the file `name` (no stdlib); panics with the diagnostics otherwise.
pub fn compiled(name: &str, text: &str) -> CompiledProcess {
    let mut lib = Library::new();
    lib.add(name.to_string(), text.to_string());
    compile(&lib, None).unwrap_or_else(|d| panic!("{name} does not compile: {d:?}"))
}

/// The schedule of `process`, run with its SOLUTIONPARAMETERS, events ignored.
pub fn simulate(process: &CompiledProcess) -> RunOutcome {
    let model = CompiledDae::new(&process.dae).expect("adapter");
    let settings = RunSettings::from_procedure(&process.procedure).expect("settings");
    run(&model, &process.procedure, &settings, &mut |_| {})
}

/// The results column `name`; panics naming the columns there are.
pub fn column(o: &RunOutcome, name: &str) -> Vec<f64> {
    o.trajectory
        .column(name)
        .unwrap_or_else(|| panic!("no column {name}: {:?}", o.trajectory.names()))
}
