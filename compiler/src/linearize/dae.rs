//! The hand-over from the DAE stage: a [`DaeSystem`] plus inputs and outputs named by variable
//! id → a prepared [`Linearizer`] and the [`SlotLayout`] of its value vector.
//!
//! Why a separate adapter: the linearizer itself works on tapes and slots so that it can be
//! tested (and reused) without the flattener; this file is the only place that knows how the
//! DAE stage lays out `F(x', x, z, u, p, t)` (`DaeSystem::slot_layout`, one residual per flat
//! equation) and how its defaults make a Newton start.

use super::{LinearizeError, LinearizeOptions, Linearizer, LinearizerSpec, Output};
use crate::dae::DaeSystem;
use crate::expr::{ExprId, Leaf, VarId};
use crate::tape::{SlotId, SlotKind, SlotLayout, Tape};

/// An output named at the DAE level.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DaeOutput {
    /// A variable (state, algebraic or input).
    Var(VarId),
    /// An expression of the DAE's arena.
    Expr(ExprId),
}

impl Linearizer {
    /// Prepares the linearisation of `dae` for the given inputs (ASSIGNed variables) and outputs.
    /// Returns the linearizer and the layout a point must follow (see [`guess_point`]).
    pub fn for_dae(
        dae: &DaeSystem,
        inputs: &[VarId],
        outputs: &[DaeOutput],
        options: LinearizeOptions,
    ) -> Result<(Linearizer, SlotLayout), LinearizeError> {
        let layout = dae.slot_layout();
        let slot_of = |v: VarId| {
            layout
                .slot(Leaf::Var(v))
                .ok_or(LinearizeError::UnknownVariable { var: v })
        };
        let input_slots = inputs
            .iter()
            .map(|&v| slot_of(v))
            .collect::<Result<Vec<SlotId>, _>>()?;
        let mut expressions = Vec::new();
        let mut outs = Vec::with_capacity(outputs.len());
        for o in outputs {
            outs.push(match *o {
                DaeOutput::Var(v) => Output::Slot(slot_of(v)?),
                DaeOutput::Expr(e) => {
                    expressions.push(e);
                    Output::Expression(expressions.len() - 1)
                }
            });
        }
        let roots: Vec<ExprId> = dae.equations.iter().map(|e| e.residual).collect();
        let residuals = Tape::compile(&dae.arena, &roots, &layout)?;
        let output_tape = if expressions.is_empty() {
            None
        } else {
            Some(Tape::compile(&dae.arena, &expressions, &layout)?)
        };
        let linearizer = Linearizer::new(LinearizerSpec {
            residuals: &residuals,
            layout: &layout,
            inputs: &input_slots,
            outputs: &outs,
            output_tape: output_tape.as_ref(),
            options,
        })?;
        Ok((linearizer, layout))
    }
}

/// A Newton start for [`Linearizer::at`]: x' = 0, states and algebraic variables at their
/// defaults (type default, declaration or PRESET), inputs at their ASSIGNed values, parameters
/// at their values and the time `t`.
pub fn guess_point(dae: &DaeSystem, layout: &SlotLayout, t: f64) -> Vec<f64> {
    let assigned = |v: VarId| {
        dae.inputs
            .iter()
            .position(|&u| u == v)
            .map(|k| dae.input_values[k])
    };
    (0..layout.len() as u32)
        .map(|s| {
            let slot = SlotId(s);
            match (layout.kind(slot), layout.leaf(slot)) {
                (SlotKind::Derivative, _) => 0.0,
                (SlotKind::Input, Leaf::Var(v)) => assigned(v).unwrap_or(dae.var(v).default),
                (_, Leaf::Var(v)) => dae.var(v).default,
                (_, Leaf::Param(p)) => dae.params[p.0 as usize].value,
                (_, Leaf::Time) => t,
                (_, Leaf::Der(_)) => 0.0,
            }
        })
        .collect()
}
