//! A small hand-written tokenizer used around the pest grammar, never instead of it:
//!
//! * [`prescan`] runs before parsing. It reports what pest would only see as a confusing
//!   failure — unterminated `{` comments and strings, characters that cannot start a token —
//!   and blanks them (same byte length) so the grammar can carry on and report later errors.
//!   It also bounds nesting (parentheses, runs of prefix operators, operators per statement) so
//!   that no later recursion can overflow the stack.
//! * [`Tokens`] walks tokens from any offset, skipping whitespace and comments; the recovering
//!   driver uses it to find statement and section boundaries and to name the token found at an
//!   error.

use crate::diagnostic::{Diagnostic, codes};
use crate::source::FileId;
use crate::span::Span;
use std::borrow::Cow;

/// Deepest parenthesis nesting accepted.
pub(crate) const MAX_PAREN_DEPTH: u32 = 64;
/// Longest run of prefix operators (`- - x`, `NOT NOT b`) accepted.
pub(crate) const MAX_PREFIX_RUN: u32 = 64;
/// Most infix operators in one statement (each one nests the expression tree one level).
pub(crate) const MAX_OPERATORS_PER_STATEMENT: u32 = 1000;

/// At most this many invalid-character runs are reported (all are blanked).
const MAX_INVALID_CHARACTER_REPORTS: u32 = 100;

/// The text after the pre-scan.
pub(crate) struct Scanned<'t> {
    text: Cow<'t, str>,
    /// Nesting exceeded a limit; the file is not parsed.
    pub(crate) too_deep: bool,
}

impl Scanned<'_> {
    pub(crate) fn text(&self) -> &str {
        &self.text
    }
}

/// Byte classes of the pre-scan: one table lookup per byte instead of a chain of tests.
const IDENT_BYTE: u8 = 1;
const PUNCT_BYTE: u8 = 2;
const BYTE_CLASS: [u8; 256] = {
    let mut table = [0u8; 256];
    let mut b = 0;
    while b < 256 {
        let c = b as u8;
        if c.is_ascii_alphanumeric() || c == b'_' {
            table[b] = IDENT_BYTE;
        }
        b += 1;
    }
    let punct = b"(),;:=+-*/^<>.$";
    let mut i = 0;
    while i < punct.len() {
        table[punct[i] as usize] = PUNCT_BYTE;
        i += 1;
    }
    table
};

fn is_ident_byte(b: u8) -> bool {
    BYTE_CLASS[b as usize] == IDENT_BYTE
}

fn is_punct(b: u8) -> bool {
    BYTE_CLASS[b as usize] == PUNCT_BYTE
}

/// Scans `text`, pushing lexical diagnostics, and returns the repaired text.
pub(crate) fn prescan<'t>(file: FileId, text: &'t str, diags: &mut Vec<Diagnostic>) -> Scanned<'t> {
    let bytes = text.as_bytes();
    let mut blanks: Vec<(usize, usize)> = Vec::new();
    let mut limits = Limits::default();
    let mut too_deep = false;
    let mut invalid_runs = 0u32;
    // A byte-order mark is blanked (the grammar's whitespace is ASCII only).
    let mut i = if text.starts_with('\u{feff}') {
        blanks.push((0, 3));
        3
    } else {
        0
    };
    while i < bytes.len() {
        let b = bytes[i];
        match b {
            // The grammar's whitespace: space and \t..=\r (tab, newline, vertical tab, form feed, CR).
            b' ' | b'\t'..=b'\r' => i += 1,
            b'#' => i = memchr_or_end(bytes, i, b'\n'),
            b'{' => match bytes[i..].iter().position(|&c| c == b'}') {
                Some(len) => i += len + 1,
                None => {
                    diags.push(
                        Diagnostic::error(
                            codes::UNTERMINATED_COMMENT,
                            Span::new(file, i, i + 1),
                            "unterminated comment",
                        )
                        .with_label("this '{' is never closed")
                        .with_hint("close the comment with '}'"),
                    );
                    blanks.push((i, bytes.len()));
                    i = bytes.len();
                }
            },
            b'"' => {
                i = scan_string(file, bytes, i, diags, &mut blanks);
                limits.other_token();
            }
            _ if is_ident_byte(b) => {
                let start = i;
                while i < bytes.len() && is_ident_byte(bytes[i]) {
                    i += 1;
                }
                let word = &bytes[start..i];
                match word.len() {
                    3 if word.eq_ignore_ascii_case(b"NOT") => limits.prefix_operator(),
                    3 if word.eq_ignore_ascii_case(b"AND") => limits.infix_operator(),
                    2 if word.eq_ignore_ascii_case(b"OR") => limits.infix_operator(),
                    _ => limits.other_token(),
                }
            }
            _ if is_punct(b) => {
                match b {
                    b'(' => limits.open_paren(),
                    b')' => limits.close_paren(),
                    b';' => limits.end_statement(),
                    b'+' | b'-' => limits.sign(),
                    // `:=` is not an operator.
                    b'=' if i > 0 && bytes[i - 1] == b':' => limits.other_token(),
                    b'*' | b'/' | b'^' | b'<' | b'>' | b'=' => limits.infix_operator(),
                    _ => limits.other_token(),
                }
                i += 1;
            }
            _ => {
                let start = i;
                i = invalid_run_end(text, i);
                invalid_runs += 1;
                if invalid_runs <= MAX_INVALID_CHARACTER_REPORTS {
                    diags.push(invalid_character(file, text, start, i));
                }
                blanks.push((start, i));
            }
        }
        if let Some(kind) = limits.exceeded.take() {
            let at = i.saturating_sub(1);
            diags.push(
                Diagnostic::error(codes::NESTING_TOO_DEEP, Span::new(file, at, at + 1), kind)
                    .with_label("nesting limit exceeded here")
                    .with_hint("split the expression, e.g. with intermediate variables"),
            );
            too_deep = true;
            break;
        }
    }
    Scanned {
        text: repair(text, &blanks),
        too_deep,
    }
}

/// Scans the string literal starting at `start` (a `"`); returns the offset after it. An
/// unterminated string is reported and repaired to `""` (or blanked when there is no room).
fn scan_string(
    file: FileId,
    bytes: &[u8],
    start: usize,
    diags: &mut Vec<Diagnostic>,
    blanks: &mut Vec<(usize, usize)>,
) -> usize {
    let mut i = start + 1;
    loop {
        match bytes.get(i) {
            Some(b'"') if bytes.get(i + 1) == Some(&b'"') => i += 2,
            Some(b'"') => return i + 1,
            Some(b'\n') | None => {
                diags.push(
                    Diagnostic::error(
                        codes::UNTERMINATED_STRING,
                        Span::new(file, start, i),
                        "unterminated string",
                    )
                    .with_label("this string is not closed on its line")
                    .with_hint("add the closing '\"' (write \"\" for a quote inside a string)"),
                );
                // Keep an empty string `""` in place when there is room.
                if i - start >= 2 {
                    blanks.push((start + 2, i));
                    blanks.push((usize::MAX, start + 1)); // marker: make a quote
                } else {
                    blanks.push((start, i));
                }
                return i;
            }
            Some(_) => i += 1,
        }
    }
}

/// The end of a run of characters that cannot start a token, beginning at `start`.
fn invalid_run_end(text: &str, start: usize) -> usize {
    let bytes = text.as_bytes();
    let mut i = start + 1; // always make progress
    while i < bytes.len() {
        let c = bytes[i];
        if c.is_ascii_whitespace() || is_ident_byte(c) || is_punct(c) || b"#{\"".contains(&c) {
            break;
        }
        i += 1;
    }
    while !text.is_char_boundary(i) {
        i += 1;
    }
    i
}

fn invalid_character(file: FileId, text: &str, start: usize, end: usize) -> Diagnostic {
    let shown: String = text[start..end].chars().take(8).collect();
    Diagnostic::error(
        codes::INVALID_CHARACTER,
        Span::new(file, start, end),
        format!("invalid character {shown:?}"),
    )
    .with_label("cannot start a token")
    .with_hint(
        "names are ASCII letters, digits and '_'; non-ASCII text belongs in strings or comments",
    )
}

/// Applies the blanking (`(start, end)` → spaces; `(usize::MAX, at)` → a quote at `at`).
fn repair<'t>(text: &'t str, blanks: &[(usize, usize)]) -> Cow<'t, str> {
    if blanks.is_empty() {
        return Cow::Borrowed(text);
    }
    let mut repaired = text.as_bytes().to_vec();
    for &(s, e) in blanks {
        if s == usize::MAX {
            repaired[e] = b'"';
        } else {
            repaired[s..e].fill(b' ');
        }
    }
    Cow::Owned(
        String::from_utf8(repaired).expect("invariant: blanking whole characters keeps UTF-8"),
    )
}

fn memchr_or_end(bytes: &[u8], from: usize, needle: u8) -> usize {
    bytes[from..]
        .iter()
        .position(|&c| c == needle)
        .map_or(bytes.len(), |p| from + p)
}

/// Nesting bookkeeping of the pre-scan.
#[derive(Default)]
struct Limits {
    paren_depth: u32,
    prefix_run: u32,
    operators: u32,
    /// Set (once) when a limit is exceeded.
    exceeded: Option<&'static str>,
    /// The previous token can end an operand, so a sign is infix.
    after_operand: bool,
}

impl Limits {
    fn open_paren(&mut self) {
        self.paren_depth += 1;
        self.prefix_run = 0;
        self.after_operand = false;
        if self.paren_depth > MAX_PAREN_DEPTH {
            self.exceeded = Some("parentheses nested too deeply");
        }
    }
    fn close_paren(&mut self) {
        self.paren_depth = self.paren_depth.saturating_sub(1);
        self.after_operand = true;
    }
    fn end_statement(&mut self) {
        self.operators = 0;
        self.prefix_run = 0;
        self.after_operand = false;
    }
    fn sign(&mut self) {
        if self.after_operand {
            self.infix_operator();
        } else {
            self.prefix_operator();
        }
    }
    fn prefix_operator(&mut self) {
        self.prefix_run += 1;
        self.after_operand = false;
        if self.prefix_run > MAX_PREFIX_RUN {
            self.exceeded = Some("too many prefix operators in a row");
        }
    }
    fn infix_operator(&mut self) {
        self.operators += 1;
        self.prefix_run = 0;
        self.after_operand = false;
        if self.operators > MAX_OPERATORS_PER_STATEMENT {
            self.exceeded = Some("too many operators in one statement");
        }
    }
    fn other_token(&mut self) {
        self.prefix_run = 0;
        self.after_operand = true;
    }
}

/// The kinds of [`Token`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum TokenKind {
    /// A name or keyword.
    Word,
    /// A number literal.
    Number,
    /// A string literal.
    Str,
    /// Punctuation (`:=`, `->`, `<=`, `>=` and `<>` are one token).
    Punct,
}

/// A token found by [`Tokens`].
#[derive(Clone, Copy, Debug)]
pub(crate) struct Token {
    pub(crate) kind: TokenKind,
    pub(crate) start: usize,
    pub(crate) end: usize,
    /// The token starts the first token of its line.
    pub(crate) line_start: bool,
}

impl Token {
    pub(crate) fn text<'t>(&self, text: &'t str) -> &'t str {
        &text[self.start..self.end]
    }
}

/// Tokens of (pre-scanned) text from a byte offset, skipping whitespace and comments.
pub(crate) struct Tokens<'t> {
    text: &'t str,
    pos: usize,
    newline_seen: bool,
}

impl<'t> Tokens<'t> {
    pub(crate) fn new(text: &'t str, pos: usize) -> Tokens<'t> {
        let newline_seen = pos == 0 || text.as_bytes().get(pos.wrapping_sub(1)) == Some(&b'\n');
        Tokens {
            text,
            pos,
            newline_seen,
        }
    }

    /// Offset of the next token (or the end of the text), after skipping trivia.
    pub(crate) fn skip_trivia(&mut self) -> usize {
        let bytes = self.text.as_bytes();
        while self.pos < bytes.len() {
            match bytes[self.pos] {
                b'\n' => {
                    self.newline_seen = true;
                    self.pos += 1;
                }
                b' ' | b'\t' | b'\r' | 0x0b | 0x0c => self.pos += 1,
                b'#' => self.pos = memchr_or_end(bytes, self.pos, b'\n'),
                b'{' => {
                    let end = memchr_or_end(bytes, self.pos, b'}');
                    if bytes[self.pos..end].contains(&b'\n') {
                        self.newline_seen = true;
                    }
                    self.pos = (end + 1).min(bytes.len());
                }
                0xEF if self.text[self.pos..].starts_with('\u{feff}') => self.pos += 3,
                _ => break,
            }
        }
        self.pos
    }
}

impl Iterator for Tokens<'_> {
    type Item = Token;

    fn next(&mut self) -> Option<Token> {
        let start = self.skip_trivia();
        let bytes = self.text.as_bytes();
        let b = *bytes.get(start)?;
        let line_start = std::mem::replace(&mut self.newline_seen, false);
        let (kind, end) = if b.is_ascii_alphabetic() || b == b'_' {
            let mut e = start;
            while e < bytes.len() && is_ident_byte(bytes[e]) {
                e += 1;
            }
            (TokenKind::Word, e)
        } else if b.is_ascii_digit()
            || (b == b'.' && bytes.get(start + 1).is_some_and(u8::is_ascii_digit))
        {
            let mut e = start;
            while e < bytes.len() {
                let c = bytes[e];
                let exponent_sign = (c == b'+' || c == b'-')
                    && matches!(bytes[e - 1], b'e' | b'E')
                    && bytes.get(e + 1).is_some_and(u8::is_ascii_digit);
                if !(is_ident_byte(c) || c == b'.' || exponent_sign) {
                    break;
                }
                e += 1;
            }
            (TokenKind::Number, e)
        } else if b == b'"' {
            let mut e = start + 1;
            while e < bytes.len() && bytes[e] != b'\n' {
                if bytes[e] == b'"' {
                    if bytes.get(e + 1) == Some(&b'"') {
                        e += 2;
                        continue;
                    }
                    e += 1;
                    break;
                }
                e += 1;
            }
            (TokenKind::Str, e)
        } else {
            let two = &self.text[start..(start + 2).min(bytes.len())];
            let len = if [":=", "->", "<=", ">=", "<>"].contains(&two) {
                2
            } else {
                let mut l = 1;
                while !self.text.is_char_boundary(start + l) {
                    l += 1;
                }
                l
            };
            (TokenKind::Punct, start + len)
        };
        self.pos = end;
        Some(Token {
            kind,
            start,
            end,
            line_start,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scan(text: &str) -> (String, Vec<Diagnostic>, bool) {
        let mut diags = Vec::new();
        let s = prescan(FileId(0), text, &mut diags);
        (s.text().to_owned(), diags, s.too_deep)
    }

    #[test]
    fn clean_text_is_borrowed_unchanged() {
        let (t, d, deep) = scan("MODEL M { c } # x\nEND");
        assert_eq!(t, "MODEL M { c } # x\nEND");
        assert!(d.is_empty() && !deep);
    }

    #[test]
    fn unterminated_string_becomes_empty_string() {
        let (t, d, _) = scan("UNIT = \"kmol\nEND");
        assert_eq!(t, "UNIT = \"\"   \nEND");
        assert_eq!(d[0].code, codes::UNTERMINATED_STRING);
    }

    #[test]
    fn invalid_characters_are_blanked_as_one_run() {
        let (t, d, _) = scan("x = a @@é b;");
        assert_eq!(t.len(), "x = a @@é b;".len());
        assert_eq!(d.len(), 1);
        assert_eq!(d[0].code, codes::INVALID_CHARACTER);
    }

    #[test]
    fn deep_parentheses_and_sign_runs_are_limited() {
        assert!(scan(&"(".repeat(65)).2);
        assert!(!scan(&format!("{}x{}", "(".repeat(64), ")".repeat(64))).2);
        assert!(scan(&format!("x = {}y;", "- ".repeat(65))).2);
        assert!(!scan(&format!("x = {}y;", "a - ".repeat(900))).2);
    }

    #[test]
    fn tokens_skip_comments_and_join_two_char_operators() {
        let text = "a := b # c\n{ d } -> \"s\"\"t\" 2E-3";
        let toks: Vec<&str> = Tokens::new(text, 0).map(|t| t.text(text)).collect();
        assert_eq!(toks, ["a", ":=", "b", "->", "\"s\"\"t\"", "2E-3"]);
    }
}
