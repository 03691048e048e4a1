//! No allocation in the flash SL-MPC loop after the first sample (issue 7): the controller
//! bank's `SampleHook::sample` on the flash drum (`examples/flash.gpm`, `FlashSLMPC`, the DAE
//! hoisted as `gmpc simulate` hoists it, the 112-unknown drum block in the linearizer) is
//! counted under an instrumented global allocator at every sample of a 3 s run (150 samples,
//! both set-point changes). What the runner does between two samples (integration, the input
//! restart, the trajectory rows) is asserted too, after a warm-up: one allocation per
//! integrator step, diffsol's own (its SDIRK error norm clones the error vector to multiply it
//! by the mass matrix, `sdirk.rs` of diffsol 0.19), plus the occasional growth of the row
//! buffer, a task boundary or the first re-initialisation for a new set of moved inputs
//! (`tests/control_alloc.rs` has the CSTR cases and the same split).
//!
//! One test in this file, so that no other test thread allocates while counting; a sample
//! counts as allocating only when its count is non-zero in each of two runs (faer may allocate
//! on worker threads).

mod alloc_common;

use alloc_common::count_allocations;

/// The flash example with its SL-MPC scenario cut to 3 × 1 s.
fn source() -> String {
    let p = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/flash.gpm");
    let text = std::fs::read_to_string(p).unwrap();
    let start = text.find("PROCESS FlashSLMPC").expect("FlashSLMPC");
    let end = start + text[start..].find("\nEND\n").expect("its END");
    let process = text[start..end].replace("CONTINUE FOR 100", "CONTINUE FOR 1");
    assert_eq!(process.matches("CONTINUE FOR 1\n").count(), 3, "scenario");
    format!("{}{process}{}", &text[..start], &text[end..])
}

/// Allocation counts (inside the bank's samples, between samples) of one run.
fn run(text: &str) -> (Vec<usize>, Vec<usize>) {
    let lib = gmpc_compiler::Library::single("flash.gpm", text);
    let mut compiled = gmpc_compiler::compile(&lib, Some("FlashSLMPC")).expect("compiles");
    // Hoisted as every run command does it (src/commands/compile.rs).
    let (dae, report) =
        gmpc_runtime::hoist_for_run(&compiled.dae, &compiled.structure, &compiled.procedure)
            .expect("hoists")
            .expect("hoisting is on");
    assert!(
        report.unknowns > 100,
        "the feed flash is hoisted: {report:?}"
    );
    compiled.structure = gmpc_compiler::dae::analyze(&dae).expect("analyses");
    compiled.dae = dae;
    // 3 s at Ts = 0.02 plus task boundaries, as the CLI's driver reserves.
    let (inside, between, samples) = count_allocations(&compiled, 160);
    assert_eq!(samples, 150);
    (inside, between)
}

/// Samples before the runner between samples is in its steady state.
const WARM_UP: usize = 10;

/// Without libtest's harness (Cargo.toml): the one check of this file, on the main thread.
fn main() {
    flash_slmpc_samples_after_the_first_do_not_allocate();
    eprintln!("flash_alloc.rs: flash_slmpc_samples_after_the_first_do_not_allocate ok");
}

fn flash_slmpc_samples_after_the_first_do_not_allocate() {
    let text = source();
    let runs: Vec<_> = (0..2).map(|_| run(&text)).collect();
    let n = runs[0].0.len();
    assert!(runs.iter().all(|r| r.0.len() == n), "same samples");
    let allocating: Vec<(usize, usize)> = (1..n)
        .filter_map(|k| {
            let least = runs.iter().map(|r| r.0[k]).min().unwrap();
            (least > 0).then_some((k, least))
        })
        .collect();
    assert!(
        allocating.is_empty(),
        "samples (index, allocations) that allocate: {allocating:?}"
    );
    assert!(runs[0].0[0] > 0, "the first sample builds the buffers");
    let between = &runs[0].1;
    // After the warm-up (the step size grows to the sample, the partial re-initialisations are
    // built): one step per sample and its one allocation in diffsol on most samples, a few
    // samples of two steps or a row-buffer growth, the two set-point RESETs.
    let warm = &between[WARM_UP..];
    let one = warm.iter().filter(|&&b| b <= 1).count();
    assert!(
        10 * one >= 8 * warm.len(),
        "{one} of {} samples after the warm-up allocate at most once between samples: {warm:?}",
        warm.len()
    );
    let many: Vec<(usize, usize)> = (WARM_UP..between.len())
        .filter(|&k| between[k] > 4)
        .map(|k| (k, between[k]))
        .collect();
    assert!(
        many.len() <= 2,
        "samples (index, allocations) with more than 4 allocations between them and the one before: {many:?}"
    );
    let per_sample = between.iter().sum::<usize>() as f64 / between.len() as f64;
    eprintln!(
        "flash SL-MPC: {n} samples; first sample {} allocations, later samples 0; the runner between samples (integration, input restart, rows): {per_sample:.1} allocations per sample on average (min {}, max {})",
        runs[0].0[0],
        between.iter().min().unwrap(),
        between.iter().max().unwrap()
    );
}
