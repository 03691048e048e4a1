//! A request to stop a run at its next safe point, shared between the thread that runs it and
//! one that decides to stop it (a signal handler thread of the command line, a test).
//!
//! Why a flag and not an error from a callback: the integrator checks it after every accepted
//! step ([`crate::SimulationOptions::interrupt`]), where a row can be recorded and the run
//! ended like a failed one (its rows kept, [`crate::SimError::Interrupted`]); an atomic load
//! per step costs nothing beside the step, and the flag needs no access to the runner.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// A shared stop request (cloning shares it). Two flags are equal when they are the same flag.
#[derive(Clone, Default)]
pub struct Interrupt(Arc<AtomicBool>);

impl Interrupt {
    /// A flag not yet raised.
    pub fn new() -> Self {
        Self::default()
    }

    /// Ask every run that checks this flag to stop at its next safe point.
    pub fn request(&self) {
        self.0.store(true, Ordering::Relaxed);
    }

    /// Whether a stop was requested.
    pub fn is_requested(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

impl PartialEq for Interrupt {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

impl std::fmt::Debug for Interrupt {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Interrupt(requested: {})", self.is_requested())
    }
}

#[cfg(test)]
mod tests {
    use super::Interrupt;

    #[test]
    fn a_clone_shares_the_request_and_equality_is_identity() {
        let a = Interrupt::new();
        let b = a.clone();
        assert!(!b.is_requested());
        a.request();
        assert!(b.is_requested());
        assert_eq!(a, b);
        assert_ne!(a, Interrupt::new());
    }
}
