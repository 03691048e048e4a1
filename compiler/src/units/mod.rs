//! Units of measurement: unit strings → SI dimension vectors with a scale factor, and a
//! dimensional-analysis engine for equations.
//!
//! Why: the language checks every equation, SET, ASSIGN and RESET dimensionally at compile time
//! (language.md, semantics item 1). A unit string such as `"kJ/(kmol*K)"`, `"kmol/m3"` or
//! `"kmol^0.5/min"` becomes a [`Unit`]: a [`Dimension`] (rational exponents of m, kg, s, A, K, mol,
//! cd) and the SI value of one unit. `"-"`, `"1"` and `""` are dimensionless.
//!
//! Grammar (whitespace is ignored around operators; adjacent factors separated by spaces multiply):
//! `product := power (("*" | "." | "·" | "/") power)*`, left-associative, so `J/mol/K` is
//! `J/(mol*K)`; `power := atom ("^" | "**") exponent | atom`; `atom := symbol digits? | number |
//! "(" product ")"`, where `m3` and `s-1` are `m^3` and `s^-1`; `exponent := ±int | ±decimal |
//! "(" ±int "/" int ")"`.
//!
//! Affine temperature scales (`degC`, `°C`, `degF`, `°F`) are handled explicitly: alone they
//! parse to a unit with an [`Unit::offset`] (so `to_si` maps 25 °C to 298.15 K); inside a compound
//! unit they are rejected ([`UnitError::AffineInCompound`]) because `J/(kg*degC)` would silently
//! mean a temperature *difference*; write `K` there.
//!
//! [`analysis`] infers dimensions of expressions through a small trait the expression side
//! implements.

pub mod analysis;
pub mod dimension;
mod parse;
pub mod rational;
mod symbols;

use std::fmt;

pub use analysis::{DimNode, DimensionError, DimensionalExpr, Function, Inferred};
pub use dimension::Dimension;
pub use rational::Rational;

/// A unit: dimension, SI value of one unit, and an affine offset (non-zero only for °C and °F).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unit {
    /// The physical dimension.
    pub dimension: Dimension,
    /// SI value of one unit (`1000` for `kmol`, `1/60` for `1/min`).
    pub scale: f64,
    /// Added after scaling when converting to SI (`273.15` for `degC`); zero for linear units.
    pub offset: f64,
}

/// Why a unit string or a unit operation was rejected. Positions are byte offsets in the string.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum UnitError {
    /// A symbol that is neither a known unit nor a prefixed one.
    #[error("unknown unit symbol '{symbol}' at {at}{}", suggestion.as_ref().map(|s| format!("; did you mean '{s}'?")).unwrap_or_default())]
    UnknownSymbol {
        /// The symbol as written.
        symbol: String,
        /// Byte offset.
        at: usize,
        /// The closest known spelling, if any is close.
        suggestion: Option<String>,
    },
    /// Malformed unit expression.
    #[error("malformed unit at {at}: {message}")]
    Syntax {
        /// Byte offset.
        at: usize,
        /// What was expected.
        message: String,
    },
    /// An exponent that is not an integer, a simple decimal or a small fraction.
    #[error("invalid exponent '{text}' at {at}")]
    BadExponent {
        /// The exponent as written.
        text: String,
        /// Byte offset.
        at: usize,
    },
    /// An affine temperature unit inside a compound unit.
    #[error(
        "'{symbol}' at {at} is an affine temperature scale and cannot be combined with other units; use K for temperature differences"
    )]
    AffineInCompound {
        /// The affine symbol.
        symbol: String,
        /// Byte offset.
        at: usize,
    },
    /// Multiplying, dividing or raising a unit with an offset.
    #[error("arithmetic on an affine unit (offset {offset}) is not defined")]
    AffineArithmetic {
        /// The offending offset.
        offset: f64,
    },
    /// An exponent or the scale factor grew beyond the representable range.
    #[error("unit exponent or scale overflow")]
    Overflow,
}

impl Unit {
    /// The unit of pure numbers.
    pub const DIMENSIONLESS: Self = Self {
        dimension: Dimension::DIMENSIONLESS,
        scale: 1.0,
        offset: 0.0,
    };

    /// Parses a unit string.
    ///
    /// # Errors
    /// Unknown symbols (with a suggestion), syntax errors, bad exponents, affine units in compounds.
    pub fn parse(text: &str) -> Result<Self, UnitError> {
        parse::parse(text)
    }

    /// A linear unit with the given dimension and scale.
    #[must_use]
    pub const fn new(dimension: Dimension, scale: f64) -> Self {
        Self {
            dimension,
            scale,
            offset: 0.0,
        }
    }

    /// Whether the unit has an affine offset (°C, °F).
    #[must_use]
    pub fn is_affine(&self) -> bool {
        self.offset != 0.0
    }

    /// Converts a value in this unit to SI.
    #[must_use]
    pub fn to_si(&self, value: f64) -> f64 {
        value * self.scale + self.offset
    }

    /// Converts an SI value to this unit.
    #[must_use]
    pub fn from_si(&self, value: f64) -> f64 {
        (value - self.offset) / self.scale
    }

    fn linear(&self) -> Result<(), UnitError> {
        if self.is_affine() {
            Err(UnitError::AffineArithmetic {
                offset: self.offset,
            })
        } else {
            Ok(())
        }
    }

    /// Product of two linear units.
    ///
    /// # Errors
    /// Affine operands or exponent overflow.
    pub fn checked_mul(&self, other: &Self) -> Result<Self, UnitError> {
        self.linear()?;
        other.linear()?;
        finite(Self::new(
            self.dimension
                .checked_mul(&other.dimension)
                .ok_or(UnitError::Overflow)?,
            self.scale * other.scale,
        ))
    }

    /// Quotient of two linear units.
    ///
    /// # Errors
    /// Affine operands or exponent overflow.
    pub fn checked_div(&self, other: &Self) -> Result<Self, UnitError> {
        self.checked_mul(&other.checked_pow(Rational::integer(-1))?)
    }

    /// A linear unit raised to a rational power.
    ///
    /// # Errors
    /// An affine operand or exponent overflow.
    pub fn checked_pow(&self, power: Rational) -> Result<Self, UnitError> {
        self.linear()?;
        finite(Self::new(
            self.dimension
                .checked_pow(power)
                .ok_or(UnitError::Overflow)?,
            self.scale.powf(power.to_f64()),
        ))
    }

    /// Whether both units measure the same dimension (scales may differ).
    #[must_use]
    pub fn same_dimension(&self, other: &Self) -> bool {
        self.dimension == other.dimension
    }
}

/// Rejects scales that left the `f64` range (e.g. `km^999`).
fn finite(unit: Unit) -> Result<Unit, UnitError> {
    if unit.scale.is_finite() && unit.scale > 0.0 {
        Ok(unit)
    } else {
        Err(UnitError::Overflow)
    }
}

impl fmt::Display for Unit {
    /// `dimension` for SI-coherent units, `scale*dimension` otherwise (e.g. `1000*mol/m^3`); both
    /// parse back. Affine units append their offset in words, which does not parse back.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.scale != 1.0 {
            write!(f, "{}*", self.scale)?;
        }
        write!(f, "{}", self.dimension)?;
        if self.is_affine() {
            write!(f, " with offset {}", self.offset)?;
        }
        Ok(())
    }
}
