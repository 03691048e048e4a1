//! gmpc-mpc: the MPC formulation and its QP solvers, on matrices only (no language dependency).
//!
//! The problem (deviation variables, `mpc.md` §1): with the Δu-augmented state
//! `X̂ = [δX; δU_{t−1}]`,
//!
//! ```text
//! min  ½ Σ_{t=0}^{T−1} ( ‖δY_{t+1} − δr‖²_{Wy} + ‖ΔU_t‖²_{WΔu} )
//! s.t. δX_{t+1} = Ad δX_t + Bd (δU_{t−1} + ΔU_t) + e,   δY_t = Cd δX_t,
//!      ΔU_min ≤ ΔU_t ≤ ΔU_max,  U_min ≤ δU_t ≤ U_max,  Y_min ≤ δY_{t+1} ≤ Y_max.
//! ```

// Index loops mirror the matrix formulas they implement.
#![allow(clippy::needless_range_loop)]

pub mod cdal;
pub mod clarabel;
pub mod codegen;
pub mod condensed;
pub mod discretize;
pub mod file;
pub mod problem;
pub mod status;
pub mod test_problems;

pub use problem::{MpcError, MpcProblem};
pub use status::{MpcSolver, Solution, SolveInfo, SolveStatus};
