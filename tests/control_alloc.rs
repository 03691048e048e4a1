//! No allocation in the closed loop after the first sample (issue 9): the controller bank's
//! `SampleHook::sample` (linearise, discretise, problem update, solve, record) is counted under
//! an instrumented global allocator at every sample of real CSTR runs (`examples/cstr_mpc.gpm`)
//! driven by the schedule runner, for SL-MPC and linear MPC, Euler and ZOH, condensed active set
//! and CDAL, move blocking and named LINEARISE models. What the runner does between two samples
//! (integration, the input restart, the trajectory rows) is counted separately and printed, not
//! asserted: it is the integrator's (diffsol's) business.
//!
//! One test in this file, so that no other test thread allocates while counting. The counter is
//! global; faer may allocate on worker threads, so a sample counts as allocating only when its
//! count is non-zero in each of two runs.

mod alloc_common;

use alloc_common::count_allocations;

/// A change to the example's text.
type Edit = Box<dyn Fn(String) -> String>;

/// The CSTR example's SL-MPC process with `edit` applied to its text.
fn source(edit: &dyn Fn(String) -> String) -> String {
    let p = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/cstr_mpc.gpm");
    edit(std::fs::read_to_string(p).unwrap())
}

/// Allocation counts (inside the bank's samples, between samples) of one run of `process`.
fn run(text: &str, process: &str) -> (Vec<usize>, Vec<usize>) {
    let lib = gmpc_compiler::Library::single("cstr_mpc.gpm", text);
    let compiled = gmpc_compiler::compile(&lib, Some(process)).expect("example compiles");
    // 9 s at Ts = 0.05 plus task boundaries, as the CLI's driver reserves.
    let (inside, between, samples) = count_allocations(&compiled, 200);
    assert!(samples >= 180);
    (inside, between)
}

/// Without libtest's harness (Cargo.toml): the one check of this file, on the main thread.
fn main() {
    samples_after_the_first_do_not_allocate();
    eprintln!("control_alloc.rs: samples_after_the_first_do_not_allocate ok");
}

fn samples_after_the_first_do_not_allocate() {
    let named = |s: String| {
        s.replace(
            "OPTIONS Linearisation := \"every_sample\" ;",
            "OPTIONS Linearisation := \"named\" ;  Models := \"Cold, Hot\" ;",
        )
        .replacen(
            "      ACTIVATE TempCtl\n",
            "      LINEARISE Cold INPUTS R1.Tc ; OUTPUTS R1.T ; FILE \"cold.json\" ; END\n      ACTIVATE TempCtl\n",
            1,
        )
        .replacen(
            "      CONTINUE FOR 4\n",
            "      CONTINUE FOR 4\n      LINEARISE Hot INPUTS R1.Tc ; OUTPUTS R1.T ; FILE \"hot.json\" ; END\n",
            1,
        )
    };
    let dir = tempfile::tempdir().unwrap();
    std::env::set_current_dir(dir.path()).unwrap();
    let cases: Vec<(&str, Edit, &str)> = vec![
        ("SL-MPC, active set", Box::new(|s| s), "CSTR_SLMPC"),
        ("linear MPC, active set", Box::new(|s| s), "CSTR_LMPC"),
        (
            "SL-MPC, ZOH",
            Box::new(|s: String| {
                s.replace(
                    "Solver := \"active_set\" ;",
                    "Solver := \"active_set\" ;  Discretisation := \"zoh\" ;",
                )
            }),
            "CSTR_SLMPC",
        ),
        (
            "SL-MPC, CDAL",
            Box::new(|s: String| s.replace("Solver := \"active_set\"", "Solver := \"cdal\"")),
            "CSTR_SLMPC",
        ),
        (
            "SL-MPC, CONTROL 5",
            Box::new(|s: String| s.replace("PREDICTION 20 ;", "PREDICTION 20 ;  CONTROL 5 ;")),
            "CSTR_SLMPC",
        ),
        ("named models", Box::new(named), "CSTR_SLMPC"),
    ];
    for (label, edit, process) in &cases {
        let text = source(edit.as_ref());
        let runs: Vec<_> = (0..2).map(|_| run(&text, process)).collect();
        let n = runs[0].0.len();
        assert!(runs.iter().all(|r| r.0.len() == n), "{label}: same samples");
        // Sample 1 builds the problem and the solver; from sample 2 on nothing is allocated.
        let allocating: Vec<(usize, usize)> = (1..n)
            .filter_map(|k| {
                let least = runs.iter().map(|r| r.0[k]).min().unwrap();
                (least > 0).then_some((k, least))
            })
            .collect();
        assert!(
            allocating.is_empty(),
            "{label}: samples (index, allocations) that allocate: {allocating:?}"
        );
        assert!(
            runs[0].0[0] > 0,
            "{label}: the first sample builds the buffers"
        );
        let between = &runs[0].1;
        let per_sample = between.iter().sum::<usize>() as f64 / between.len() as f64;
        eprintln!(
            "{label}: {n} samples; first sample {} allocations, later samples 0; the runner between samples (integration, input restart, rows): {per_sample:.1} allocations per sample on average",
            runs[0].0[0]
        );
    }
}
