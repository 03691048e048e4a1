//! The compiled-DAE adapter evaluates residuals and Jacobians without allocating, for the model
//! equations and for the initial system (counting global allocator; one test in this file so
//! no other test thread allocates while the count is taken).
//! It runs without libtest's harness (`harness = false` in Cargo.toml), on the main thread
//! with faer sequential, so neither libtest's runner thread nor rayon's idle workers can
//! allocate while the count is taken.

use std::alloc::System;

use gmpc_compiler::{Library, compile};
use gmpc_runtime::{CompiledDae, InitialSystem, SemiExplicitDae};
use stats_alloc::{INSTRUMENTED_SYSTEM, Region, StatsAlloc};

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

fn evaluate_many(dae: &dyn SemiExplicitDae, y: &[f64], u: &[f64], r: &mut [f64], j: &mut [f64]) {
    for k in 0..100 {
        let t = f64::from(k) * 0.01;
        dae.residual(t, y, u, r);
        dae.jacobian_values(t, y, u, j);
    }
}

fn residuals_and_jacobians_do_not_allocate() {
    for case in ["cstr_open_loop.gpm", "robertson.gpm"] {
        let path = format!("{}/../tests/cases/{case}", env!("CARGO_MANIFEST_DIR"));
        let mut lib = Library::new();
        lib.add(case.to_string(), std::fs::read_to_string(&path).unwrap());
        let p = compile(&lib, None).expect("compiles");
        let model = CompiledDae::new(&p.dae).unwrap();
        let init = InitialSystem::new(&model).unwrap();
        let u = p.dae.input_values.clone();
        for dae in [&model as &dyn SemiExplicitDae, &init] {
            let n = dae.n_differential() + dae.n_algebraic();
            let y: Vec<f64> = (0..n).map(|i| 0.3 + 0.1 * i as f64).collect();
            let mut r = vec![0.0; n];
            let mut j = vec![0.0; dae.jacobian_pattern().len()];
            let region = Region::new(GLOBAL);
            evaluate_many(dae, &y, &u, &mut r, &mut j);
            let stats = region.change();
            assert_eq!(stats.allocations, 0, "{case}: {stats:?}");
            assert_eq!(stats.reallocations, 0, "{case}: {stats:?}");
            assert!(r.iter().all(|v| v.is_finite()), "{case}: {r:?}");
        }
    }
}

/// Without libtest's harness: the one check of this file, on the main thread.
fn main() {
    faer::set_global_parallelism(faer::Par::Seq);
    residuals_and_jacobians_do_not_allocate();
    println!("compiled_no_alloc.rs: residuals_and_jacobians_do_not_allocate ok");
}
