//! gmpc-compiler: resolves and flattens a parsed PROCESS into one checked, index-1 DAE
//! `F(x', x, z, u, p, t) = 0` with outputs, structural analysis (matching, Dulmage–Mendelsohn,
//! block-triangular order, index) and exact sparse Jacobians by forward-mode AD.
//!
//! Not built yet: see issue "Compiler: flattening, units, structural analysis and exact sparse Jacobians".

pub mod ad;
mod compile;
pub mod dae;
pub mod emit;
pub mod expr;
pub mod flat;
pub mod flatten;
pub mod library;
pub mod linearize;
pub mod resolve;
pub mod structure;
pub mod tape;
pub mod units;

pub use compile::{CompiledProcess, compile};
pub use library::Library;
