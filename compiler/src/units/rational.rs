//! Small exact rationals for dimension exponents (`kmol^0.5`, `SQRT(m^3)`).
//!
//! Why our own: exponents are tiny (numerators and denominators well below 1000), so an `i16`
//! pair in lowest terms with overflow-checked arithmetic is enough and keeps `Dimension` `Copy`.

use std::fmt;

/// A rational number `num/den` in lowest terms with `den > 0`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Rational {
    num: i16,
    den: i16,
}

fn gcd(mut a: i64, mut b: i64) -> i64 {
    while b != 0 {
        (a, b) = (b, a % b);
    }
    a.abs()
}

impl Rational {
    /// Zero.
    pub const ZERO: Self = Self { num: 0, den: 1 };
    /// One.
    pub const ONE: Self = Self { num: 1, den: 1 };

    /// `num/den` reduced; `None` if `den == 0` or the reduced value does not fit `i16`.
    #[must_use]
    pub fn new(num: i64, den: i64) -> Option<Self> {
        if den == 0 {
            return None;
        }
        let g = gcd(num, den).max(1);
        let sign = if den < 0 { -1 } else { 1 };
        Some(Self {
            num: i16::try_from(sign * num / g).ok()?,
            den: i16::try_from(sign * den / g).ok()?,
        })
    }

    /// An integer.
    #[must_use]
    pub const fn integer(n: i16) -> Self {
        Self { num: n, den: 1 }
    }

    /// Numerator (sign carrier).
    #[must_use]
    pub const fn numerator(self) -> i16 {
        self.num
    }

    /// Denominator (positive).
    #[must_use]
    pub const fn denominator(self) -> i16 {
        self.den
    }

    /// Whether the value is zero.
    #[must_use]
    pub const fn is_zero(self) -> bool {
        self.num == 0
    }

    /// Sum, `None` on overflow.
    #[must_use]
    pub fn checked_add(self, other: Self) -> Option<Self> {
        Self::new(
            i64::from(self.num) * i64::from(other.den) + i64::from(other.num) * i64::from(self.den),
            i64::from(self.den) * i64::from(other.den),
        )
    }

    /// Product, `None` on overflow.
    #[must_use]
    pub fn checked_mul(self, other: Self) -> Option<Self> {
        Self::new(
            i64::from(self.num) * i64::from(other.num),
            i64::from(self.den) * i64::from(other.den),
        )
    }

    /// Negation.
    #[must_use]
    pub const fn neg(self) -> Self {
        Self {
            num: -self.num,
            den: self.den,
        }
    }

    /// The value as `f64`.
    #[must_use]
    pub fn to_f64(self) -> f64 {
        f64::from(self.num) / f64::from(self.den)
    }

    /// The rational with denominator at most `max_den` closest to `x`, if it is within `1e-9`
    /// of `x` (continued fractions). Used for exponents written as decimals (`0.5`, `0.333…`).
    #[must_use]
    pub fn approximate(x: f64, max_den: i64) -> Option<Self> {
        if !x.is_finite() || x.abs() > f64::from(i16::MAX / 2) {
            return None;
        }
        let (mut p0, mut q0, mut p1, mut q1) = (0i64, 1i64, 1i64, 0i64);
        let mut rest = x;
        for _ in 0..32 {
            let a = rest.floor();
            let a_int = a as i64;
            let (p2, q2) = (a_int * p1 + p0, a_int * q1 + q0);
            if q2 > max_den {
                break;
            }
            (p0, q0, p1, q1) = (p1, q1, p2, q2);
            if ((p1 as f64) / (q1 as f64) - x).abs() <= 1e-9 {
                return Self::new(p1, q1);
            }
            let frac = rest - a;
            if frac.abs() < 1e-15 {
                break;
            }
            rest = 1.0 / frac;
        }
        (q1 != 0 && ((p1 as f64) / (q1 as f64) - x).abs() <= 1e-9)
            .then(|| Self::new(p1, q1))
            .flatten()
    }
}

impl Ord for Rational {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        (i64::from(self.num) * i64::from(other.den))
            .cmp(&(i64::from(other.num) * i64::from(self.den)))
    }
}

impl PartialOrd for Rational {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl fmt::Display for Rational {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.den == 1 {
            write!(f, "{}", self.num)
        } else {
            write!(f, "({}/{})", self.num, self.den)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reduces_and_normalises_sign() {
        assert_eq!(Rational::new(2, -4), Rational::new(-1, 2));
        assert_eq!(Rational::new(0, 5), Some(Rational::ZERO));
        assert_eq!(Rational::new(1, 0), None);
    }

    #[test]
    fn arithmetic() {
        let half = Rational::new(1, 2).unwrap();
        let third = Rational::new(1, 3).unwrap();
        assert_eq!(half.checked_add(third), Rational::new(5, 6));
        assert_eq!(half.checked_mul(third), Rational::new(1, 6));
        assert_eq!(half.neg().to_f64(), -0.5);
        assert!(Rational::new(2, 5).unwrap() < half);
        assert!(half.neg() < Rational::ZERO);
    }

    #[test]
    fn approximates_decimals() {
        assert_eq!(Rational::approximate(0.5, 1000), Rational::new(1, 2));
        assert_eq!(Rational::approximate(-1.5, 1000), Rational::new(-3, 2));
        assert_eq!(Rational::approximate(1.0 / 3.0, 1000), Rational::new(1, 3));
        assert_eq!(Rational::approximate(3.0, 1000), Some(Rational::integer(3)));
        assert_eq!(Rational::approximate(std::f64::consts::PI, 100), None);
    }
}
