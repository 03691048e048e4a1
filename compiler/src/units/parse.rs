//! Recursive-descent parser for unit strings (grammar in the module doc of `units`).
//!
//! Nesting is limited (32 parentheses) so hostile input cannot exhaust the stack.

use super::rational::Rational;
use super::symbols::{lookup, suggest};
use super::{Unit, UnitError};

const MAX_DEPTH: usize = 32;

pub(super) fn parse(text: &str) -> Result<Unit, UnitError> {
    let trimmed = text.trim();
    if trimmed.is_empty() || trimmed == "-" {
        return Ok(Unit::DIMENSIONLESS);
    }
    let mut parser = Parser { text, pos: 0 };
    parser.skip_ws();
    let factor = parser.product(0)?;
    parser.skip_ws();
    if let Some(c) = parser.peek() {
        return Err(parser.syntax(format!("unexpected '{c}'")));
    }
    Ok(factor.unit)
}

struct Parser<'a> {
    text: &'a str,
    pos: usize,
}

/// One parsed factor and, if it is a lone affine symbol, where that symbol was.
struct Factor {
    unit: Unit,
    affine_at: Option<(String, usize)>,
}

impl Factor {
    fn linear(self) -> Result<Unit, UnitError> {
        match self.affine_at {
            Some((symbol, at)) => Err(UnitError::AffineInCompound { symbol, at }),
            None => Ok(self.unit),
        }
    }
}

fn is_symbol_char(c: char) -> bool {
    c.is_alphabetic() || matches!(c, '°' | '%' | 'µ' | 'Ω')
}

impl Parser<'_> {
    fn peek(&self) -> Option<char> {
        self.text[self.pos..].chars().next()
    }

    fn peek_second(&self) -> Option<char> {
        self.text[self.pos..].chars().nth(1)
    }

    fn bump(&mut self) -> Option<char> {
        let c = self.peek()?;
        self.pos += c.len_utf8();
        Some(c)
    }

    fn skip_ws(&mut self) -> bool {
        let start = self.pos;
        while self.peek().is_some_and(char::is_whitespace) {
            self.bump();
        }
        self.pos > start
    }

    fn syntax(&self, message: String) -> UnitError {
        UnitError::Syntax {
            at: self.pos,
            message,
        }
    }

    fn starts_atom(&self) -> bool {
        self.peek()
            .is_some_and(|c| c == '(' || c.is_ascii_digit() || is_symbol_char(c))
    }

    fn product(&mut self, depth: usize) -> Result<Factor, UnitError> {
        let first = self.power(depth)?;
        let mut had_space = self.skip_ws();
        if !(self.starts_atom() || matches!(self.peek(), Some('*' | '.' | '·' | '/'))) {
            // A lone factor may be affine (`degC`, `(degC)`).
            return Ok(first);
        }
        let mut acc = first.linear()?;
        loop {
            had_space |= self.skip_ws();
            let divide = match self.peek() {
                Some('*' | '.' | '·') => {
                    self.bump();
                    false
                }
                Some('/') => {
                    self.bump();
                    true
                }
                _ if had_space && self.starts_atom() => false,
                _ => break,
            };
            self.skip_ws();
            let rhs = self.power(depth)?.linear()?;
            had_space = false;
            acc = if divide {
                acc.checked_div(&rhs)?
            } else {
                acc.checked_mul(&rhs)?
            };
        }
        Ok(Factor {
            unit: acc,
            affine_at: None,
        })
    }

    fn power(&mut self, depth: usize) -> Result<Factor, UnitError> {
        let base = self.atom(depth)?;
        let before_space = self.pos;
        self.skip_ws();
        let caret = match (self.peek(), self.peek_second()) {
            (Some('^'), _) => 1,
            (Some('*'), Some('*')) => 2,
            _ => {
                // Leave the whitespace for `product`: it may mean multiplication.
                self.pos = before_space;
                return Ok(base);
            }
        };
        for _ in 0..caret {
            self.bump();
        }
        self.skip_ws();
        let exponent = self.exponent()?;
        Ok(Factor {
            unit: base.linear()?.checked_pow(exponent)?,
            affine_at: None,
        })
    }

    fn atom(&mut self, depth: usize) -> Result<Factor, UnitError> {
        match self.peek() {
            Some('(') => {
                if depth >= MAX_DEPTH {
                    return Err(self.syntax("parentheses nested too deeply".into()));
                }
                self.bump();
                self.skip_ws();
                let inner = self.product(depth + 1)?;
                self.skip_ws();
                if self.bump() != Some(')') {
                    return Err(self.syntax("expected ')'".into()));
                }
                Ok(inner)
            }
            Some(c) if c.is_ascii_digit() => {
                let at = self.pos;
                let value = self.number()?;
                if !(value.is_finite() && value > 0.0) {
                    return Err(UnitError::Syntax {
                        at,
                        message: "numeric factors must be positive".into(),
                    });
                }
                Ok(Factor {
                    unit: Unit::new(super::Dimension::DIMENSIONLESS, value),
                    affine_at: None,
                })
            }
            Some(c) if is_symbol_char(c) => self.symbol(),
            Some(c) => Err(self.syntax(format!(
                "expected a unit symbol, a number or '(', found '{c}'"
            ))),
            None => Err(self.syntax("expected a unit symbol, a number or '('".into())),
        }
    }

    fn symbol(&mut self) -> Result<Factor, UnitError> {
        let at = self.pos;
        while self.peek().is_some_and(is_symbol_char) {
            self.bump();
        }
        let name = &self.text[at..self.pos];
        let (symbol, prefix) = lookup(name).ok_or_else(|| UnitError::UnknownSymbol {
            symbol: name.to_string(),
            at,
            suggestion: suggest(name),
        })?;
        let unit = Unit {
            dimension: symbol.dimension,
            scale: symbol.scale * prefix,
            offset: symbol.offset,
        };
        // `m3`, `s-1`: an integer exponent glued to the symbol.
        let glued = match (self.peek(), self.peek_second()) {
            (Some(c), _) if c.is_ascii_digit() => true,
            (Some('-' | '+'), Some(d)) if d.is_ascii_digit() => true,
            _ => false,
        };
        let affine_at = (symbol.offset != 0.0).then(|| (name.to_string(), at));
        if !glued {
            return Ok(Factor { unit, affine_at });
        }
        if let Some((symbol, at)) = affine_at {
            return Err(UnitError::AffineInCompound { symbol, at });
        }
        let start = self.pos;
        if matches!(self.peek(), Some('-' | '+')) {
            self.bump();
        }
        while self.peek().is_some_and(|c| c.is_ascii_digit()) {
            self.bump();
        }
        let text = &self.text[start..self.pos];
        let power: i16 = text.parse().map_err(|_| UnitError::BadExponent {
            text: text.to_string(),
            at: start,
        })?;
        Ok(Factor {
            unit: unit.checked_pow(Rational::integer(power))?,
            affine_at: None,
        })
    }

    /// A decimal number with optional fraction and `e` exponent.
    fn number(&mut self) -> Result<f64, UnitError> {
        let start = self.pos;
        while self.peek().is_some_and(|c| c.is_ascii_digit()) {
            self.bump();
        }
        if self.peek() == Some('.') && self.peek_second().is_some_and(|c| c.is_ascii_digit()) {
            self.bump();
            while self.peek().is_some_and(|c| c.is_ascii_digit()) {
                self.bump();
            }
        }
        if matches!(self.peek(), Some('e' | 'E')) {
            let save = self.pos;
            self.bump();
            if matches!(self.peek(), Some('-' | '+')) {
                self.bump();
            }
            if self.peek().is_some_and(|c| c.is_ascii_digit()) {
                while self.peek().is_some_and(|c| c.is_ascii_digit()) {
                    self.bump();
                }
            } else {
                self.pos = save;
            }
        }
        let text = &self.text[start..self.pos];
        text.parse().map_err(|_| UnitError::Syntax {
            at: start,
            message: format!("invalid number '{text}'"),
        })
    }

    /// `±int`, `±decimal` or `(±int/int)` / `(±decimal)`.
    fn exponent(&mut self) -> Result<Rational, UnitError> {
        let start = self.pos;
        let parenthesised = self.peek() == Some('(');
        if parenthesised {
            self.bump();
            self.skip_ws();
        }
        let value = self.signed_number()?;
        let mut rational = Rational::approximate(value, 1000);
        if parenthesised {
            self.skip_ws();
            if self.peek() == Some('/') {
                self.bump();
                self.skip_ws();
                let den = self.signed_number()?;
                rational = match (value.fract() == 0.0, den.fract() == 0.0) {
                    (true, true) => Rational::new(value as i64, den as i64),
                    _ => None,
                };
            }
            self.skip_ws();
            if self.bump() != Some(')') {
                return Err(self.syntax("expected ')' after the exponent".into()));
            }
        }
        rational.ok_or_else(|| UnitError::BadExponent {
            text: self.text[start..self.pos].to_string(),
            at: start,
        })
    }

    fn signed_number(&mut self) -> Result<f64, UnitError> {
        let negative = match self.peek() {
            Some('-') => {
                self.bump();
                true
            }
            Some('+') => {
                self.bump();
                false
            }
            _ => false,
        };
        if !self.peek().is_some_and(|c| c.is_ascii_digit()) {
            return Err(UnitError::BadExponent {
                text: self.text[self.pos..].to_string(),
                at: self.pos,
            });
        }
        let value = self.number()?;
        Ok(if negative { -value } else { value })
    }
}
