//! Closed-loop CONTROLLER runs: the configuration of each CONTROLLER section ([`config`]), the
//! sampled MPC loop behind the runtime's `SampleHook` ([`bank`]) and the result columns and
//! metrics ([`report`]); the fixed model of one controller for code generation ([`design`]).
//!
//! Why in the binary crate: it is the one place where the `mpc` crate (matrices only) meets the
//! compiler's linearizer and the runtime; the runtime knows only the `SampleHook` trait.

pub mod bank;
pub mod config;
pub mod design;
pub mod driver;
pub mod report;
