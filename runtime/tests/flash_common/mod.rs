//! The flash flowsheet's FlashSLMPC plant for the runtime's integration tests
//! (`controlled_accuracy.rs`, `restart.rs`): compiled from `examples/flash.gpm`, and its
//! consistent steady state.

use gmpc_compiler::{CompiledProcess, Library, compile};
use gmpc_runtime::{CompiledDae, InitOptions, InitSpec, InitialSystem, initialise};

/// PROCESS FlashSLMPC of `examples/flash.gpm`, compiled.
pub fn flash() -> CompiledProcess {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/flash.gpm");
    let mut lib = Library::new();
    lib.add(path.to_string(), std::fs::read_to_string(path).unwrap());
    compile(&lib, Some("FlashSLMPC")).expect("compiles")
}

/// The consistent steady state of the FlashSLMPC plant and its inputs.
pub fn steady(model: &CompiledDae<'_>) -> (Vec<f64>, Vec<f64>) {
    let system = InitialSystem::new(model).unwrap();
    let mut y = model.default_guess();
    let u = model.system().input_values.clone();
    let blocks = system.blocks();
    initialise(
        &system,
        0.0,
        &mut y,
        &u,
        &InitSpec::fixed(0),
        blocks.as_deref(),
        &InitOptions::default(),
    )
    .unwrap();
    (y, u)
}
