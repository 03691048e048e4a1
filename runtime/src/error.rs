//! Errors of initialisation and integration. Each says where (time, variable or equation),
//! what (the numbers reached) and a hint, because "did not converge" helps nobody.

use std::fmt;

/// Why a Newton solve of the initial system stopped.
#[derive(Debug, Clone, PartialEq)]
pub enum InitFailure {
    /// The iteration limit was reached with the residual still above tolerance.
    MaxIterations,
    /// The Jacobian block could not be factorised (structurally or numerically singular).
    SingularJacobian,
    /// No step along the (bound-projected) Newton direction reduced the residual.
    LineSearch,
    /// A residual or Jacobian entry was NaN or infinite at the current iterate.
    NonFinite,
    /// The BLT blocks supplied do not partition the unknowns and equations.
    InvalidBlocks(String),
}

/// A failed consistent initialisation: the block, its variables, its worst equations and the
/// residual norm reached.
#[derive(Debug, Clone, PartialEq)]
pub struct InitError {
    pub failure: InitFailure,
    /// Index of the BLT block that failed (0 when the whole system was solved at once).
    /// (Counts are `u32` to keep the error small enough to return by value.)
    pub block: u32,
    /// Number of blocks.
    pub n_blocks: u32,
    /// Names of the unknowns of the failing block.
    pub variables: Vec<String>,
    /// The largest residuals of the block at the last iterate, largest first: (equation, value).
    pub worst_equations: Vec<(String, f64)>,
    /// Max-norm of the block's residual at the last iterate.
    pub residual_norm: f64,
    pub iterations: u32,
    pub time: f64,
    /// What the failing iterate says about bounds (boxed: the error stays small enough to
    /// return by value).
    pub bounds: Box<BoundNotes>,
}

/// The bounds a failed initialisation ran into.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct BoundNotes {
    /// Results of later one-variable blocks, evaluated at the failing iterate, that lie
    /// outside their bounds: (variable, value, lower, upper). A model states a physical limit
    /// this way (e.g. the flash drum's `Zgap`, whose lower bound excludes the trivial VLE
    /// solution), so this names the quantity the iterate went wrong in.
    pub results_out_of_bounds: Vec<(String, f64, f64, f64)>,
    /// Unknowns of the failing block that the last Newton step would have taken past a bound
    /// (the bounded Newton holds them inside, so a solution beyond a TYPE bound shows as a
    /// stalled line search): (variable, value at the last iterate, the bound, the step's
    /// target).
    pub held_at_bounds: Vec<(String, f64, f64, f64)>,
}

impl fmt::Display for InitError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let why = match &self.failure {
            InitFailure::MaxIterations => "Newton reached its iteration limit".to_string(),
            InitFailure::SingularJacobian => "the Jacobian of the block is singular".to_string(),
            InitFailure::LineSearch => "no damped Newton step reduced the residual".to_string(),
            InitFailure::NonFinite => "a residual or Jacobian entry is NaN or infinite".to_string(),
            InitFailure::InvalidBlocks(m) => format!("invalid BLT blocks: {m}"),
        };
        write!(
            f,
            "initialisation failed at t = {} in block {}/{}: {why}, after {} iterations with residual norm {:.3e}",
            self.time,
            self.block + 1,
            self.n_blocks,
            self.iterations,
            self.residual_norm
        )?;
        if !self.variables.is_empty() {
            let shown: Vec<&str> = self.variables.iter().take(8).map(String::as_str).collect();
            let more = self.variables.len().saturating_sub(shown.len());
            write!(f, "; unknowns: {}", shown.join(", "))?;
            if more > 0 {
                write!(f, " (+{more} more)")?;
            }
        }
        if !self.worst_equations.is_empty() {
            let eqs: Vec<String> = self
                .worst_equations
                .iter()
                .map(|(e, r)| format!("{e} = {r:.3e}"))
                .collect();
            write!(f, "; worst equations: {}", eqs.join(", "))?;
        }
        if !self.bounds.results_out_of_bounds.is_empty() {
            let out: Vec<String> = self
                .bounds
                .results_out_of_bounds
                .iter()
                .map(|(v, x, lo, hi)| format!("{v} = {x:.4e} outside its bounds [{lo}, {hi}]"))
                .collect();
            write!(
                f,
                "; at the last iterate the results {} (a bound the model uses to exclude a \
                 non-physical solution)",
                out.join(", ")
            )?;
        }
        if !self.bounds.held_at_bounds.is_empty() {
            let held: Vec<String> = self
                .bounds
                .held_at_bounds
                .iter()
                .map(|(v, x, bound, target)| {
                    let side = if target > bound { "upper" } else { "lower" };
                    format!("{v} to {target:.4e}, past its {side} bound {bound} (held at {x:.6e})")
                })
                .collect();
            write!(
                f,
                "; the Newton step would take {}: the solution may lie outside the bound",
                held.join(", ")
            )?;
            return write!(
                f,
                ". Hint: if that value is physical, widen the bound in the variable's TYPE \
                 (`default : lower : upper`); otherwise check the equations and guesses"
            );
        }
        let hint = match self.failure {
            InitFailure::SingularJacobian => {
                "check that the block's equations determine its unknowns (index > 1, or a variable that does not appear)"
            }
            InitFailure::NonFinite => {
                "check the initial guesses and bounds: an expression is evaluated outside its domain"
            }
            InitFailure::InvalidBlocks(_) => "the compiler's BLT order does not match the system",
            _ => {
                "give better initial guesses (DEFAULT/PRESET) or tighter bounds for these unknowns"
            }
        };
        write!(f, ". Hint: {hint}")
    }
}

impl std::error::Error for InitError {}

/// An error of the simulator. Time, variable and a hint wherever they exist.
#[derive(Debug, Clone, PartialEq)]
pub enum SimError {
    /// The DAE object is inconsistent (dimensions, pattern, bounds).
    InvalidModel { message: String },
    /// A caller error: wrong vector length, time going backwards, bad option.
    InvalidArgument { message: String },
    /// Consistent initialisation (at the start or after an input change) failed.
    Init(InitError),
    /// The integrator could not take a step (step-size collapse, Newton failures).
    StepFailed {
        time: f64,
        step_size: f64,
        /// The variable changing fastest relative to its tolerance: the likely culprit.
        variable: String,
        solver_message: String,
    },
    /// A residual evaluated to NaN or infinity and the integrator could not recover.
    NonFiniteResidual {
        time: f64,
        equation: String,
        solver_message: String,
    },
    /// A variable left its bounds.
    BoundsViolated {
        time: f64,
        variable: String,
        value: f64,
        lower: f64,
        upper: f64,
    },
    /// Writing results failed.
    Io { path: String, message: String },
    /// The caller asked the run to stop ([`crate::Interrupt`]); `time` is the last step's end.
    Interrupted { time: f64 },
}

impl fmt::Display for SimError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SimError::InvalidModel { message } => write!(f, "invalid model: {message}"),
            SimError::InvalidArgument { message } => write!(f, "invalid argument: {message}"),
            SimError::Init(e) => e.fmt(f),
            SimError::StepFailed {
                time,
                step_size,
                variable,
                solver_message,
            } => write!(
                f,
                "integration failed at t = {time} (step size {step_size:.3e}): {solver_message}; \
                 fastest-changing variable: {variable}. Hint: the step size collapsed — look for a \
                 discontinuity, a singularity or a variable leaving its physical range near this time, \
                 or loosen the tolerances"
            ),
            SimError::NonFiniteResidual {
                time,
                equation,
                solver_message,
            } => write!(
                f,
                "integration failed at t = {time}: {equation} evaluated to NaN or infinity ({solver_message}). \
                 Hint: an expression left its domain (log or sqrt of a negative number, division by zero); \
                 add bounds to the variables involved"
            ),
            SimError::BoundsViolated {
                time,
                variable,
                value,
                lower,
                upper,
            } => write!(
                f,
                "variable {variable} = {value} left its bounds [{lower}, {upper}] at t = {time}. \
                 Hint: check the model near this time, or widen the bounds if the value is physical"
            ),
            SimError::Io { path, message } => write!(f, "cannot write {path}: {message}"),
            SimError::Interrupted { time } => write!(f, "interrupted at t = {time}"),
        }
    }
}

impl std::error::Error for SimError {}

impl From<InitError> for SimError {
    fn from(e: InitError) -> Self {
        SimError::Init(e)
    }
}
