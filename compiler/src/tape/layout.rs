//! Where each leaf of the flat model lives in the one value vector the tape reads.
//!
//! Expressions name variables by [`VarId`](crate::expr::VarId) and know nothing about
//! classification; after classification the DAE stage decides the order of the unknowns
//! (typically x', x, z, u, p, t) and records it here. A [`SlotLayout`] is that decision: slot `i`
//! of the value vector holds leaf `leaf(i)`, whose role is `kind(i)`. Jacobians are taken with
//! respect to any list of slots, for example `slots_of_kind(&[SlotKind::Algebraic])`.

use crate::expr::{FxHashMap, Leaf};

/// A position in the flat value vector read by a [`Tape`](super::Tape).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct SlotId(pub u32);

impl SlotId {
    /// The slot as a `usize` index into the value vector.
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

/// The role of a slot in `F(x', x, z, u, p, t) = 0`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SlotKind {
    /// A time derivative x'.
    Derivative,
    /// A differential state x.
    State,
    /// An algebraic unknown z.
    Algebraic,
    /// An input u (an ASSIGNed variable).
    Input,
    /// A parameter p.
    Parameter,
    /// The independent variable t.
    Time,
}

/// A leaf given two slots.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{leaf:?} already has slot {existing}", existing = .existing.0)]
pub struct DuplicateLeaf {
    /// The leaf pushed twice.
    pub leaf: Leaf,
    /// The slot it already has.
    pub existing: SlotId,
}

/// The mapping leaf ↔ slot, with the kind of every slot.
#[derive(Clone, Debug, Default)]
pub struct SlotLayout {
    leaves: Vec<Leaf>,
    kinds: Vec<SlotKind>,
    index: FxHashMap<Leaf, SlotId>,
}

impl SlotLayout {
    /// An empty layout.
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends a slot for `leaf` and returns it.
    pub fn push(&mut self, leaf: Leaf, kind: SlotKind) -> Result<SlotId, DuplicateLeaf> {
        if let Some(&existing) = self.index.get(&leaf) {
            return Err(DuplicateLeaf { leaf, existing });
        }
        let slot = SlotId(self.leaves.len() as u32);
        self.leaves.push(leaf);
        self.kinds.push(kind);
        self.index.insert(leaf, slot);
        Ok(slot)
    }

    /// The slot of `leaf`, if it has one.
    pub fn slot(&self, leaf: Leaf) -> Option<SlotId> {
        self.index.get(&leaf).copied()
    }

    /// The leaf stored in `slot`.
    pub fn leaf(&self, slot: SlotId) -> Leaf {
        self.leaves[slot.index()]
    }

    /// The kind of `slot`.
    pub fn kind(&self, slot: SlotId) -> SlotKind {
        self.kinds[slot.index()]
    }

    /// Number of slots (the length of the value vector).
    pub fn len(&self) -> usize {
        self.leaves.len()
    }

    /// True when there are no slots.
    pub fn is_empty(&self) -> bool {
        self.leaves.is_empty()
    }

    /// All slots whose kind is in `kinds`, in slot order.
    pub fn slots_of_kind(&self, kinds: &[SlotKind]) -> Vec<SlotId> {
        (0..self.len() as u32)
            .map(SlotId)
            .filter(|s| kinds.contains(&self.kind(*s)))
            .collect()
    }
}
