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
//!
//! ```
//! use gmpc_compiler::ad::SparseJacobian;
//! use gmpc_compiler::expr::{ExprArena, Leaf, VarId};
//! use gmpc_compiler::tape::{SlotKind, SlotLayout, Tape};
//! // F0 = $x - z * x,  F1 = z - EXP(x)   (x differential, z algebraic)
//! let mut a = ExprArena::new();
//! let (x, z) = (VarId(0), VarId(1));
//! let (dx, xv, zv) = (a.der(x), a.var(x), a.var(z));
//! let zx = a.mul(zv, xv);
//! let f0 = a.sub(dx, zx);
//! let ex = a.exp(xv);
//! let f1 = a.sub(zv, ex);
//! let mut layout = SlotLayout::new();
//! layout.push(Leaf::Der(x), SlotKind::Derivative).unwrap();
//! layout.push(Leaf::Var(x), SlotKind::State).unwrap();
//! layout.push(Leaf::Var(z), SlotKind::Algebraic).unwrap();
//! let tape = Tape::compile(&a, &[f0, f1], &layout).unwrap();
//! let wrt = layout.slots_of_kind(&[SlotKind::State, SlotKind::Algebraic]);
//! let mut jac = SparseJacobian::<4>::new(&tape, &wrt).unwrap();
//! let values = [0.0, 1.0, 2.0]; // $x, x, z
//! jac.evaluate(&tape, &values).unwrap();
//! assert_eq!(jac.get(0, 0), -2.0); // ∂F0/∂x = -z
//! assert_eq!(jac.get(0, 1), -1.0); // ∂F0/∂z = -x
//! assert_eq!(jac.get(1, 0), -1f64.exp());
//! assert_eq!(jac.get(1, 1), 1.0);
//! assert_eq!(jac.residual(), &[-2.0, 2.0 - 1f64.exp()]);
//! ```

pub mod coloring;
pub mod forward;
pub mod sparsity;
mod tangent;

pub use coloring::{Coloring, color_columns};
pub use forward::{JacobianError, SparseJacobian};
pub use sparsity::SparsityPattern;
