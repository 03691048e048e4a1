//! The flash flowsheet's steady state (examples/flash.gpm, 311 unknowns in 94 BLT blocks, rows
//! scaled from 1e-4 (molar volumes) to 1e3) from the runtime's initialisation equals an
//! independent refined solve to 1e-10 relative in every variable: full-system Newton with a
//! dense LU (nalgebra) started from the runtime's point. With an absolute residual tolerance
//! of 1e-10 the molar-volume rows passed at the PRESET guesses (8e-8 relative off).

use gmpc_compiler::{Library, compile};
use gmpc_runtime::{
    CompiledDae, InitOptions, InitSpec, InitialSystem, SemiExplicitDae, initialise,
};
use nalgebra::{DMatrix, DVector};

/// Five full Newton steps on the whole system with a dense LU, from `y`.
fn refine(sys: &dyn SemiExplicitDae, u: &[f64], y: &[f64]) -> Vec<f64> {
    let n = y.len();
    let pattern = sys.jacobian_pattern();
    let mut r = vec![0.0; n];
    let mut values = vec![0.0; pattern.len()];
    let mut z = y.to_vec();
    for _ in 0..5 {
        sys.residual(0.0, &z, u, &mut r);
        sys.jacobian_values(0.0, &z, u, &mut values);
        let mut a = DMatrix::<f64>::zeros(n, n);
        for (k, &(i, j)) in pattern.iter().enumerate() {
            a[(i, j)] += values[k];
        }
        let step = a
            .lu()
            .solve(&DVector::from_iterator(n, r.iter().map(|v| -v)))
            .expect("the steady state is regular");
        z.iter_mut().zip(step.iter()).for_each(|(zi, s)| *zi += s);
    }
    z
}

#[test]
fn the_flash_steady_state_equals_a_refined_solve_to_1e_10_relative() {
    let path = format!("{}/../examples/flash.gpm", env!("CARGO_MANIFEST_DIR"));
    let mut lib = Library::new();
    lib.add("flash.gpm", std::fs::read_to_string(&path).unwrap());
    let p = compile(&lib, Some("FlashPISteady")).expect("compiles");
    let model = CompiledDae::new(&p.dae).unwrap();
    let sys = InitialSystem::new(&model).unwrap();
    let blocks = sys.blocks().expect("BLT order");
    let u = p.dae.input_values.clone();
    let mut y = model.default_guess();
    let report = initialise(
        &sys,
        0.0,
        &mut y,
        &u,
        &InitSpec::fixed(0),
        Some(&blocks),
        &InitOptions::default(),
    )
    .unwrap();
    assert!(blocks.len() > 50, "{report:?}");
    let reference = refine(&sys, &u, &y);
    for (i, (a, b)) in y.iter().zip(&reference).enumerate() {
        // The derivative unknowns are zero; the refined solve leaves round-off there.
        assert!(
            (a - b).abs() <= 1e-10 * b.abs() + 1e-20,
            "{}: {a} vs refined {b} ({:e} relative)",
            sys.variable_name(i),
            (a - b).abs() / b.abs()
        );
    }
}
