//! The parser: the pest grammar (`grammar.pest`), the tree builder, and error recovery. This is
//! the only module that names pest's `Rule` and `Pair`.
//!
//! Strategy: a lexical pre-scan ([`lexer`]) reports unterminated comments and strings, invalid
//! characters and runaway nesting, and blanks them so the grammar can continue. Then the direct
//! parser ([`fast`], a hand translation of the grammar) reads the whole file and builds the tree
//! in one pass. It declines every file with a syntax error (or a tree diagnostic); such a file
//! is parsed with the pest `file` rule and the tree builder ([`build`]), and if that fails, the
//! recovering driver ([`recover`]) re-parses item by item, section by section and statement by
//! statement, so that one file reports several errors. Both paths give the same tree.

mod build;
mod detail;
mod error;
mod expr;
mod fast;
mod lexer;
mod recover;

use crate::Parsed;
use crate::ast;
use crate::diagnostic::{Diagnostic, codes};
use crate::source::FileId;
use crate::span::Span;

#[derive(pest_derive::Parser)]
#[grammar = "parser/grammar.pest"]
pub(crate) struct GpmParser;

/// At most this many diagnostics are reported per file (then one `E016` note).
const MAX_DIAGNOSTICS: usize = 200;

/// Which parser reads a file without lexical problems.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum Strategy {
    /// The direct parser ([`fast`]), then pest when it declines (the default).
    Fast,
    /// Pest only, as before the direct parser existed: the reference the tests compare with.
    PestOnly,
}

/// Parses one file. See [`crate::parse`].
pub(crate) fn parse(file: FileId, text: &str, strategy: Strategy) -> Parsed {
    let whole = Span::new(file, 0, text.len());
    if u32::try_from(text.len()).is_err() {
        let d = Diagnostic::error(
            codes::FILE_TOO_LARGE,
            Span::new(file, 0, 0),
            "file is too large",
        )
        .with_label("larger than 4 GiB");
        return Parsed {
            ast: ast::File {
                items: Vec::new(),
                span: whole,
            },
            diagnostics: vec![d],
        };
    }
    let mut diagnostics = Vec::new();
    let scanned = lexer::prescan(file, text, &mut diagnostics);
    let text = scanned.text();
    let items = if scanned.too_deep {
        Vec::new()
    } else {
        let direct = match strategy {
            Strategy::Fast => fast::parse_file(file, text),
            Strategy::PestOnly => None,
        };
        match direct {
            Some(items) => items,
            None => parse_with_pest(file, text, &mut diagnostics),
        }
    };
    suppress_after_invalid_characters(text, &mut diagnostics);
    if items.is_empty() && diagnostics.is_empty() {
        diagnostics.push(
            Diagnostic::warning(
                codes::EMPTY_FILE,
                Span::new(file, text.len(), text.len()),
                "file holds no items",
            )
            .with_hint("a .gpm file declares TYPEs, PORT_TYPEs, MODELs and PROCESSes"),
        );
    }
    diagnostics.sort_by_key(|d| (d.primary.span.start, d.primary.span.end));
    diagnostics.dedup_by(|a, b| a.primary.span == b.primary.span && a.code == b.code);
    if diagnostics.len() > MAX_DIAGNOSTICS {
        let more = diagnostics.len() - MAX_DIAGNOSTICS;
        diagnostics.truncate(MAX_DIAGNOSTICS);
        let at = diagnostics[MAX_DIAGNOSTICS - 1].primary.span;
        diagnostics.push(
            Diagnostic::note(
                codes::TOO_MANY_ERRORS,
                at,
                format!("{more} more diagnostics not shown"),
            )
            .with_hint("fix the first errors; later ones are often consequences"),
        );
    }
    Parsed {
        ast: ast::File { items, span: whole },
        diagnostics,
    }
}

/// The whole file with the `file` rule and the tree builder, or, when that fails, with the
/// recovering driver.
fn parse_with_pest(file: FileId, text: &str, diagnostics: &mut Vec<Diagnostic>) -> Vec<ast::Item> {
    match detail::parse(Rule::file, text, false) {
        Ok(mut pairs) => {
            let file_pair = pairs.next().expect("invariant: the file rule matched");
            let mut builder = build::Builder::new(file, 0, diagnostics);
            file_pair
                .into_inner()
                .filter(|p| p.as_rule() == Rule::item)
                .map(|p| builder.item(p))
                .collect()
        }
        Err(whole_file_error) => {
            recover::parse_recovering(file, text, whole_file_error, diagnostics)
        }
    }
}

/// Runs only the direct parser over `text` as it stands (no pre-scan); the number of items,
/// or `None` when it declines. See [`crate::bench_direct_only`].
pub(crate) fn direct_only(text: &str) -> Option<usize> {
    fast::parse_file(FileId(0), text).map(|items| items.len())
}

/// Runs only the `file` rule (see [`crate::bench_grammar_only`]); `None` when it fails.
pub(crate) fn grammar_only(text: &str) -> Option<usize> {
    detail::parse(Rule::file, text, false)
        .ok()
        .map(|pairs| pairs.count())
}

/// Drops syntax errors that follow an invalid character on the same line: they are echoes of
/// the blanked character, not separate mistakes.
fn suppress_after_invalid_characters(text: &str, diagnostics: &mut Vec<Diagnostic>) {
    let line_end = |at: usize| {
        text[at.min(text.len())..]
            .find('\n')
            .map_or(text.len(), |i| at + i)
    };
    let invalid: Vec<(usize, usize)> = diagnostics
        .iter()
        .filter(|d| d.code == codes::INVALID_CHARACTER)
        .map(|d| {
            (
                d.primary.span.start as usize,
                line_end(d.primary.span.start as usize),
            )
        })
        .collect();
    if invalid.is_empty() {
        return;
    }
    diagnostics.retain(|d| {
        let at = d.primary.span.start as usize;
        let echo = matches!(
            d.code,
            codes::SYNTAX | codes::MISSING_SEMICOLON | codes::UNKNOWN_SECTION
        ) && invalid.iter().any(|&(s, e)| at > s && at <= e);
        !echo
    });
}
