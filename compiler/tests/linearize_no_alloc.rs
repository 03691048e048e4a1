//! `Linearizer::at` allocates nothing: after preparation, re-linearisations at several points,
//! including ones that need Newton iterations for (x', z), run under a counting global allocator.
//! This file holds a single test so no other test thread allocates while the count is taken.
//! It runs without libtest's harness (`harness = false` in Cargo.toml), on the main thread
//! with faer sequential, so neither libtest's runner thread nor rayon's idle workers can
//! allocate while the count is taken.

use std::alloc::System;

use gmpc_compiler::linearize::{LinearizeOptions, Linearizer, LinearizerSpec};
use gmpc_compiler::tape::Tape;
use stats_alloc::{INSTRUMENTED_SYSTEM, Region, StatsAlloc};

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

#[path = "models/reactor_chain.rs"]
mod reactor_chain;
use reactor_chain::reactor_chain;

fn relinearisation_does_not_allocate() {
    let (arena, residuals, layout, inputs, outputs, guess) = reactor_chain(10);
    let tape = Tape::compile(&arena, &residuals, &layout).unwrap();
    let mut lin = Linearizer::new(LinearizerSpec {
        residuals: &tape,
        layout: &layout,
        inputs: &inputs,
        outputs: &outputs,
        output_tape: None,
        options: LinearizeOptions::default(),
    })
    .unwrap();
    // Prepare the points outside the counted region: a consistent one and shifted states.
    lin.at(&guess).unwrap();
    let consistent = lin.consistent_point().to_vec();
    let states: Vec<usize> = lin.states().map(|(x, _)| x.index()).collect();
    let inputs_idx: Vec<usize> = inputs.iter().map(|u| u.index()).collect();
    // Shifted states, then pseudo-random states (±10 %) and inputs (±5 K on the coolants), so
    // that the pivot sequence of the LU can change between calls.
    let mut seed = 0x2545_F491_4F6C_DD1Du64;
    let mut uniform = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut shifted: Vec<Vec<f64>> = (1..4)
        .map(|k| {
            let mut p = consistent.clone();
            for &x in &states {
                p[x] *= 1.0 + 0.02 * f64::from(k);
            }
            p
        })
        .collect();
    for _ in 0..20 {
        let mut p = consistent.clone();
        for &x in &states {
            p[x] *= 0.9 + 0.2 * uniform();
        }
        for &u in &inputs_idx[1..] {
            p[u] += 10.0 * uniform() - 5.0;
        }
        shifted.push(p);
    }
    let mut newton = 0;
    let mut a00 = Vec::with_capacity(32);

    let region = Region::new(GLOBAL);
    for p in shifted.iter().chain([&consistent, &guess]) {
        let model = lin.at(p).unwrap();
        a00.push(model.a[(0, 0)]);
        newton += lin.newton_iterations();
    }
    let stats = region.change();
    assert_eq!(stats.allocations, 0, "{stats:?}");
    assert_eq!(stats.reallocations, 0, "{stats:?}");
    // The work was real: Newton ran at the shifted points and the models differ.
    assert!(newton >= 3, "{newton} Newton iterations");
    assert_eq!(lin.model().n_states(), 10);
    assert!(
        a00.windows(2).any(|w| (w[0] - w[1]).abs() > 1e-6),
        "{a00:?}"
    );
    assert!(a00.iter().all(|v| v.is_finite() && *v < 0.0));
}

/// Without libtest's harness: the one check of this file, on the main thread.
fn main() {
    faer::set_global_parallelism(faer::Par::Seq);
    relinearisation_does_not_allocate();
    println!("linearize_no_alloc.rs: relinearisation_does_not_allocate ok");
}
