//! Parameter-only equations solved once, before the run, and fixed in the DAE that is
//! integrated (the compiler's [`gmpc_compiler::dae::hoist`] finds them and rewrites the DAE).
//!
//! Why: their values never change during a run, yet without this every integrator step,
//! re-initialisation and linearisation evaluates, differentiates and factorises them (the feed
//! flash of the flash flowsheet is 120 of its 283 unknowns). Solving them costs one
//! initialisation of a smaller system, once.
//!
//! How: the parameter-only blocks as a square system of their own
//! ([`DaeSystem::parameter_subsystem`]) solved by the runtime's initialisation ([`initialise`]:
//! the same damped, bounded block Newton, in the same BLT order, from the same DEFAULT/PRESET
//! guesses and with the same [`InitOptions`] as the run's initialisation), so the values are
//! those the full initial system would reach and a failure is the same initialisation error
//! (block, unknowns, worst equations, hint). Then [`DaeSystem::with_fixed`].
//!
//! `SOLUTIONPARAMETERS HoistParameterEquations := FALSE` turns it off (default `TRUE`;
//! [`hoisting_enabled`]).

use gmpc_compiler::dae::{self, Analysis, DaeSystem, FixedUnknown, ParameterBlocks};
use gmpc_compiler::flat::{Procedure, SolutionValue};

use crate::SimError;
use crate::compiled::{CompiledDae, InitialSystem};
use crate::init::{InitOptions, InitSpec, initialise};
use crate::schedule::{RunError, RunSettings};

/// The SOLUTIONPARAMETERS key of the switch.
pub const HOIST_KEY: &str = "HoistParameterEquations";

/// What [`hoist_parameter_blocks`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct HoistReport {
    /// Parameter-only blocks solved.
    pub blocks: usize,
    /// Unknowns fixed at their values (as many equations became `z − c`).
    pub unknowns: usize,
    /// Newton iterations of the solve, summed over the blocks.
    pub iterations: usize,
    /// Residual evaluations of the solve (line-search trials included).
    pub residual_evaluations: usize,
}

/// Whether SOLUTIONPARAMETERS leave hoisting on: `HoistParameterEquations` is `TRUE` (1,
/// the default) or `FALSE` (0).
///
/// # Errors
/// [`RunError::Settings`] for any other value.
pub fn hoisting_enabled(procedure: &Procedure) -> Result<bool, RunError> {
    let mut enabled = true;
    for p in procedure
        .solution_parameters
        .iter()
        .filter(|p| p.key == HOIST_KEY)
    {
        enabled = match p.value {
            SolutionValue::Number(1.0) => true,
            SolutionValue::Number(0.0) => false,
            _ => {
                return Err(RunError::Settings {
                    message: format!("SOLUTIONPARAMETERS {HOIST_KEY}: expected TRUE or FALSE"),
                    span: p.span,
                });
            }
        };
    }
    Ok(enabled)
}

/// Solve the parameter-only blocks of `dae` (structure `analysis`) with the initialisation
/// `options` and return the DAE with them fixed ([`DaeSystem::with_fixed`]) and what was done.
/// Without parameter-only blocks the DAE is returned unchanged.
///
/// # Errors
/// [`SimError::Init`] when the Newton solve of a block fails (naming its block, unknowns and
/// worst equations); [`SimError::InvalidModel`] when the subsystem cannot be compiled.
pub fn hoist_parameter_blocks(
    dae: &DaeSystem,
    analysis: &Analysis,
    options: &InitOptions,
) -> Result<(DaeSystem, HoistReport), SimError> {
    let blocks = dae::parameter_blocks(dae, analysis);
    let mut report = HoistReport {
        blocks: blocks.blocks.len(),
        unknowns: blocks.n_unknowns(),
        iterations: 0,
        residual_evaluations: 0,
    };
    if blocks.is_empty() {
        return Ok((dae.clone(), report));
    }
    let sub = dae.parameter_subsystem(&blocks);
    let values = solve_subsystem(&sub, options, &mut report)?;
    let fixed = fixed_unknowns(&blocks, &sub, &values);
    let hoisted = dae.with_fixed(&fixed).map_err(|e| SimError::InvalidModel {
        message: format!("cannot fix the parameter-only unknowns: {e}"),
    })?;
    Ok((hoisted, report))
}

/// [`hoist_parameter_blocks`] as a run would do it: the switch and the initialisation options
/// from `procedure`'s SOLUTIONPARAMETERS; `None` when `HoistParameterEquations := FALSE`.
///
/// # Errors
/// [`RunError::Settings`] for an invalid SOLUTIONPARAMETERS value; a failed solve as the run's
/// initialisation failure ([`RunError::Simulation`] without a task).
pub fn hoist_for_run(
    dae: &DaeSystem,
    analysis: &Analysis,
    procedure: &Procedure,
) -> Result<Option<(DaeSystem, HoistReport)>, RunError> {
    if !hoisting_enabled(procedure)? {
        return Ok(None);
    }
    let settings = RunSettings::from_procedure(procedure)?;
    hoist_parameter_blocks(dae, analysis, &settings.simulation.init)
        .map(Some)
        .map_err(|error| RunError::Simulation {
            error: Box::new(error),
            task: None,
        })
}

/// The values of the subsystem's unknowns (its algebraics, ascending), solved as the run's
/// initialisation solves its initial system.
fn solve_subsystem(
    sub: &DaeSystem,
    options: &InitOptions,
    report: &mut HoistReport,
) -> Result<Vec<f64>, SimError> {
    let model = CompiledDae::new(sub)?;
    let system = InitialSystem::new(&model)?;
    let blt = system.blocks();
    let mut y = model.default_guess();
    let init = initialise(
        &system,
        0.0,
        &mut y,
        &sub.input_values,
        &InitSpec::fixed(0),
        blt.as_deref(),
        options,
    )?;
    report.iterations = init.iterations;
    report.residual_evaluations = init.residual_evaluations;
    Ok(y)
}

/// Pairs each hoisted equation with its unknown's value (`values` parallel to
/// `sub.algebraics`, which holds every hoisted unknown once, ascending).
fn fixed_unknowns(blocks: &ParameterBlocks, sub: &DaeSystem, values: &[f64]) -> Vec<FixedUnknown> {
    blocks
        .pairs()
        .map(|(equation, var)| {
            let i = sub
                .algebraics
                .binary_search(&var)
                .expect("invariant: the subsystem's unknowns are the hoisted ones");
            FixedUnknown {
                equation,
                var,
                value: values[i],
            }
        })
        .collect()
}
