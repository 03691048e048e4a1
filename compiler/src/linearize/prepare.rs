//! The structural half of [`Linearizer::new`](super::Linearizer::new): slot roles, checks of
//! the chosen inputs and outputs, the matching of `J = [F_x' F_z]` with its diagnosis when it
//! fails (structurally singular, or a realisation that needs `u̇`), and the reachability that
//! selects the states and finds the feedthrough.
//!
//! Why apart from `mod.rs`: everything here runs once, allocates freely and only looks at
//! sparsity patterns; the numeric, allocation-free half (`at`) stays in `mod.rs`.

use super::reach::{SlotDigraph, select_states};
use super::{LinearizeError, Output, StateSelection, StateSubset};
use crate::ad::SparsityPattern;
use crate::expr::Leaf;
use crate::structure::{DmDecomposition, DmPart, EqIdx, Incidence, Matching, VarIdx};
use crate::tape::{SlotId, SlotKind, SlotLayout, Tape};

/// The role of every slot in the linearisation.
pub(super) struct Roles {
    /// State slots in slot order.
    pub states: Vec<SlotId>,
    /// The derivative slot of each state.
    pub derivatives: Vec<SlotId>,
    /// w = derivatives then algebraic slots.
    pub unknowns: Vec<SlotId>,
    /// Slot → position in `unknowns` (u32::MAX if not an unknown).
    pub unknown_pos: Vec<u32>,
}

impl Roles {
    pub fn of(layout: &SlotLayout) -> Result<Self, LinearizeError> {
        let (states, derivatives) = pair_states(layout)?;
        let algebraic = layout.slots_of_kind(&[SlotKind::Algebraic]);
        let unknowns: Vec<SlotId> = derivatives.iter().chain(&algebraic).copied().collect();
        let mut unknown_pos = vec![u32::MAX; layout.len()];
        for (k, s) in unknowns.iter().enumerate() {
            unknown_pos[s.index()] = k as u32;
        }
        Ok(Roles {
            states,
            derivatives,
            unknowns,
            unknown_pos,
        })
    }
}

/// Matches J = [F_x' F_z] (diagnosing a structurally singular one), builds the slot digraph and
/// selects the states; rejects outputs that no state reaches.
pub(super) fn reachable_subset(
    residuals: &Tape,
    output_tape: Option<&Tape>,
    layout: &SlotLayout,
    roles: &Roles,
    inputs: &[SlotId],
    outputs: &[Output],
    selection: StateSelection,
) -> Result<(StateSubset, Vec<(usize, usize)>), LinearizeError> {
    let Roles {
        states,
        derivatives,
        unknowns,
        unknown_pos,
    } = roles;
    let all_slots: Vec<SlotId> = (0..layout.len() as u32).map(SlotId).collect();
    let full = SparsityPattern::of_tape(residuals, &all_slots);
    let rows_w = (0..full.n_rows()).map(|e| {
        full.row(e)
            .iter()
            .filter(|&&s| unknown_pos[s as usize] != u32::MAX)
            .map(|&s| VarIdx::new(unknown_pos[s as usize]))
            .collect::<Vec<_>>()
    });
    let graph = Incidence::from_equations(unknowns.len(), rows_w).map_err(|_| {
        LinearizeError::NotSquare {
            equations: residuals.n_outputs(),
            unknowns: unknowns.len(),
        }
    })?;
    let matching = Matching::maximum(&graph);
    if !matching.is_perfect() {
        return Err(diagnose_singular_structure(
            layout, &full, &graph, &matching, unknowns,
        ));
    }
    let matched_rows = || {
        (0..full.n_rows()).filter_map(|e| {
            let m = matching.var_of(EqIdx::from_usize(e))?;
            Some((
                unknowns[m.index()],
                full.row(e).iter().map(|&s| SlotId(s)).collect(),
            ))
        })
    };
    let digraph = SlotDigraph::new(
        layout.len(),
        matched_rows(),
        derivatives.iter().copied().zip(states.iter().copied()),
    );
    // Without integration edges: the paths that act within one instant (feedthrough, D).
    let algebraic_paths = SlotDigraph::new(layout.len(), matched_rows(), std::iter::empty());
    let output_pattern = output_tape.map(|t| SparsityPattern::of_tape(t, &all_slots));
    let seeds_of = |o: &Output| -> Vec<SlotId> {
        match *o {
            Output::Slot(s) => vec![s],
            Output::Expression(r) => output_pattern
                .as_ref()
                .map(|p| p.row(r).iter().map(|&s| SlotId(s)).collect())
                .unwrap_or_default(),
        }
    };
    for (k, o) in outputs.iter().enumerate() {
        let reach = digraph.backward(seeds_of(o));
        if !states.iter().any(|x| reach[x.index()]) {
            return Err(LinearizeError::OutputWithoutState { output: k });
        }
    }
    let moved = digraph.forward(inputs.iter().copied());
    let seen = digraph.backward(outputs.iter().flat_map(seeds_of));
    let mut feedthrough = Vec::new();
    for (j, &u) in inputs.iter().enumerate() {
        let instant = algebraic_paths.forward([u]);
        for (k, o) in outputs.iter().enumerate() {
            if seeds_of(o).iter().any(|s| instant[s.index()]) {
                feedthrough.push((j, k));
            }
        }
    }
    Ok((select_states(states, &moved, &seen, selection), feedthrough))
}

/// The states in slot order with their derivative slots; errors for unpaired slots and for
/// derivatives of inputs.
fn pair_states(layout: &SlotLayout) -> Result<(Vec<SlotId>, Vec<SlotId>), LinearizeError> {
    let mut states = Vec::new();
    let mut derivatives = Vec::new();
    for s in layout.slots_of_kind(&[SlotKind::Derivative]) {
        let Leaf::Der(v) = layout.leaf(s) else {
            return Err(LinearizeError::UnpairedSlot {
                slot: s,
                kind: SlotKind::Derivative,
            });
        };
        match layout.slot(Leaf::Var(v)).map(|x| (x, layout.kind(x))) {
            Some((x, SlotKind::Input)) => {
                return Err(LinearizeError::InputDerivativeNeeded {
                    input: x,
                    equation: None,
                });
            }
            Some((_, SlotKind::State)) => {}
            _ => {
                return Err(LinearizeError::UnpairedSlot {
                    slot: s,
                    kind: SlotKind::Derivative,
                });
            }
        }
    }
    for x in layout.slots_of_kind(&[SlotKind::State]) {
        let d = match layout.leaf(x) {
            Leaf::Var(v) => layout.slot(Leaf::Der(v)),
            _ => None,
        };
        match d {
            Some(d) if layout.kind(d) == SlotKind::Derivative => {
                states.push(x);
                derivatives.push(d);
            }
            _ => {
                return Err(LinearizeError::UnpairedSlot {
                    slot: x,
                    kind: SlotKind::State,
                });
            }
        }
    }
    Ok((states, derivatives))
}

fn check_slot(layout: &SlotLayout, slot: SlotId) -> Result<SlotKind, LinearizeError> {
    if slot.index() >= layout.len() {
        return Err(LinearizeError::UnknownSlot {
            slot,
            n_slots: layout.len(),
        });
    }
    Ok(layout.kind(slot))
}

pub(super) fn check_inputs(layout: &SlotLayout, inputs: &[SlotId]) -> Result<(), LinearizeError> {
    for (k, &u) in inputs.iter().enumerate() {
        let kind = check_slot(layout, u)?;
        if kind != SlotKind::Input {
            return Err(LinearizeError::NotAnInput { slot: u, kind });
        }
        if inputs[..k].contains(&u) {
            return Err(LinearizeError::DuplicateInput { slot: u });
        }
    }
    Ok(())
}

pub(super) fn check_outputs(
    layout: &SlotLayout,
    outputs: &[Output],
    output_tape: Option<&Tape>,
) -> Result<(), LinearizeError> {
    for (k, o) in outputs.iter().enumerate() {
        match *o {
            Output::Slot(s) => {
                let kind = check_slot(layout, s)?;
                if matches!(kind, SlotKind::Parameter | SlotKind::Time) {
                    return Err(LinearizeError::OutputNotAVariable {
                        output: k,
                        slot: s,
                        kind,
                    });
                }
            }
            Output::Expression(r) => {
                let n_rows = output_tape.map_or(0, Tape::n_outputs);
                if r >= n_rows {
                    return Err(LinearizeError::UnknownOutputExpression {
                        output: k,
                        row: r,
                        n_rows,
                    });
                }
            }
        }
    }
    Ok(())
}

/// Explains a structurally singular J: an over-determined residual that reads an input means the
/// realisation needs `u̇` (a constraint between states and inputs); otherwise the structure is
/// singular (index above 1 or a modelling error).
fn diagnose_singular_structure(
    layout: &SlotLayout,
    full: &SparsityPattern,
    graph: &Incidence,
    matching: &Matching,
    unknowns: &[SlotId],
) -> LinearizeError {
    let dm = DmDecomposition::new(graph, matching);
    let over = dm.part(DmPart::Over);
    for e in &over.equations {
        if let Some(&u) = full
            .row(e.index())
            .iter()
            .find(|&&s| layout.kind(SlotId(s)) == SlotKind::Input)
        {
            return LinearizeError::InputDerivativeNeeded {
                input: SlotId(u),
                equation: Some(e.index()),
            };
        }
    }
    let mut equations: Vec<usize> = over.equations.iter().map(|e| e.index()).collect();
    if equations.is_empty() {
        equations = matching
            .unmatched_equations()
            .iter()
            .map(|e| e.index())
            .collect();
    }
    LinearizeError::StructurallySingular {
        equations,
        unknowns: matching
            .unmatched_variables()
            .iter()
            .map(|v| unknowns[v.index()])
            .collect(),
    }
}
