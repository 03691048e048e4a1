//! The flash flowsheet of `examples/flash.gpm` (PROCESS `FlashSLMPC`, as compiled, without the
//! hoisting of parameter-only equations the CLI applies) and the runtime's STEADY_STATE point of
//! it: shared by the block-LU test and the tape and linearizer benches (`#[path]` includes).

use gmpc_compiler::dae::DaeSystem;
use gmpc_compiler::expr::Leaf;
use gmpc_compiler::linearize::guess_point;
use gmpc_compiler::tape::SlotLayout;
use gmpc_compiler::{Library, compile};

/// The compiled flash DAE (the stdlib files it USEs are embedded in the library).
pub fn flash_dae() -> DaeSystem {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/flash.gpm");
    let library = Library::single(
        "flash.gpm",
        std::fs::read_to_string(path).expect("flash.gpm"),
    );
    compile(&library, Some("FlashSLMPC"))
        .unwrap_or_else(|d| panic!("flash.gpm does not compile: {d:?}"))
        .dae
}

/// The runtime's consistent STEADY_STATE initialisation of `dae` as a point of `layout`:
/// x, x' and z from the runtime's `y = [x; x'; z]`; inputs, parameters and time from the guess.
pub fn steady_point(dae: &DaeSystem, layout: &SlotLayout) -> Vec<f64> {
    use gmpc_runtime::{CompiledDae, InitSpec, InitialSystem, initialise};
    let model = CompiledDae::new(dae).expect("the flash compiles for the runtime");
    let system = InitialSystem::new(&model).expect("initial system");
    let blocks = system.blocks();
    let mut y = model.default_guess();
    let u = model.system().input_values.clone();
    initialise(
        &system,
        0.0,
        &mut y,
        &u,
        &InitSpec::fixed(0),
        blocks.as_deref(),
        &Default::default(),
    )
    .expect("steady state");
    let mut point = guess_point(dae, layout, 0.0);
    let y_vars = dae.states.iter().map(|&x| Leaf::Var(x));
    let y_ders = dae.states.iter().map(|&x| Leaf::Der(x));
    let y_algs = dae.algebraics.iter().map(|&z| Leaf::Var(z));
    for (leaf, &v) in y_vars.chain(y_ders).chain(y_algs).zip(&y) {
        point[layout.slot(leaf).expect("y leaf has a slot").index()] = v;
    }
    point
}
