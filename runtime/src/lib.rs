//! gmpc-runtime: runs a compiled DAE — consistent initialisation, integration with diffsol
//! (semi-explicit index-1 form with a singular mass matrix), and results.
//!
//! The compiler hands over a [`SemiExplicitDae`] (residuals, a fixed Jacobian pattern with
//! values refilled in place, bounds, names). [`initialise`] makes a state consistent,
//! [`Simulator`] integrates it — stopping exactly at given times, taking discontinuous input
//! changes and re-initialising the algebraic variables (the schedule / MPC pattern) — and
//! records a [`Trajectory`] that survives a failure. diffsol's generics stay inside this crate.

mod banded;
mod compiled;
mod dae;
mod equations;
mod error;
mod events;
mod hoist;
mod hook;
mod init;
mod interrupt;
pub mod linearise;
mod linsolve;
mod schedule;
mod simulate;
mod trajectory;
mod transitions;

pub use compiled::{CompiledDae, InitialSystem};
pub use dae::SemiExplicitDae;
pub use error::{BoundNotes, InitError, InitFailure, SimError};
pub use hoist::{HOIST_KEY, HoistReport, hoist_for_run, hoist_parameter_blocks, hoisting_enabled};
pub use hook::SampleHook;
pub use init::{BltBlock, InitOptions, InitReport, InitSpec, StateInit, initialise};
pub use interrupt::Interrupt;
pub use schedule::{
    DEFAULT_END_TIME, DEFAULT_REPORTS_PER_END_TIME, MAX_RUN_ROWS, RunError, RunEvent, RunOutcome,
    RunSettings, planned_end, run, run_with_hook,
};
pub use simulate::{
    AcceptedStep, LinearSolverKind, Method, SimulationOptions, Simulator, Statistics,
};
pub use trajectory::{
    CsvFinish, CsvStream, Trajectory, TrajectoryView, discard_unfinished_files, write_atomic,
};
