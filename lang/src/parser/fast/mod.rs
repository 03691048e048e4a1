//! The direct parser: the fast path for files without syntax errors. It reads the pre-scanned
//! text byte by byte and builds the syntax tree in one pass — no pest token queue, no `Pair`
//! walk — which makes a whole-file parse several times faster than the grammar alone.
//!
//! It is a hand translation of `grammar.pest` and must give *exactly* the tree the pest path
//! gives, spans included, or nothing. Three rules make that checkable:
//!
//! * **Same positions.** Every `~` of a non-atomic rule is a [`Parser::skip`] of whitespace and
//!   comments, every `e*` a loop that peeks past trivia and commits only when `e` can start,
//!   exactly as pest's generated code moves its position. A rule's span is then `start..pos`
//!   with trailing whitespace trimmed, as `Builder::span` trims pest's spans (trailing comments
//!   stay in, as they do there).
//! * **Same choices.** Where the grammar has an ordered choice, the direct parser picks the
//!   alternative from the next word or byte, and only where every earlier alternative cannot
//!   match there (reserved words are never names; `CONTINUE FOR` vs `CONTINUE UNTIL`; a `UNIT`
//!   attribute needs `=`; a contextual `DEFAULT`/`LOWER`/`UPPER` is an attribute only when an
//!   expression follows, else the name of the next declaration, where pest backtracks; a
//!   `SAMPLE`/`CONTROL` word starts a specification only when a path and `:=` follow, else the
//!   next controller item; `PRODUCT` is the reduction only when `(` follows).
//! * **Give up instead of guessing.** Anything the pest path would reject, recover from, or
//!   report (a diagnostic of the tree builder: blocks nested too deeply, chained comparisons, a
//!   number out of range) makes [`parse_file`] return `None`, and the caller runs the pest
//!   grammar and its recovering driver as before. So diagnostics never come from here.
//!
//! The tests compare both paths on the examples, the standard library, the corpus, the
//! benchmark model and randomly mutated files (`tests/fast_path.rs`).

mod expr;
mod items;
mod process;
mod words;

use super::build::MAX_BLOCK_DEPTH;
use crate::ast::{Ident, Item, StringLit};
use crate::source::FileId;
use crate::span::Span;
use words::{Word, classify};

/// Parses the whole (pre-scanned) `text` as the `file` rule, or `None` if the pest path must
/// decide (a syntax error, or a file whose tree the builder would report on).
pub(super) fn parse_file(file: FileId, text: &str) -> Option<Vec<Item>> {
    let mut p = Parser {
        text,
        bytes: text.as_bytes(),
        pos: 0,
        file,
        depth: 0,
        infix_seen: false,
    };
    // file = { SOI ~ item* ~ EOI }
    p.skip();
    let items = p.rep(Parser::starts_item, Parser::item)?;
    p.skip();
    (p.pos == p.bytes.len()).then_some(items)
}

/// The parser state: the text and the position pest would be at.
struct Parser<'t> {
    text: &'t str,
    bytes: &'t [u8],
    pos: usize,
    file: FileId,
    /// Nesting of `FOR`/`IF`/`WITHIN`/`SEQUENCE`/`RESET` bodies (as `Builder` counts it).
    depth: u32,
    /// The expression being parsed has consumed an infix operator (its span then ends at its
    /// last operand, not after the trivia that follows it; see [`Parser::expr`]).
    infix_seen: bool,
}

/// The characters that `Builder::span` trims from the end of a span.
fn is_trimmed(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\r' | b'\n')
}

/// `ident_char` of the grammar.
fn is_word_byte(b: u8) -> bool {
    b.is_ascii_alphanumeric() || b == b'_'
}

impl<'t> Parser<'t> {
    /// The byte at `at`, or 0 past the end (0 starts no token).
    fn byte(&self, at: usize) -> u8 {
        self.bytes.get(at).copied().unwrap_or(0)
    }

    /// The end of the whitespace and comments starting at `at` (the grammar's implicit
    /// `(WHITESPACE | COMMENT)*`). An unterminated `{` is not a comment: it stays, and no rule
    /// can start there.
    fn trivia_end(&self, mut at: usize) -> usize {
        let bytes = self.bytes;
        while let Some(&b) = bytes.get(at) {
            match b {
                b'\t'..=b' ' => at += 1,
                b'#' => {
                    at = bytes[at..]
                        .iter()
                        .position(|&c| c == b'\n')
                        .map_or(bytes.len(), |n| at + n);
                }
                b'{' => match bytes[at..].iter().position(|&c| c == b'}') {
                    Some(n) => at += n + 1,
                    None => break,
                },
                _ => break,
            }
        }
        at
    }

    /// Moves past whitespace and comments (one `~` of the grammar).
    fn skip(&mut self) {
        self.pos = self.trivia_end(self.pos);
    }

    /// Where the next token starts, without moving.
    fn next_token(&self) -> usize {
        self.trivia_end(self.pos)
    }

    /// The word starting at `at` (a name or reserved word) and its end.
    fn word_at(&self, at: usize) -> Option<(Word, usize)> {
        let b = self.byte(at);
        if !(b.is_ascii_alphabetic() || b == b'_') {
            return None;
        }
        let len = self.bytes[at..]
            .iter()
            .position(|&c| !is_word_byte(c))
            .unwrap_or(self.bytes.len() - at);
        Some((classify(&self.bytes[at..at + len]), at + len))
    }

    /// The word at the current position.
    fn word(&self) -> Option<Word> {
        self.word_at(self.pos).map(|(w, _)| w)
    }

    /// Consumes the reserved word `expected` (a `kw_*` token); `None` if another token is here.
    fn eat(&mut self, expected: Word) -> Option<()> {
        let (word, end) = self.word_at(self.pos)?;
        (word == expected).then(|| self.pos = end)
    }

    /// Consumes the literal `expected` (`;`, `=`, `:=`, `->`, …).
    fn punct(&mut self, expected: &[u8]) -> Option<()> {
        self.bytes[self.pos..]
            .starts_with(expected)
            .then(|| self.pos += expected.len())
    }

    /// The span `start..end`, trimmed as `Builder::span` trims pest's spans.
    fn span(&self, start: usize, mut end: usize) -> Span {
        while end > start && is_trimmed(self.bytes[end - 1]) {
            end -= 1;
        }
        Span::new(self.file, start, end)
    }

    /// The span from `start` to the current position.
    fn span_from(&self, start: usize) -> Span {
        self.span(start, self.pos)
    }

    /// `ident`: a word that is not reserved (a name or a contextual keyword).
    fn ident(&mut self) -> Option<Ident> {
        let start = self.pos;
        let (word, end) = self.word_at(start)?;
        if !word.is_name() {
            return None;
        }
        self.pos = end;
        Some(Ident {
            name: self.text[start..end].to_owned(),
            span: self.span(start, end),
        })
    }

    /// `string`: `"…"` on one line, `""` standing for a quote.
    fn string(&mut self) -> Option<StringLit> {
        let start = self.pos;
        if self.byte(start) != b'"' {
            return None;
        }
        let mut at = start + 1;
        let mut doubled = false;
        loop {
            match self.bytes.get(at)? {
                b'"' if self.byte(at + 1) == b'"' => {
                    doubled = true;
                    at += 2;
                }
                b'"' => break,
                b'\n' => return None,
                _ => at += 1,
            }
        }
        let body = &self.text[start + 1..at];
        self.pos = at + 1;
        Some(StringLit {
            value: if doubled {
                body.replace("\"\"", "\"")
            } else {
                body.to_owned()
            },
            span: self.span_from(start),
        })
    }

    /// `item*`-style repetition: items while `starts` says one can begin at the next token.
    /// The caller has skipped the trivia before the first one (the `~` in front of `e*`).
    /// With no items the position stays after that trivia; otherwise it ends at the last
    /// item's end, as pest restores it after the failed attempt at one more.
    fn rep<T>(
        &mut self,
        starts: fn(&Self, usize) -> bool,
        mut item: impl FnMut(&mut Self) -> Option<T>,
    ) -> Option<Vec<T>> {
        let mut items = Vec::new();
        loop {
            let next = self.next_token();
            if !starts(self, next) {
                return Some(items);
            }
            self.pos = next;
            items.push(item(self)?);
        }
    }

    /// A nested block body (depth-limited as `Builder::block`; too deep is the pest path's
    /// diagnostic).
    fn block<T>(
        &mut self,
        starts: fn(&Self, usize) -> bool,
        item: impl FnMut(&mut Self) -> Option<T>,
    ) -> Option<Vec<T>> {
        if self.depth >= MAX_BLOCK_DEPTH {
            return None;
        }
        self.depth += 1;
        let items = self.rep(starts, item)?;
        self.depth -= 1;
        Some(items)
    }

    /// `(',' ~ e)*` after a first `e`, preceded by its `~`.
    fn comma_list<T>(
        &mut self,
        first: T,
        mut item: impl FnMut(&mut Self) -> Option<T>,
    ) -> Option<Vec<T>> {
        let mut items = vec![first];
        self.skip();
        loop {
            let next = self.next_token();
            if self.byte(next) != b',' {
                return Some(items);
            }
            self.pos = next + 1;
            self.skip();
            items.push(item(self)?);
        }
    }

    fn starts_name(&self, at: usize) -> bool {
        self.word_at(at).is_some_and(|(w, _)| w.is_name())
    }
}
