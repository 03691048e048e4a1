//! The seam between the schedule runner and closed-loop controllers.
//!
//! Why a trait: the runner (this crate) depends only on the compiler, while a CONTROLLER needs
//! the MPC solvers and the linearizer. The binary crate implements [`SampleHook`] with both; the
//! runner only knows *when* to call it (at sample instants, at ACTIVATE/DEACTIVATE and at a RESET
//! of a controller TARGET) and applies the inputs it returns with zero-order hold.

/// A controller bank driven by the schedule runner.
pub trait SampleHook {
    /// ACTIVATE controller `index` at time `t` (its first sample is due at `t`).
    fn activate(&mut self, index: u32, t: f64) -> Result<(), String>;
    /// DEACTIVATE controller `index` at time `t`.
    fn deactivate(&mut self, index: u32, t: f64);
    /// RESET of a controller TARGET: `variable` indexes that controller's variables.
    fn set_target(&mut self, controller: u32, variable: u32, value: f64) -> Result<(), String>;
    /// The earliest due sample time of the active controllers (`None` when none is active).
    fn next_sample(&self) -> Option<f64>;
    /// A `LINEARISE` task named `task` ran at time `t` on plant variables `y` with `inputs`
    /// (after its own file was written): controllers whose models are LINEARISE results take
    /// their operating points here. The default does nothing.
    fn linearised(&mut self, task: &str, t: f64, y: &[f64], inputs: &[f64]) -> Result<(), String> {
        let _ = (task, t, y, inputs);
        Ok(())
    }
    /// Just before the sample at `t`: the rows recorded so far. They are never changed or
    /// removed later, and no sample happens before `t` any more, so a row before `t` is final
    /// with everything a hook records at its samples (a results file can be written as the run
    /// goes on). The default does nothing.
    fn recorded(&mut self, t: f64, rows: &crate::Trajectory) {
        let _ = (t, rows);
    }
    /// Sample instant `t` with plant variables `y` (`[x; x'; z]`, the simulator's layout): every
    /// controller due at `t` may change its entries of `inputs` (the move applied until its
    /// next sample).
    fn sample(&mut self, t: f64, y: &[f64], inputs: &mut [f64]) -> Result<(), String>;
}
