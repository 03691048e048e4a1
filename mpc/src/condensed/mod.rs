//! The condensed QP path: condense the MPC problem into a dense QP in the moves
//! ([`condense`]), solve it with our own warm-started dual active-set method ([`active_set`]),
//! behind the common [`crate::MpcSolver`] interface ([`solver`]).
//!
//! This is the role qpOASES plays in the reference tool (`mpc.md` §3): fastest on small and
//! medium horizons with a well-conditioned condensed Hessian. Condensing an unstable model over
//! a long horizon squares the growth of `Â^T` into Hc (AFTI-16 at T = 50: cond(Hc) ≈ 1e15); the
//! solver detects it by a cheap bound on cond(Hc) and then condenses in a pre-stabilised basis
//! ([`prestabilised`]), which keeps the QP equivalent and its condition number bounded.

pub mod active_set;
pub mod condense;
pub mod prestabilised;
pub mod soft;
pub mod solver;

pub use active_set::{ActiveSet, ActiveSetSettings, QpData, QpStatus};
pub use condense::CondensedQp;
pub use prestabilised::StabilisedQp;
pub use soft::SoftCondensedQp;
pub use solver::{CondensedSolver, STABILISE_ABOVE, Settings};
