//! Why a linearisation could not be prepared or evaluated, with stable `E3xx` codes.
//!
//! The linearizer works on slots and residual rows; every variant names the slot, equation row
//! or output position involved so that the caller (the DAE stage, which knows the names and spans)
//! can turn it into a diagnostic without re-deriving anything. Codes E301–E319 belong to
//! linearisation; the rest of the E3xx range is left to initialisation.

use gmpc_lang::Code;

use crate::tape::{SlotId, SlotKind};

/// Diagnostic codes of the linearisation stage.
pub mod codes {
    use gmpc_lang::Code;
    /// A chosen input is not an input (ASSIGNed) slot.
    pub const NOT_AN_INPUT: Code = Code("E301");
    /// A slot or output expression that does not exist.
    pub const UNKNOWN_SLOT: Code = Code("E302");
    /// An input chosen twice.
    pub const DUPLICATE_INPUT: Code = Code("E303");
    /// An output that depends on no state.
    pub const OUTPUT_WITHOUT_STATE: Code = Code("E304");
    /// An output slot that is not a variable (a parameter or time).
    pub const OUTPUT_NOT_A_VARIABLE: Code = Code("E305");
    /// The realisation would need the time derivative of an input.
    pub const INPUT_DERIVATIVE: Code = Code("E306");
    /// `[F_x' F_z]` is structurally singular, or the residual count does not match the unknowns.
    pub const STRUCTURALLY_SINGULAR: Code = Code("E307");
    /// `[F_x' F_z]` is numerically singular at the point.
    pub const SINGULAR_AT_POINT: Code = Code("E308");
    /// Newton on (x', z) did not reach a consistent point.
    pub const NOT_CONSISTENT: Code = Code("E309");
    /// The layout pairs states and derivatives inconsistently.
    pub const BAD_LAYOUT: Code = Code("E310");
    /// The point has the wrong length or a non-finite value, or evaluation gave a non-finite value.
    pub const BAD_POINT: Code = Code("E311");

    /// Every linearisation code with a one-line description.
    pub const ALL: &[(Code, &str)] = &[
        (
            NOT_AN_INPUT,
            "a linearisation input is not an ASSIGNed variable",
        ),
        (UNKNOWN_SLOT, "unknown variable or output"),
        (DUPLICATE_INPUT, "an input is listed twice"),
        (OUTPUT_WITHOUT_STATE, "an output depends on no state"),
        (OUTPUT_NOT_A_VARIABLE, "an output is a parameter or time"),
        (
            INPUT_DERIVATIVE,
            "the realisation needs the derivative of an input",
        ),
        (STRUCTURALLY_SINGULAR, "[F_x' F_z] is structurally singular"),
        (SINGULAR_AT_POINT, "[F_x' F_z] is singular at the point"),
        (NOT_CONSISTENT, "no consistent (x', z) found at the point"),
        (
            BAD_LAYOUT,
            "states and derivatives do not pair up in the layout",
        ),
        (BAD_POINT, "bad point or non-finite evaluation"),
    ];
}

/// A failed preparation or evaluation of a [`Linearizer`](super::Linearizer).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum LinearizeError {
    /// A chosen input slot has another kind.
    #[error("E301: slot {} is a {kind:?}, not an input; only ASSIGNed variables can be linearisation inputs", .slot.0)]
    NotAnInput {
        /// The slot.
        slot: SlotId,
        /// Its kind.
        kind: SlotKind,
    },
    /// A slot outside the layout.
    #[error("E302: slot {} does not exist (the layout has {n_slots} slots)", .slot.0)]
    UnknownSlot {
        /// The slot.
        slot: SlotId,
        /// Number of slots.
        n_slots: usize,
    },
    /// An output refers to a row of the output tape that does not exist (or there is no tape).
    #[error("E302: output {output} refers to output expression {row}, but only {n_rows} exist")]
    UnknownOutputExpression {
        /// Position in the output list.
        output: usize,
        /// The requested row.
        row: usize,
        /// Rows of the output tape (0 without one).
        n_rows: usize,
    },
    /// A variable id the DAE does not have.
    #[error("E302: variable {} does not exist in the DAE", .var.0)]
    UnknownVariable {
        /// The id.
        var: crate::expr::VarId,
    },
    /// An input listed twice.
    #[error("E303: input slot {} is listed twice", .slot.0)]
    DuplicateInput {
        /// The slot.
        slot: SlotId,
    },
    /// An output with no structural path from any state.
    #[error(
        "E304: output {output} depends on no state, so it cannot be part of a state-space model"
    )]
    OutputWithoutState {
        /// Position in the output list.
        output: usize,
    },
    /// An output slot that is a parameter or time.
    #[error("E305: output {output} is slot {} of kind {kind:?}, not a variable", .slot.0)]
    OutputNotAVariable {
        /// Position in the output list.
        output: usize,
        /// The slot.
        slot: SlotId,
        /// Its kind.
        kind: SlotKind,
    },
    /// The derivative of an input is needed: the input appears under `$`, or a residual row
    /// constrains states and inputs only, so that `x'` would depend on `u̇`.
    #[error(
        "E306: the realisation needs the time derivative of input slot {}{}", .input.0,
        .equation.map_or(String::new(), |e| format!(" (residual {e} relates it to states without any derivative or algebraic unknown)"))
    )]
    InputDerivativeNeeded {
        /// The input.
        input: SlotId,
        /// The residual row responsible, when it is a row (not a `$u` slot).
        equation: Option<usize>,
    },
    /// The residual count does not equal the number of unknowns (x', z).
    #[error(
        "E307: {equations} residuals for {unknowns} unknowns (x' and z); the DAE must be square"
    )]
    NotSquare {
        /// Residual rows.
        equations: usize,
        /// Unknowns x' and z.
        unknowns: usize,
    },
    /// `[F_x' F_z]` has no perfect structural matching.
    #[error(
        "E307: [F_x' F_z] is structurally singular (index above 1): residuals {equations:?} cannot be matched to unknowns {unknowns:?}"
    )]
    StructurallySingular {
        /// Residual rows in the over-determined part.
        equations: Vec<usize>,
        /// Unknown slots (x' or z) left unmatched.
        unknowns: Vec<SlotId>,
    },
    /// A zero (or tiny) pivot in the LU of `[F_x' F_z]` at the point.
    #[error(
        "E308: [F_x' F_z] is singular at the point: eliminating unknown slot {} found relative pivot {relative_pivot:e}{}", .unknown.0,
        .equation.map_or(String::new(), |e| format!(" in residual {e}"))
    )]
    SingularAtPoint {
        /// The unknown (x' or z slot) whose elimination failed.
        unknown: SlotId,
        /// The pivot row (residual), when one was left.
        equation: Option<usize>,
        /// |pivot| over the largest entry of that column.
        relative_pivot: f64,
    },
    /// Newton on (x', z) did not converge.
    #[error(
        "E309: no consistent x', z at the point after {iterations} Newton iterations: largest residual {residual:e} in residual {equation}"
    )]
    NotConsistent {
        /// Iterations taken.
        iterations: usize,
        /// Largest |F_i| at the end.
        residual: f64,
        /// Its row.
        equation: usize,
    },
    /// A derivative slot without a state slot, or a state slot without a derivative slot.
    #[error("E310: slot {} ({kind:?}) has no matching {} slot", .slot.0, if *.kind == SlotKind::State { "derivative" } else { "state" })]
    UnpairedSlot {
        /// The slot.
        slot: SlotId,
        /// Its kind.
        kind: SlotKind,
    },
    /// A tape compiled against another layout (slot counts differ).
    #[error("E310: a tape reads {tape} slots but the layout has {layout}")]
    LayoutMismatch {
        /// Slots of the tape.
        tape: usize,
        /// Slots of the layout.
        layout: usize,
    },
    /// A residual or output expression reads a leaf the layout has no slot for.
    #[error("E310: {0}")]
    Tape(#[from] crate::tape::TapeError),
    /// The point has the wrong length.
    #[error("E311: the point has {got} values, the layout has {expected} slots")]
    PointLength {
        /// Layout length.
        expected: usize,
        /// Given.
        got: usize,
    },
    /// A non-finite value in the point.
    #[error("E311: slot {} holds a non-finite value at the point", .slot.0)]
    NonFinitePoint {
        /// The slot.
        slot: SlotId,
    },
    /// A residual, output or derivative that evaluates to NaN or ±∞ at the point.
    #[error("E311: {} {equation} or its derivatives are not finite at the point", if *.in_outputs { "output expression" } else { "residual" })]
    NonFiniteEvaluation {
        /// The row (of the residual tape, or of the output tape when `in_outputs`).
        equation: usize,
        /// True when the row is an output expression.
        in_outputs: bool,
    },
}

impl LinearizeError {
    /// The stable diagnostic code.
    pub fn code(&self) -> Code {
        use LinearizeError as E;
        match self {
            E::NotAnInput { .. } => codes::NOT_AN_INPUT,
            E::UnknownSlot { .. }
            | E::UnknownOutputExpression { .. }
            | E::UnknownVariable { .. } => codes::UNKNOWN_SLOT,
            E::DuplicateInput { .. } => codes::DUPLICATE_INPUT,
            E::OutputWithoutState { .. } => codes::OUTPUT_WITHOUT_STATE,
            E::OutputNotAVariable { .. } => codes::OUTPUT_NOT_A_VARIABLE,
            E::InputDerivativeNeeded { .. } => codes::INPUT_DERIVATIVE,
            E::NotSquare { .. } | E::StructurallySingular { .. } => codes::STRUCTURALLY_SINGULAR,
            E::SingularAtPoint { .. } => codes::SINGULAR_AT_POINT,
            E::NotConsistent { .. } => codes::NOT_CONSISTENT,
            E::UnpairedSlot { .. } | E::LayoutMismatch { .. } | E::Tape(_) => codes::BAD_LAYOUT,
            E::PointLength { .. } | E::NonFinitePoint { .. } | E::NonFiniteEvaluation { .. } => {
                codes::BAD_POINT
            }
        }
    }
}
