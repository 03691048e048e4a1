//! The linear model a [`Linearizer`](super::Linearizer) writes at each point.
//!
//! `δx' = A δx + B δu + xdot`, `δy = C δx + D δu` around the point, over the kept states only.
//! Dense faer matrices because every consumer (Euler or ZOH discretisation, condensing, CDAL) works
//! on dense blocks of at most a few hundred states, and the `mpc` crate takes `MatRef<f64>`.

#![allow(non_snake_case)]

use faer::Mat;

/// A linearisation at one point, owned by the linearizer and overwritten by each `at`.
#[derive(Clone, Debug)]
pub struct LinearModel {
    /// ∂x'/∂x over the kept states (n_x × n_x).
    pub a: Mat<f64>,
    /// ∂x'/∂u (n_x × n_u).
    pub b: Mat<f64>,
    /// ∂y/∂x (n_y × n_x).
    pub c: Mat<f64>,
    /// ∂y/∂u (n_y × n_u): direct algebraic paths from inputs to outputs.
    pub d: Mat<f64>,
    /// The affine term: x' at the consistent point (zero only at a steady state).
    pub xdot: Vec<f64>,
    /// The outputs at the point (Y_c).
    pub y0: Vec<f64>,
    /// The kept states at the point (x_c).
    pub x: Vec<f64>,
    /// The inputs at the point (u_c).
    pub u: Vec<f64>,
}

impl LinearModel {
    pub(crate) fn zeros(nx: usize, nu: usize, ny: usize) -> Self {
        LinearModel {
            a: Mat::zeros(nx, nx),
            b: Mat::zeros(nx, nu),
            c: Mat::zeros(ny, nx),
            d: Mat::zeros(ny, nu),
            xdot: vec![0.0; nx],
            y0: vec![0.0; ny],
            x: vec![0.0; nx],
            u: vec![0.0; nu],
        }
    }

    /// Number of kept states.
    pub fn n_states(&self) -> usize {
        self.a.nrows()
    }

    /// Number of inputs.
    pub fn n_inputs(&self) -> usize {
        self.b.ncols()
    }

    /// Number of outputs.
    pub fn n_outputs(&self) -> usize {
        self.c.nrows()
    }
}
