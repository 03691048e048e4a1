//! Shared by the closed-loop allocation tests (`control_alloc.rs`: the CSTR cases,
//! `flash_alloc.rs`: the flash SL-MPC): the controller bank compiled into the test crate, the
//! instrumented global allocator and a `SampleHook` that delegates to the bank and counts
//! allocations inside each sample and between two samples, and the run that counts. The
//! allocator's counts are global, so each including file is a test without libtest's harness
//! (`harness = false` in Cargo.toml): its one check runs on the main thread and no other thread
//! (the harness's reporting, the included bank modules' unit tests) allocates while it counts.

#[allow(dead_code, unused_imports)]
#[path = "../../src/control/bank.rs"]
pub mod bank;
#[allow(dead_code, unused_imports)]
#[path = "../../src/control/config.rs"]
pub mod config;

pub use bank::ControllerBank;
use gmpc_runtime::SampleHook;
use stats_alloc::{INSTRUMENTED_SYSTEM, Region, StatsAlloc};
use std::alloc::System;

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

/// Delegates to the bank and counts allocations inside and between its samples.
pub struct Counting<'b> {
    pub bank: &'b mut ControllerBank,
    /// Allocations inside each sample.
    pub inside: Vec<usize>,
    /// Allocations between two samples (the runner).
    pub between: Vec<usize>,
    pub since_sample: Option<Region<'static, System>>,
}

fn count(r: &Region<'static, System>) -> usize {
    let s = r.change();
    s.allocations + s.reallocations
}

impl SampleHook for Counting<'_> {
    fn activate(&mut self, index: u32, t: f64) -> Result<(), String> {
        self.bank.activate(index, t)
    }
    fn deactivate(&mut self, index: u32, t: f64) {
        self.bank.deactivate(index, t);
    }
    fn set_target(&mut self, controller: u32, variable: u32, value: f64) -> Result<(), String> {
        self.bank.set_target(controller, variable, value)
    }
    fn next_sample(&self) -> Option<f64> {
        self.bank.next_sample()
    }
    fn linearised(&mut self, task: &str, t: f64, y: &[f64], u: &[f64]) -> Result<(), String> {
        self.bank.linearised(task, t, y, u)
    }
    fn sample(&mut self, t: f64, y: &[f64], inputs: &mut [f64]) -> Result<(), String> {
        if let Some(r) = self.since_sample.take() {
            self.between.push(count(&r));
        }
        let region = Region::new(GLOBAL);
        let result = self.bank.sample(t, y, inputs);
        self.inside.push(count(&region));
        self.since_sample = Some(Region::new(GLOBAL));
        result
    }
}

/// Runs `compiled` with its controller bank under a [`Counting`] hook, the bank reserving
/// `reserve_samples` samples as the CLI's driver does: the allocation counts inside each sample
/// and between two samples, and the number of samples the first controller recorded.
pub fn count_allocations(
    compiled: &gmpc_compiler::CompiledProcess,
    reserve_samples: usize,
) -> (Vec<usize>, Vec<usize>, usize) {
    let settings = gmpc_runtime::RunSettings::from_procedure(&compiled.procedure).unwrap();
    let model = gmpc_runtime::CompiledDae::new(&compiled.dae).unwrap();
    let (configs, diags) = config::configure(&compiled.dae, &compiled.procedure.controllers);
    assert!(diags.iter().all(|d| !d.is_error()), "{diags:?}");
    let mut bank = ControllerBank::new(
        &compiled.dae,
        configs.into_iter().enumerate().collect(),
        compiled.procedure.controllers.len(),
    )
    .unwrap();
    bank.reserve_samples(reserve_samples);
    let mut hook = Counting {
        bank: &mut bank,
        inside: Vec::with_capacity(1000),
        between: Vec::with_capacity(1000),
        since_sample: None,
    };
    let outcome = gmpc_runtime::run_with_hook(
        &model,
        &compiled.procedure,
        &settings,
        &mut |_| {},
        Some(&mut hook as &mut dyn SampleHook),
    );
    assert!(outcome.error.is_none(), "{:?}", outcome.error);
    let (inside, between) = (hook.inside, hook.between);
    (inside, between, bank.controllers[0].records.len())
}
