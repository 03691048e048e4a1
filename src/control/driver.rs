//! The glue `gmpc simulate` calls for a PROCESS with CONTROLLERs: configure and prepare the
//! bank before the run, then add the controller columns, print the metrics table (and the `-v`
//! time split, `-vv` per sample), write `--metrics` and warn about solves that hit their
//! iteration limit and about a first design whose Euler discretisation mis-predicts the plant
//! (`bank::euler_check`).

use super::bank::ControllerBank;
use super::config;
use super::report;
use crate::commands::simulate::SimulateArgs;
use gmpc_compiler::CompiledProcess;
use gmpc_compiler::flat::FlatTask;
use gmpc_lang::Diagnostic;
use gmpc_mpc::SolveStatus;
use gmpc_runtime::RunOutcome;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// The bank for `compiled`'s controllers (`None` without any), or the diagnostics that stop
/// the run. Warnings are printed by the caller's renderer with the errors.
pub fn prepare(
    compiled: &CompiledProcess,
    args: &SimulateArgs,
) -> Result<Option<ControllerBank>, Vec<Diagnostic>> {
    let flat = &compiled.procedure.controllers;
    if flat.is_empty() {
        return Ok(None);
    }
    let (configs, mut diags) = config::configure(&compiled.dae, flat);
    let schedule = compiled.procedure.schedule.as_ref();
    diags.extend(config::check_models(&configs, schedule));
    if diags.iter().any(Diagnostic::is_error) || configs.len() != flat.len() {
        return Err(diags);
    }
    if let Some(d) = too_many_samples(compiled) {
        return Err(vec![d]);
    }
    if !diags.is_empty() {
        for d in &diags {
            eprintln!("warning[{}]: {}", d.code.0, d.message);
        }
    }
    let indexed = configs.into_iter().enumerate().collect();
    let mut bank = ControllerBank::new(&compiled.dae, indexed, flat.len()).map_err(|m| {
        vec![Diagnostic::error(
            config::BAD_CONTROLLER,
            compiled.dae.span,
            m,
        )]
    })?;
    let shortest = bank
        .controllers
        .iter()
        .map(|c| c.config.sample)
        .fold(f64::INFINITY, f64::min);
    bank.reserve_samples(expected_samples(schedule, shortest));
    if let Some(k) = args.dump_qp {
        bank.dump_qp(k, PathBuf::from("."));
    }
    Ok(Some(bank))
}

/// An `E410` for the first controller whose SAMPLE makes more than
/// [`gmpc_runtime::MAX_RUN_ROWS`] samples over the schedule's planned end: `SAMPLE 1E-300` ran
/// for ever, one QP per sample, instead of being refused.
fn too_many_samples(compiled: &CompiledProcess) -> Option<Diagnostic> {
    let settings = gmpc_runtime::RunSettings::from_procedure(&compiled.procedure).ok()?;
    let end = gmpc_runtime::planned_end(&compiled.procedure, &settings);
    let until = if end < 1e7 {
        format!("{end}")
    } else {
        format!("{end:e}")
    };
    compiled.procedure.controllers.iter().find_map(|c| {
        let samples = end / c.sample?;
        (samples > gmpc_runtime::MAX_RUN_ROWS).then(|| {
            Diagnostic::error(
                config::BAD_CONTROLLER,
                c.span,
                format!(
                    "CONTROLLER {}: SAMPLE {:e} makes {samples:.3e} samples up to t = {until}, more \
                     than the {:.0e} a run takes",
                    c.name,
                    c.sample.unwrap_or(f64::NAN),
                    gmpc_runtime::MAX_RUN_ROWS
                ),
            )
            .with_hint("raise SAMPLE (the interval between two moves, in seconds)")
        })
    })
}

/// Records to reserve per controller: the schedule's integration time (CONTINUE FOR durations;
/// a controller cannot be active during CONTINUE UNTIL) over the sample time, plus one per task
/// for the sample at a task boundary, capped at 2²⁰ (longer runs grow the records
/// geometrically).
fn expected_samples(schedule: Option<&FlatTask>, ts: f64) -> usize {
    fn walk(t: &FlatTask, time: &mut f64, tasks: &mut usize) {
        *tasks += 1;
        match t {
            FlatTask::Sequence(ts) => ts.iter().for_each(|t| walk(t, time, tasks)),
            FlatTask::ContinueFor(d, _) if d.is_finite() && *d > 0.0 => *time += d,
            _ => {}
        }
    }
    let (mut time, mut tasks) = (0.0, 0);
    if let Some(t) = schedule {
        walk(t, &mut time, &mut tasks);
    }
    let samples = (time / ts).ceil();
    if samples.is_finite() {
        (samples as usize).saturating_add(tasks + 1).min(1 << 20)
    } else {
        0
    }
}

/// What [`finish`] did.
pub struct Finished {
    /// The `--metrics` file could not be written.
    pub metrics_unwritten: bool,
    /// Time taken to add the controller columns to the trajectory (widening it in place).
    pub columns: Duration,
}

/// After the run: controller columns, metrics table, `--metrics` file, `-v` split, and the
/// iteration-limit warning.
pub fn finish(bank: &ControllerBank, outcome: &mut RunOutcome, args: &SimulateArgs) -> Finished {
    let ctrls = &bank.controllers;
    let started = Instant::now();
    report::add_controller_columns(&mut outcome.trajectory, ctrls);
    let columns = started.elapsed();
    if args.verbose > 1 {
        eprint!("{}", report::time_split_per_sample(ctrls));
    }
    if args.verbose > 0 {
        eprint!("{}", report::time_split(ctrls));
    }
    for w in ctrls
        .iter()
        .filter_map(|c| c.discretisation_warning.as_ref())
    {
        eprintln!("warning: {w}");
    }
    eprint!("{}", report::metrics_table(ctrls));
    for c in ctrls {
        let limit = c
            .records
            .iter()
            .filter(|r| r.status == SolveStatus::MaxIterations)
            .count();
        if limit > 0 {
            eprintln!(
                "warning: CONTROLLER {}: {limit} of {} QPs hit the iteration limit (the best iterate was applied)",
                c.config.name,
                c.records.len()
            );
        }
        let bad = c
            .records
            .iter()
            .filter(|r| {
                matches!(
                    r.status,
                    SolveStatus::Infeasible | SolveStatus::NumericalError
                )
            })
            .count();
        if bad > 0 {
            eprintln!(
                "warning: CONTROLLER {}: {bad} of {} QPs were infeasible or failed numerically (status column)",
                c.config.name,
                c.records.len()
            );
        }
    }
    if let Some(path) = &args.metrics {
        let text = serde_json::to_string_pretty(&report::metrics_json(ctrls))
            .unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"));
        if let Err(e) = gmpc_runtime::write_atomic(path, text.as_bytes()) {
            eprintln!("error: {e}");
            return Finished {
                metrics_unwritten: true,
                columns,
            };
        }
    }
    Finished {
        metrics_unwritten: false,
        columns,
    }
}
