//! gmpc-lang: the `.gpm` language front end — text to a typed syntax tree with spans, and
//! diagnostics (no semantics, no rendering, no IO).
//!
//! Entry points: [`parse`] (text → [`Parsed`]: a tree plus diagnostics; parsing never fails, it
//! recovers at statement and section boundaries; clean files take a direct one-pass parser, files
//! with errors the pest grammar), [`decode`] (bytes → text or an `E012` diagnostic), and
//! [`print`](mod@print) (the canonical printer: `parse(print(tree))` gives `tree` back,
//! modulo spans). The syntax tree is in [`ast`]; positions in [`span`]; files in [`source`].

pub mod ast;
pub mod diagnostic;
pub mod keywords;
mod parser;
pub mod print;
pub mod source;
pub mod span;

pub use diagnostic::{Code, Diagnostic, Label, Severity};
pub use source::{FileId, LineIndex, SourceFile, SourceMap};
pub use span::Span;

/// The result of parsing one file: the tree (possibly partial when there are errors) and the
/// diagnostics, in source order.
#[derive(Clone, Debug)]
pub struct Parsed {
    /// The syntax tree. With errors, it holds every item and statement that parsed.
    pub ast: ast::File,
    /// Errors and warnings found while parsing.
    pub diagnostics: Vec<Diagnostic>,
}

impl Parsed {
    /// True if any diagnostic is an error.
    pub fn has_errors(&self) -> bool {
        self.diagnostics.iter().any(Diagnostic::is_error)
    }
}

/// Parses the text of file `file`. Never fails and never panics: problems are diagnostics.
pub fn parse(file: FileId, text: &str) -> Parsed {
    parser::parse(file, text, parser::Strategy::Fast)
}

/// For tests and benchmarks only (not part of the API): [`parse`] without the direct parser,
/// i.e. the pest grammar and tree builder for every file. [`parse`] must give the same result.
#[doc(hidden)]
pub fn parse_with_pest_only(file: FileId, text: &str) -> Parsed {
    parser::parse(file, text, parser::Strategy::PestOnly)
}

/// For tests and benchmarks only (not part of the API): runs the direct parser alone over
/// `text` (no pre-scan, no fallback) and returns the number of items, or `None` when it
/// declines the file (which [`parse`] then hands to pest).
#[doc(hidden)]
pub fn bench_direct_only(text: &str) -> Option<usize> {
    parser::direct_only(text)
}

/// Decodes file bytes as UTF-8, or returns an `E012` diagnostic at the first invalid byte.
pub fn decode(file: FileId, bytes: &[u8]) -> Result<&str, Box<Diagnostic>> {
    std::str::from_utf8(bytes).map_err(|e| {
        let at = e.valid_up_to();
        let len = e.error_len().unwrap_or(1);
        Box::new(
            Diagnostic::error(
                diagnostic::codes::INVALID_UTF8,
                Span::new(file, at, at + len),
                "file is not valid UTF-8",
            )
            .with_label(format!("invalid byte sequence at byte {at}"))
            .with_hint("save the file as UTF-8"),
        )
    })
}

/// For the parse benchmark only (not part of the API): runs the pest grammar over `text`
/// without the pre-scan or the tree builder and returns the number of top-level pairs, so that
/// the grammar's share of [`parse_with_pest_only`] (the path of files with errors) can be
/// measured on its own.
#[doc(hidden)]
pub fn bench_grammar_only(text: &str) -> Option<usize> {
    parser::grammar_only(text)
}
