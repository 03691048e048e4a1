//! SI dimension vectors with rational exponents over the seven base dimensions.
//!
//! Why rational: `SQRT(kmol)` and valve laws with `kmol^0.5/min` are legal in the language, so
//! exponents like 1/2 must be exact, not floating point.

use std::fmt;

use super::rational::Rational;

/// Number of SI base dimensions.
pub const N_BASE: usize = 7;

/// Base dimension symbols in vector order: length, mass, time, current, temperature, amount,
/// luminous intensity.
pub const BASE_SYMBOLS: [&str; N_BASE] = ["m", "kg", "s", "A", "K", "mol", "cd"];

/// Order in which base dimensions are printed (mass first, as in `kg*m^2/s^2`).
const PRINT_ORDER: [usize; N_BASE] = [1, 0, 2, 3, 4, 5, 6];

/// A physical dimension: the exponent of each SI base dimension.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Dimension {
    exponents: [Rational; N_BASE],
}

impl Dimension {
    /// The dimension of pure numbers.
    pub const DIMENSIONLESS: Self = Self {
        exponents: [Rational::ZERO; N_BASE],
    };

    /// From integer exponents `[m, kg, s, A, K, mol, cd]`.
    #[must_use]
    pub const fn from_integers(exps: [i16; N_BASE]) -> Self {
        let mut exponents = [Rational::ZERO; N_BASE];
        let mut i = 0;
        while i < N_BASE {
            exponents[i] = Rational::integer(exps[i]);
            i += 1;
        }
        Self { exponents }
    }

    /// From rational exponents `[m, kg, s, A, K, mol, cd]`.
    #[must_use]
    pub const fn from_exponents(exponents: [Rational; N_BASE]) -> Self {
        Self { exponents }
    }

    /// Length (m).
    pub const LENGTH: Self = Self::from_integers([1, 0, 0, 0, 0, 0, 0]);
    /// Mass (kg).
    pub const MASS: Self = Self::from_integers([0, 1, 0, 0, 0, 0, 0]);
    /// Time (s).
    pub const TIME: Self = Self::from_integers([0, 0, 1, 0, 0, 0, 0]);
    /// Electric current (A).
    pub const CURRENT: Self = Self::from_integers([0, 0, 0, 1, 0, 0, 0]);
    /// Temperature (K).
    pub const TEMPERATURE: Self = Self::from_integers([0, 0, 0, 0, 1, 0, 0]);
    /// Amount of substance (mol).
    pub const AMOUNT: Self = Self::from_integers([0, 0, 0, 0, 0, 1, 0]);
    /// Luminous intensity (cd).
    pub const LUMINOUS_INTENSITY: Self = Self::from_integers([0, 0, 0, 0, 0, 0, 1]);

    /// The exponents `[m, kg, s, A, K, mol, cd]`.
    #[must_use]
    pub const fn exponents(&self) -> &[Rational; N_BASE] {
        &self.exponents
    }

    /// Whether all exponents are zero.
    #[must_use]
    pub fn is_dimensionless(&self) -> bool {
        self.exponents.iter().all(|e| e.is_zero())
    }

    /// Product `self * other`; `None` if an exponent overflows.
    #[must_use]
    pub fn checked_mul(&self, other: &Self) -> Option<Self> {
        let mut exponents = self.exponents;
        for (e, o) in exponents.iter_mut().zip(other.exponents) {
            *e = e.checked_add(o)?;
        }
        Some(Self { exponents })
    }

    /// Quotient `self / other`; `None` if an exponent overflows.
    #[must_use]
    pub fn checked_div(&self, other: &Self) -> Option<Self> {
        self.checked_mul(&other.checked_pow(Rational::integer(-1))?)
    }

    /// Power `self ^ power`; `None` if an exponent overflows.
    #[must_use]
    pub fn checked_pow(&self, power: Rational) -> Option<Self> {
        let mut exponents = self.exponents;
        for e in &mut exponents {
            *e = e.checked_mul(power)?;
        }
        Some(Self { exponents })
    }
}

impl fmt::Display for Dimension {
    /// Prints in SI base symbols, e.g. `kg*m^2/s^2`, `mol^(1/2)/s`, `1/s`, or `1`; the output
    /// parses back to the same dimension.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let factor = |i: usize, e: Rational| {
            if e == Rational::ONE {
                BASE_SYMBOLS[i].to_string()
            } else {
                format!("{}^{e}", BASE_SYMBOLS[i])
            }
        };
        let numerator: Vec<String> = PRINT_ORDER
            .iter()
            .filter(|&&i| self.exponents[i] > Rational::ZERO)
            .map(|&i| factor(i, self.exponents[i]))
            .collect();
        let denominator: Vec<String> = PRINT_ORDER
            .iter()
            .filter(|&&i| self.exponents[i] < Rational::ZERO)
            .map(|&i| factor(i, self.exponents[i].neg()))
            .collect();
        if numerator.is_empty() {
            write!(f, "1")?;
        } else {
            write!(f, "{}", numerator.join("*"))?;
        }
        for d in denominator {
            write!(f, "/{d}")?;
        }
        Ok(())
    }
}
