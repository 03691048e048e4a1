//! Expressions and paths of the direct parser. The grammar's flat `expr`/`cond` sequence
//! (`prefix* ~ primary ~ (infix ~ prefix* ~ primary)*`) is read by the same precedence
//! climbing as `parser/expr.rs`, consuming operators as it meets them instead of from a list
//! of pairs; the binding powers are shared.

use super::Parser;
use super::words::Word;
use crate::ast::{BinaryOp, Expr, ExprKind, Ident, Path, PathSegment, Reduction, UnaryOp};
use crate::parser::expr::{NEG_POWER, NOT_POWER, is_comparison, power};

impl Parser<'_> {
    /// Whether an expression can start at `at` (a prefix operator or a primary).
    pub(super) fn starts_expr(&self, at: usize) -> bool {
        match self.byte(at) {
            b'-' | b'+' | b'$' | b'(' | b'"' | b'0'..=b'9' => true,
            b'.' => self.byte(at + 1).is_ascii_digit(),
            _ => {
                self.word_at(at).is_some_and(|(w, _)| w.is_name())
                    || matches!(
                        self.word_at(at),
                        Some((
                            Word::Builtin(_)
                                | Word::Sigma
                                | Word::Product
                                | Word::True
                                | Word::False
                                | Word::Time
                                | Word::Not,
                            _
                        ))
                    )
            }
        }
    }

    /// `expr = { prefix* ~ primary ~ (infix ~ prefix* ~ primary)* }`
    pub(super) fn expr(&mut self) -> Option<Expr> {
        self.flat(false)
    }

    /// `cond = { prefix* ~ primary ~ ((infix | op_eq) ~ prefix* ~ primary)* }`
    pub(super) fn cond(&mut self) -> Option<Expr> {
        self.flat(true)
    }

    /// One `expr` or `cond`. Where pest leaves the position: after an operator-free sequence,
    /// past the trivia that follows it (the `~` before the empty repetition); otherwise at the
    /// end of the last operand (the failed repetition restores it).
    pub(super) fn flat(&mut self, cond: bool) -> Option<Expr> {
        let outer = std::mem::replace(&mut self.infix_seen, false);
        let e = self.climb(0, cond)?;
        if !self.infix_seen {
            self.skip();
        }
        self.infix_seen = outer;
        Some(e)
    }

    /// Operands and operators binding at least as tightly as `min_power` (as `Builder::climb`).
    pub(super) fn climb(&mut self, min_power: u8, cond: bool) -> Option<Expr> {
        let mut lhs = self.unary(cond)?;
        loop {
            let at = self.next_token();
            let Some((op, len)) = self.infix_at(at, cond) else {
                break;
            };
            let own = power(op);
            if own < min_power {
                break;
            }
            self.pos = at + len;
            self.infix_seen = true;
            self.skip();
            // `^` is right-associative; everything else is left-associative.
            let rhs = self.climb(if op == BinaryOp::Pow { own } else { own + 1 }, cond)?;
            if is_comparison(op) && (is_comparison_node(&lhs) || is_comparison_node(&rhs)) {
                // "comparisons do not chain": the pest path reports it.
                return None;
            }
            lhs = Expr {
                span: lhs.span.to(rhs.span),
                kind: ExprKind::Binary {
                    op,
                    lhs: Box::new(lhs),
                    rhs: Box::new(rhs),
                },
            };
        }
        Some(lhs)
    }

    /// `infix` (or `op_eq` in a condition) at `at`: the operator and its length.
    /// `infix = @{ "<=" | ">=" | "<>" | '+' | '-' ~ !'>' | '*' | '/' | '^' | '<' | '>' |
    /// ^"AND" ~ !ident_char | ^"OR" ~ !ident_char }`
    pub(super) fn infix_at(&self, at: usize, cond: bool) -> Option<(BinaryOp, usize)> {
        let second = self.byte(at + 1);
        Some(match self.byte(at) {
            b'<' if second == b'=' => (BinaryOp::Le, 2),
            b'<' if second == b'>' => (BinaryOp::Ne, 2),
            b'<' => (BinaryOp::Lt, 1),
            b'>' if second == b'=' => (BinaryOp::Ge, 2),
            b'>' => (BinaryOp::Gt, 1),
            b'+' => (BinaryOp::Add, 1),
            b'-' if second != b'>' => (BinaryOp::Sub, 1),
            b'*' => (BinaryOp::Mul, 1),
            b'/' => (BinaryOp::Div, 1),
            b'^' => (BinaryOp::Pow, 1),
            b'=' if cond => (BinaryOp::Eq, 1),
            b'A' | b'a' | b'O' | b'o' => match self.word_at(at)? {
                (Word::And, end) => (BinaryOp::And, end - at),
                (Word::Or, end) => (BinaryOp::Or, end - at),
                _ => return None,
            },
            _ => return None,
        })
    }

    /// A primary, or a prefix operator applied to what binds tighter than it.
    /// `prefix = @{ '-' | '+' | ^"NOT" ~ !ident_char }`
    pub(super) fn unary(&mut self, cond: bool) -> Option<Expr> {
        let start = self.pos;
        let (op, own, end) = match self.byte(start) {
            b'-' => (UnaryOp::Neg, NEG_POWER, start + 1),
            b'+' => (UnaryOp::Plus, NEG_POWER, start + 1),
            b'N' | b'n' => match self.word_at(start)? {
                (Word::Not, end) => (UnaryOp::Not, NOT_POWER, end),
                _ => return self.primary(),
            },
            _ => return self.primary(),
        };
        self.pos = end;
        let op_span = self.span(start, end);
        self.skip();
        let operand = self.climb(own + 1, cond)?;
        Some(Expr {
            span: op_span.to(operand.span),
            kind: ExprKind::Unary {
                op,
                operand: Box::new(operand),
            },
        })
    }

    /// `primary = _{ number | reduce | path | derivative | '(' ~ cond ~ ')' | builtin_call |
    /// string | bool_lit | time }`
    pub(super) fn primary(&mut self) -> Option<Expr> {
        let start = self.pos;
        let kind = match self.byte(start) {
            b'0'..=b'9' => ExprKind::Number(self.number()?),
            b'.' if self.byte(start + 1).is_ascii_digit() => ExprKind::Number(self.number()?),
            // derivative = { '$' ~ path }
            b'$' => {
                self.pos += 1;
                self.skip();
                ExprKind::Derivative(self.path()?)
            }
            b'(' => {
                // A parenthesised condition: parentheses leave no node.
                self.pos += 1;
                self.skip();
                let inner = self.cond()?;
                self.skip();
                self.punct(b")")?;
                return Some(inner);
            }
            b'"' => ExprKind::String(self.string()?.value),
            _ => match self.word_at(start)? {
                // reduce = { reduce_name ~ '(' ~ expr ~ ')' }, tried before `path`: `PRODUCT`
                // is a name unless `(` follows it.
                (word @ (Word::Sigma | Word::Product), name_end)
                    if word == Word::Sigma || self.byte(self.trivia_end(name_end)) == b'(' =>
                {
                    self.pos = name_end;
                    self.skip();
                    self.punct(b"(")?;
                    self.skip();
                    let operand = self.expr()?;
                    self.skip();
                    self.punct(b")")?;
                    ExprKind::Reduce {
                        op: if word == Word::Sigma {
                            Reduction::Sigma
                        } else {
                            Reduction::Product
                        },
                        name_span: self.span(start, name_end),
                        operand: Box::new(operand),
                    }
                }
                (word, _) if word.is_name() => {
                    let path = self.path()?;
                    return Some(Expr {
                        span: path.span,
                        kind: ExprKind::Path(path),
                    });
                }
                // builtin_call = { builtin_name ~ '(' ~ (expr ~ (',' ~ expr)*)? ~ ')' }
                (Word::Builtin(function), name_end) => {
                    self.pos = name_end;
                    self.skip();
                    self.punct(b"(")?;
                    self.skip();
                    let args = if self.byte(self.pos) == b')' {
                        Vec::new()
                    } else {
                        let first = self.expr()?;
                        self.comma_list(first, Self::expr)?
                    };
                    self.skip();
                    self.punct(b")")?;
                    ExprKind::Call {
                        function,
                        name_span: self.span(start, name_end),
                        args,
                    }
                }
                (word @ (Word::True | Word::False), end) => {
                    self.pos = end;
                    ExprKind::Bool(word == Word::True)
                }
                (Word::Time, end) => {
                    self.pos = end;
                    ExprKind::Time
                }
                _ => return None,
            },
        };
        Some(Expr {
            kind,
            span: self.span_from(start),
        })
    }

    /// `number = @{ (ASCII_DIGIT+ ~ ('.' ~ ASCII_DIGIT*)? | '.' ~ ASCII_DIGIT+) ~
    /// (^"e" ~ ('+' | '-')? ~ ASCII_DIGIT+)? }`; `None` for a value that is not finite (the
    /// pest path reports it).
    pub(super) fn number(&mut self) -> Option<f64> {
        let start = self.pos;
        let digits = |p: &Self, mut at: usize| {
            while p.byte(at).is_ascii_digit() {
                at += 1;
            }
            at
        };
        let mut end = digits(self, start);
        if self.byte(end) == b'.' {
            end = digits(self, end + 1);
        }
        if matches!(self.byte(end), b'e' | b'E') {
            let mut at = end + 1;
            if matches!(self.byte(at), b'+' | b'-') {
                at += 1;
            }
            if self.byte(at).is_ascii_digit() {
                end = digits(self, at);
            }
        }
        let value: f64 = self.text[start..end].parse().ok()?;
        self.pos = end;
        value.is_finite().then_some(value)
    }

    /// `path = { segment ~ indices? ~ ('.' ~ segment ~ indices?)* }`
    pub(super) fn path(&mut self) -> Option<Path> {
        let start = self.pos;
        let mut segments = vec![self.segment()?];
        loop {
            // After each segment: `~ indices?`, and after the first also the `~` before the
            // repetition; a later segment's `indices?` ends its repetition item.
            self.skip();
            if self.byte(self.pos) == b'(' {
                let segment = segments
                    .last_mut()
                    .expect("invariant: a segment was pushed");
                self.indices(segment)?;
                if segments.len() == 1 {
                    self.skip();
                }
            }
            let next = self.next_token();
            if self.byte(next) != b'.' {
                break;
            }
            self.pos = next + 1;
            self.skip();
            segments.push(self.segment()?);
        }
        Some(Path {
            segments,
            span: self.span_from(start),
        })
    }

    /// `segment = @{ name_body }`: one name.
    pub(super) fn segment(&mut self) -> Option<PathSegment> {
        let name: Ident = self.ident()?;
        Some(PathSegment {
            span: name.span,
            name,
            indices: Vec::new(),
        })
    }

    /// `indices = { '(' ~ expr ~ (',' ~ expr)* ~ ')' }`, added to `segment`.
    pub(super) fn indices(&mut self, segment: &mut PathSegment) -> Option<()> {
        let start = self.pos;
        self.punct(b"(")?;
        self.skip();
        let first = self.expr()?;
        let indices = self.comma_list(first, Self::expr)?;
        self.skip();
        self.punct(b")")?;
        segment.span = segment.span.to(self.span_from(start));
        segment.indices = indices;
        Some(())
    }
}

fn is_comparison_node(e: &Expr) -> bool {
    matches!(e.kind, ExprKind::Binary { op, .. } if is_comparison(op))
}
