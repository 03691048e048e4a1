//! Typed `u32` indices for equations, variables and blocks.
//!
//! Why: passing raw `usize` across module boundaries mixes up equations and variables; newtypes make
//! that a compile error and halve the memory of index arrays on 64-bit machines.

use std::fmt;

macro_rules! index_type {
    ($(#[$doc:meta])* $name:ident, $prefix:literal) => {
        $(#[$doc])*
        #[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Debug)]
        pub struct $name(u32);

        impl $name {
            /// Wraps a raw index.
            #[must_use]
            pub const fn new(raw: u32) -> Self {
                Self(raw)
            }

            /// Wraps a `usize` position; positions beyond `u32::MAX` are a caller bug (graphs
            /// are checked against that bound when they are built).
            #[must_use]
            pub fn from_usize(position: usize) -> Self {
                Self(u32::try_from(position).expect("invariant: index fits in u32"))
            }

            /// The position as `usize`, for indexing slices.
            #[must_use]
            pub const fn index(self) -> usize {
                self.0 as usize
            }

            /// The raw `u32` value.
            #[must_use]
            pub const fn raw(self) -> u32 {
                self.0
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, concat!($prefix, "{}"), self.0)
            }
        }
    };
}

index_type!(
    /// An equation (row of the incidence matrix).
    EqIdx,
    "e"
);
index_type!(
    /// A variable (column of the incidence matrix).
    VarIdx,
    "v"
);
index_type!(
    /// A block of a block lower-triangular order.
    BlockIdx,
    "b"
);

/// Sentinel for "no partner" inside dense `u32` arrays (never exposed).
pub(crate) const NONE: u32 = u32::MAX;
