//! Exact sparse Jacobians of a [`Tape`](crate::tape::Tape) by forward-mode AD with column
//! colouring.
//!
//! Why: a dense forward-mode Jacobian costs one tape pass per unknown, O(n²) for the banded
//! systems flowsheets produce. The incidence pattern is known from the tape, so columns that
//! never share a row (structurally orthogonal columns) can be seeded in the same direction and
//! recovered without cancellation (Curtis, Powell and Reid, *IMA J. Appl. Math.* 1974). Each
//! register of the sweep carries K derivative directions, so one pass handles K colour groups
//! and a Jacobian costs `ceil(colours / K)` passes. One pass costs at most about K + 1 residual
//! evaluations; measured on the 1-D benchmark a K = 4 pass costs about 1.7 (see BENCHMARKS.md).
//!
//! - [`sparsity`]: the incidence pattern ∂F/∂(chosen slots), as CSC with a CSR view.
//! - [`coloring`]: greedy distance-2 column colouring and its validity check.
//! - [`forward`]: [`SparseJacobian`], which refills the values of a fixed pattern in place.
//!
//! Jacobians are taken with respect to any list of slots, e.g.
//! `layout.slots_of_kind(&[SlotKind::Algebraic])` for ∂F/∂z, or x' and z together for the
//! Newton matrix of a BDF step.

pub mod coloring;
pub mod forward;
pub mod sparsity;
mod tangent;

pub use coloring::{Coloring, color_columns};
pub use forward::{JacobianError, SparseJacobian};
pub use sparsity::SparsityPattern;
