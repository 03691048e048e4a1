//! The structure of every CASE state on its own.
//!
//! Why: a CASE residual is `Select(Mode == 1, r1, Select(Mode == 2, r2, …))`, and the
//! incidence of a `Select` is the union of its branches, so [`super::analyze`] checks the union
//! only. A state whose equations leave a variable undetermined (`F = 0` in `Closed` where the
//! other state reads a pressure) can pass on the union and fail when the run switches into it.
//! Here each state of each selector is analysed with the selector fixed to it (the other
//! selectors stay symbolic): the residuals are rebuilt with the selector replaced by the
//! state's value, so the arena's folding keeps only that state's branch, and the square system
//! must be index 1 (matching, Dulmage–Mendelsohn, index) like the union.

use super::{DaeSystem, analyze, reduce::substitute};
use crate::expr::Leaf;
use gmpc_lang::Diagnostic;

/// Checks every state of every selector of `dae` (module docs). Errors name the state and the
/// selector, at the structural diagnostic's own spans.
///
/// # Errors
/// The diagnostics of the first state whose system is not index 1.
pub fn analyze_branches(dae: &DaeSystem) -> Result<(), Vec<Diagnostic>> {
    for sel in &dae.selectors {
        if sel.states.len() < 2 {
            continue;
        }
        for (k, state) in sel.states.iter().enumerate() {
            let mut fixed = dae.clone();
            let value = fixed.arena.constant((k + 1) as f64);
            let map = |l: Leaf| (l == Leaf::Var(sel.var)).then_some(value);
            for eq in &mut fixed.equations {
                eq.residual = substitute(&mut fixed.arena, eq.residual, &map);
            }
            if let Err(errors) = analyze(&fixed) {
                let name = &dae.var(sel.var).name;
                return Err(errors
                    .into_iter()
                    .map(|mut d| {
                        d.message = format!("in state `{state}` of `{name}`: {}", d.message);
                        d.with_secondary(sel.span, format!("`{state}` is declared here"))
                    })
                    .collect());
            }
        }
    }
    Ok(())
}
