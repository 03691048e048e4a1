//! The minimal state subset: structural input and output reachability on the matched incidence
//! graph (`language.md`, last section; MATLAB's `sminreal`).
//!
//! Why structural: the sparsity pattern is exact for generic parameter values, reachability is
//! linear-time, and the answer ("this state is dropped because U cannot move it") is explainable
//! in model terms, unlike a numerical staircase decomposition. States that are not structurally
//! reachable from U, or from which no output is structurally reachable, contribute nothing to the
//! transfer function U → Y, so dropping them leaves it unchanged (Kalman decomposition).
//!
//! The digraph has one node per slot. Every residual row `e` is matched to the unknown (x' or z)
//! it solves for, `m(e)`; each other slot `v` read by `e` gives an edge `v → m(e)`, and each state
//! adds the integration edge `x'_i → x_i`. `R_U` is the forward closure of the input slots, `R_Y`
//! the backward closure of the slots the outputs read. Algebraic loops need no special treatment.

use std::fmt;

use crate::tape::SlotId;

/// Which states the linear model keeps.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum StateSelection {
    /// States moved by the inputs and seen by the outputs (`R_U ∩ R_Y`): the transfer function
    /// U → Y with the fewest states. The default.
    #[default]
    Minimal,
    /// Every state seen by the outputs (`R_Y`), including those the inputs cannot move, so that
    /// the free response of the outputs away from a steady state is predicted too.
    Observable,
    /// Every state.
    All,
}

/// Why a state was left out of the linear model.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DropReason {
    /// No structural path from any input to the state.
    NotMovedByInputs,
    /// No structural path from the state to any output.
    NotSeenByOutputs,
    /// Neither moved by the inputs nor seen by the outputs.
    NeitherMovedNorSeen,
}

impl fmt::Display for DropReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            DropReason::NotMovedByInputs => "not moved by U",
            DropReason::NotSeenByOutputs => "not seen by Y",
            DropReason::NeitherMovedNorSeen => "not moved by U and not seen by Y",
        })
    }
}

/// A state left out, with its reason.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DroppedState {
    /// The state slot.
    pub state: SlotId,
    /// Why it was dropped.
    pub reason: DropReason,
}

/// The states kept in the linear model (in slot order) and those dropped.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct StateSubset {
    /// Kept state slots, in slot order; the rows and columns of A follow this order.
    pub kept: Vec<SlotId>,
    /// Dropped state slots with their reasons, in slot order.
    pub dropped: Vec<DroppedState>,
}

/// The slot digraph of the matched residuals, in CSR form both ways.
#[derive(Clone, Debug)]
pub(crate) struct SlotDigraph {
    succ_ptr: Vec<usize>,
    succ: Vec<u32>,
    pred_ptr: Vec<usize>,
    pred: Vec<u32>,
}

impl SlotDigraph {
    /// Builds the digraph over `n_slots` slots: `rows[e]` are the slots residual `e` reads,
    /// `matched[e]` the unknown slot it is matched to, and `integration` the pairs (x', x).
    pub fn new(
        n_slots: usize,
        rows: impl Iterator<Item = (SlotId, Vec<SlotId>)>,
        integration: impl Iterator<Item = (SlotId, SlotId)>,
    ) -> Self {
        let mut edges: Vec<(u32, u32)> = Vec::new();
        for (target, reads) in rows {
            for v in reads {
                if v != target {
                    edges.push((v.0, target.0));
                }
            }
        }
        edges.extend(integration.map(|(d, x)| (d.0, x.0)));
        edges.sort_unstable();
        edges.dedup();
        let (succ_ptr, succ) = csr(n_slots, edges.iter().copied());
        let (pred_ptr, pred) = csr(n_slots, edges.iter().map(|&(a, b)| (b, a)));
        SlotDigraph {
            succ_ptr,
            succ,
            pred_ptr,
            pred,
        }
    }

    /// Slots reachable from `sources` along edges (forward), sources included.
    pub fn forward(&self, sources: impl IntoIterator<Item = SlotId>) -> Vec<bool> {
        closure(&self.succ_ptr, &self.succ, sources)
    }

    /// Slots from which some slot of `targets` is reachable (backward), targets included.
    pub fn backward(&self, targets: impl IntoIterator<Item = SlotId>) -> Vec<bool> {
        closure(&self.pred_ptr, &self.pred, targets)
    }
}

fn csr(n: usize, edges: impl Iterator<Item = (u32, u32)> + Clone) -> (Vec<usize>, Vec<u32>) {
    let mut ptr = vec![0usize; n + 1];
    for (a, _) in edges.clone() {
        ptr[a as usize + 1] += 1;
    }
    for i in 0..n {
        ptr[i + 1] += ptr[i];
    }
    let mut next = ptr.clone();
    let mut adj = vec![0u32; ptr[n]];
    for (a, b) in edges {
        adj[next[a as usize]] = b;
        next[a as usize] += 1;
    }
    (ptr, adj)
}

fn closure(ptr: &[usize], adj: &[u32], seeds: impl IntoIterator<Item = SlotId>) -> Vec<bool> {
    let n = ptr.len() - 1;
    let mut seen = vec![false; n];
    let mut stack: Vec<u32> = Vec::new();
    for s in seeds {
        if s.index() < n && !seen[s.index()] {
            seen[s.index()] = true;
            stack.push(s.0);
        }
    }
    while let Some(v) = stack.pop() {
        for &w in &adj[ptr[v as usize]..ptr[v as usize + 1]] {
            if !seen[w as usize] {
                seen[w as usize] = true;
                stack.push(w);
            }
        }
    }
    seen
}

/// Splits `states` into kept and dropped by `selection`, given the closures `moved` (R_U) and
/// `seen` (R_Y) indexed by slot.
pub(crate) fn select_states(
    states: &[SlotId],
    moved: &[bool],
    seen: &[bool],
    selection: StateSelection,
) -> StateSubset {
    let mut subset = StateSubset::default();
    for &x in states {
        let (m, s) = (moved[x.index()], seen[x.index()]);
        let keep = match selection {
            StateSelection::All => true,
            StateSelection::Observable => s,
            StateSelection::Minimal => m && s,
        };
        if keep {
            subset.kept.push(x);
        } else {
            let reason = match (m, s) {
                (false, false) => DropReason::NeitherMovedNorSeen,
                (false, true) => DropReason::NotMovedByInputs,
                _ => DropReason::NotSeenByOutputs,
            };
            subset.dropped.push(DroppedState { state: x, reason });
        }
    }
    subset
}
