//! The seam between the compiler and the integration engine: a semi-explicit index-1 DAE.
//!
//! The runtime never sees the model's source; it sees this trait. The compiler's flattened,
//! index-reduced model implements it (residuals and exact sparse Jacobians from its AD), and
//! the tests implement it by hand. Nothing here mentions diffsol: the solver's generics stay
//! inside [`crate::simulate`].
//!
//! # Form
//!
//! The variables are `y = [x; z]`: `nx` differential states first, then `nz` algebraic ones.
//! The residual is `r = [f; g]` (same split by rows) with
//!
//! ```text
//!     x' = f(t, x, z, u)        (rows 0 .. nx)
//!     0  = g(t, x, z, u)        (rows nx .. nx + nz)
//! ```
//!
//! i.e. the semi-explicit form with mass matrix `M = diag(I_nx, 0_nz)`, which is the form
//! diffsol's BDF and its consistent initialisation support (dependencies.md §3.5: only the
//! diagonal of `M` is inspected). The compiler must therefore solve each differential equation
//! for its derivative (`$x = expr`); an equation implicit in `x'` has to be transformed before
//! it reaches the runtime. `u` are the inputs (what a schedule's RESET or an MPC changes
//! discontinuously). Parameters are constants of the model instance: the implementor holds them.
//!
//! The Jacobian `∂r/∂y` has a fixed sparsity pattern ([`SemiExplicitDae::jacobian_pattern`],
//! asked once) and values refilled in place in the pattern's order
//! ([`SemiExplicitDae::jacobian_values`]), so the hot loop never allocates.

/// A semi-explicit index-1 DAE `x' = f(t, x, z, u)`, `0 = g(t, x, z, u)`; see the module docs.
pub trait SemiExplicitDae {
    /// Number of differential states `nx` (the first `nx` entries of `y`).
    fn n_differential(&self) -> usize;
    /// Number of algebraic variables `nz` (the last `nz` entries of `y`).
    fn n_algebraic(&self) -> usize;
    /// Number of inputs `u`.
    fn n_inputs(&self) -> usize {
        0
    }
    /// Full (dotted) name of variable `i` of `y`.
    fn variable_name(&self, i: usize) -> String {
        format!("y[{i}]")
    }
    /// Name of residual row `i` (for messages: the source equation, e.g. `tank.balance`).
    fn equation_name(&self, i: usize) -> String {
        format!("equation {i}")
    }
    /// Name of input `i`.
    fn input_name(&self, i: usize) -> String {
        format!("u[{i}]")
    }
    /// Evaluate `out = [f; g]` at `(t, y, u)`. `out` has `nx + nz` entries.
    fn residual(&self, t: f64, y: &[f64], u: &[f64], out: &mut [f64]);
    /// Structural non-zeros `(row, column)` of `∂[f; g]/∂y`, without duplicates. Asked once.
    fn jacobian_pattern(&self) -> Vec<(usize, usize)>;
    /// Values of `∂[f; g]/∂y` at `(t, y, u)`, in the order of [`Self::jacobian_pattern`].
    fn jacobian_values(&self, t: f64, y: &[f64], u: &[f64], values: &mut [f64]);
    /// Whether variable `i` of `y` takes part in the integrator's local error test (and its
    /// Newton convergence test). Default: every variable. An implementor leaves out variables
    /// that are fixed by the others once those have converged, such as derivatives introduced as
    /// algebraic unknowns (`w = x'` of [`crate::compiled::CompiledDae`]): controlling them
    /// would control the error of `x'`, one order stricter than that of `x`, and costs steps.
    fn in_error_test(&self, _i: usize) -> bool {
        true
    }
    /// `Some(k)` when the differential rows are copies of unknowns: `f(t, x, z, u) = y[k .. k + nx]`
    /// identically (the derivatives introduced as algebraic unknowns of
    /// [`crate::compiled::CompiledDae`], `k = nx`). The simulator then takes `x'` after an input
    /// change from `y` instead of evaluating the residual. Default `None`.
    fn derivatives_in_state(&self) -> Option<usize> {
        None
    }
    /// The inputs each residual row reads, as `(row, input)` pairs, or `None` when unknown (the
    /// default: then every row is taken to read every input). With [`Self::prepare_rows`] it
    /// lets the simulator re-solve, after an input change, only the algebraic unknowns
    /// downstream of the changed inputs.
    fn input_pattern(&self) -> Option<Vec<(usize, usize)>> {
        None
    }
    /// Prepare the evaluation of the residual rows `rows` (ascending, distinct) on their own;
    /// returns the id to pass to [`Self::residual_rows`], or `None` when the implementor cannot
    /// (the default). Asked rarely (once per set of changed inputs), so it may allocate.
    fn prepare_rows(&self, _rows: &[usize]) -> Option<usize> {
        None
    }
    /// Evaluate the rows prepared under `id` at `(t, y, u)` into `out`, one entry per row in the
    /// order given to [`Self::prepare_rows`]: the same values as those rows of
    /// [`Self::residual`]. Never called for an id the implementor did not return.
    fn residual_rows(&self, _id: usize, _t: f64, _y: &[f64], _u: &[f64], out: &mut [f64]) {
        out.iter_mut().for_each(|v| *v = f64::NAN);
    }
    /// Bounds `(lower, upper)` of variable `i` of `y` (may be infinite).
    fn bounds(&self, _i: usize) -> (f64, f64) {
        (f64::NEG_INFINITY, f64::INFINITY)
    }
    /// Number of switching conditions (the zero crossings of IF equations and CONTINUE UNTIL).
    /// Not used by the integrator yet; declared so the compiler can supply them.
    fn n_roots(&self) -> usize {
        0
    }
    /// Evaluate the switching conditions into `out` (length [`Self::n_roots`]).
    fn roots(&self, _t: f64, _y: &[f64], _u: &[f64], _out: &mut [f64]) {}
}

/// Size and structure facts of a DAE, validated once.
#[derive(Debug, Clone)]
pub(crate) struct Structure {
    pub nx: usize,
    pub n: usize,
    pub nu: usize,
    pub pattern: Vec<(usize, usize)>,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
}

impl Structure {
    /// Read and check dimensions, pattern and bounds.
    pub fn of(dae: &dyn SemiExplicitDae) -> Result<Self, crate::SimError> {
        let nx = dae.n_differential();
        let n = nx + dae.n_algebraic();
        let nu = dae.n_inputs();
        let bad = |what: String| crate::SimError::InvalidModel { message: what };
        if n == 0 {
            return Err(bad("the model has no variables".into()));
        }
        let pattern = dae.jacobian_pattern();
        let mut seen = std::collections::HashSet::with_capacity(pattern.len());
        for &(i, j) in &pattern {
            if i >= n || j >= n {
                return Err(bad(format!(
                    "Jacobian entry ({i}, {j}) is outside the {n}×{n} system"
                )));
            }
            if !seen.insert((i, j)) {
                return Err(bad(format!("Jacobian entry ({i}, {j}) appears twice")));
            }
        }
        let mut lower = Vec::with_capacity(n);
        let mut upper = Vec::with_capacity(n);
        for i in 0..n {
            let (lo, hi) = dae.bounds(i);
            if lo.is_nan() || hi.is_nan() || lo > hi {
                return Err(bad(format!(
                    "variable {} has invalid bounds [{lo}, {hi}]",
                    dae.variable_name(i)
                )));
            }
            lower.push(lo);
            upper.push(hi);
        }
        Ok(Self {
            nx,
            n,
            nu,
            pattern,
            lower,
            upper,
        })
    }
}
