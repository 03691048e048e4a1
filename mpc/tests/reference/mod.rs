//! The reference solves the solver tests compare against — clarabel (interior point, the
//! robust reference) and the condensed active set at their default settings — and the one
//! agreement measure they assert on, so every test file means the same by "agrees to 1e-6".

#![allow(dead_code)] // each test binary uses a subset

use gmpc_mpc::clarabel::{ClarabelMpc, ClarabelSettings};
use gmpc_mpc::condensed::CondensedSolver;
use gmpc_mpc::{MpcProblem, MpcSolver, Solution};

/// `p` solved by clarabel with default settings.
pub fn clarabel(p: &MpcProblem) -> Solution {
    ClarabelMpc::new(p, ClarabelSettings::default())
        .solve(p)
        .clone()
}

/// `p` solved by the condensed active set with default settings.
pub fn active_set(p: &MpcProblem) -> Solution {
    CondensedSolver::new(p, Default::default())
        .unwrap()
        .solve(p)
        .clone()
}

/// ‖a − b‖∞ / max(1, ‖b‖∞).
pub fn rel_err(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        / scale
}
