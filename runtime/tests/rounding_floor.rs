//! The bounded Newton at the rounding floor: at tight tolerances the re-initialisation of the
//! flash plant after a controller move (RelTol 1e-10, AbsTol 1e-12; the Newton's own atol
//! 1e-15) cannot meet its step test — the drum's `dN/dt` (~1e-5 mol/s) is fixed by enthalpy
//! rows of ~1e4 J/mol that round to 1.8e-12, so its step stays at ~5e-13 — and before the
//! rounding-floor test (`init.rs`, "The rounding floor") it ran into its iteration limit (E401
//! at t = 60.18 of the SL-MPC run). The state is that run's, stored bit for bit in
//! `data/flash_floor_state.txt`. Reference: the same solve with an absolute tolerance above the
//! floor (1e-9), which the step test can meet.

use gmpc_compiler::{Library, compile};
use gmpc_runtime::{
    CompiledDae, InitOptions, InitSpec, SemiExplicitDae, hoist_for_run, initialise,
};

/// `(t, y, u_old, u)` of `data/flash_floor_state.txt`.
fn stalled_state() -> (f64, Vec<f64>, Vec<f64>, Vec<f64>) {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/flash_floor_state.txt"
    );
    let text = std::fs::read_to_string(path).unwrap();
    let (mut t, mut y, mut u_old, mut u) = (f64::NAN, vec![], vec![], vec![]);
    for line in text.lines().filter(|l| !l.starts_with('#')) {
        let (key, bits) = line.split_once(' ').unwrap();
        let v = f64::from_bits(u64::from_str_radix(bits, 16).unwrap());
        match key {
            "t" => t = v,
            "y" => y.push(v),
            "u_old" => u_old.push(v),
            "u" => u.push(v),
            _ => panic!("unknown key {key}"),
        }
    }
    (t, y, u_old, u)
}

#[test]
fn bounded_newton_stops_at_the_rounding_floor_of_the_flash_enthalpy_rows() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/flash.gpm");
    let mut lib = Library::new();
    lib.add(path.to_string(), std::fs::read_to_string(path).unwrap());
    let p = compile(&lib, Some("FlashSLMPC")).expect("compiles");
    // The DAE the run integrates: the feed's parameter-only blocks fixed.
    let hoisted = hoist_for_run(&p.dae, &p.structure, &p.procedure).unwrap();
    let model = CompiledDae::new(hoisted.as_ref().map_or(&p.dae, |(d, _)| d)).unwrap();
    let (t, y0, u_old, u) = stalled_state();
    let nx = model.n_differential();
    assert_eq!(
        y0.len(),
        nx + model.n_algebraic(),
        "the stored state fits the model"
    );
    assert_eq!(u.len(), model.n_inputs());
    assert_ne!(u, u_old, "a move");
    let solve = |atol: f64| {
        let mut y = y0.clone();
        let options = InitOptions {
            atol,
            ..InitOptions::default()
        };
        let spec = InitSpec::fixed(nx);
        let report = initialise(&model, t, &mut y, &u, &spec, None, &options)
            .unwrap_or_else(|e| panic!("atol {atol:e}: {e}"));
        (y, report)
    };
    let (tight, report) = solve(InitOptions::default().atol);
    let (reference, _) = solve(1e-9);
    assert_eq!(&tight[..nx], &y0[..nx], "the states are held");
    assert!(
        report.iterations <= 8,
        "stops at the floor instead of iterating on: {} iterations",
        report.iterations
    );
    // Both solutions within their tolerances (1e-10 relative; 1e-15 resp. 1e-9 absolute) of
    // the exact one, so within the looser of them of each other.
    for j in nx..tight.len() {
        let d = (tight[j] - reference[j]).abs();
        let allowed = 2.0 * (1e-10 * reference[j].abs() + 1e-9);
        assert!(
            d <= allowed,
            "{}: {:e} vs reference {:e}",
            model.variable_name(j),
            tight[j],
            reference[j]
        );
    }
    // The accepted point is consistent to the rounding of each row's terms.
    let mut r = vec![0.0; tight.len()];
    model.residual(t, &tight, &u, &mut r);
    let pattern = model.jacobian_pattern();
    let mut jac = vec![0.0; pattern.len()];
    model.jacobian_values(t, &tight, &u, &mut jac);
    let mut size = vec![0.0; tight.len()];
    for (&(i, j), v) in pattern.iter().zip(&jac) {
        size[i] += v.abs() * tight[j].abs();
    }
    for i in nx..tight.len() {
        assert!(
            r[i].abs() <= 64.0 * f64::EPSILON * size[i],
            "{}: residual {:e}, terms {:e}",
            model.equation_name(i),
            r[i],
            size[i]
        );
    }
}
