//! Diagnostics as data: a stable code, a severity, a message, labelled spans and an optional
//! hint. Nothing here renders; the `gmpc` binary renders diagnostics once, for the terminal or as
//! JSON. Codes are grouped per stage: `E0xx` parse (defined in [`codes`]), `E1xx`
//! resolve/flatten, `E2xx` DAE/structure, `E3xx` linearise/initialise, `E4xx` MPC configuration.

use crate::span::Span;
use serde::Serialize;

/// A stable diagnostic code such as `E002`. Stages define their codes as constants next to the
/// code that emits them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub struct Code(pub &'static str);

impl Code {
    /// The code as text, e.g. `"E002"`.
    pub fn as_str(self) -> &'static str {
        self.0
    }
}

impl std::fmt::Display for Code {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.0)
    }
}

/// How serious a diagnostic is. Only errors make `gmpc check` fail.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Severity {
    /// The input is wrong; the stage's output must not be used.
    Error,
    /// Suspicious but usable input.
    Warning,
    /// Extra information attached to a run.
    Note,
}

/// A span with a short message shown at it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Label {
    /// Where.
    pub span: Span,
    /// What to say there (may be empty).
    pub message: String,
}

impl Label {
    /// A label with a message.
    pub fn new(span: Span, message: impl Into<String>) -> Label {
        Label {
            span,
            message: message.into(),
        }
    }
}

/// One problem found in the input.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Diagnostic {
    /// Stable code, e.g. `E002`.
    pub code: Code,
    /// Error, warning or note.
    pub severity: Severity,
    /// One-line summary, lower case, no final period.
    pub message: String,
    /// The main location.
    pub primary: Label,
    /// Related locations (e.g. the opening keyword of an unterminated block).
    pub secondary: Vec<Label>,
    /// A suggestion the user can act on (e.g. `did you mean EQUATION?`).
    pub hint: Option<String>,
}

impl Diagnostic {
    /// An error at `span` with the message also used as the primary label.
    pub fn error(code: Code, span: Span, message: impl Into<String>) -> Diagnostic {
        Diagnostic::new(code, Severity::Error, span, message)
    }

    /// A note at `span`.
    pub fn note(code: Code, span: Span, message: impl Into<String>) -> Diagnostic {
        Diagnostic::new(code, Severity::Note, span, message)
    }

    /// A warning at `span`.
    pub fn warning(code: Code, span: Span, message: impl Into<String>) -> Diagnostic {
        Diagnostic::new(code, Severity::Warning, span, message)
    }

    fn new(code: Code, severity: Severity, span: Span, message: impl Into<String>) -> Diagnostic {
        Diagnostic {
            code,
            severity,
            message: message.into(),
            primary: Label::new(span, ""),
            secondary: Vec::new(),
            hint: None,
        }
    }

    /// Sets the primary label's message.
    pub fn with_label(mut self, message: impl Into<String>) -> Diagnostic {
        self.primary.message = message.into();
        self
    }

    /// Adds a secondary label.
    pub fn with_secondary(mut self, span: Span, message: impl Into<String>) -> Diagnostic {
        self.secondary.push(Label::new(span, message));
        self
    }

    /// Sets the hint.
    pub fn with_hint(mut self, hint: impl Into<String>) -> Diagnostic {
        self.hint = Some(hint.into());
        self
    }

    /// True for [`Severity::Error`].
    pub fn is_error(&self) -> bool {
        self.severity == Severity::Error
    }
}

/// The parse-stage codes (`E0xx`). Each is documented in `docs/language.md`.
pub mod codes {
    use super::Code;

    /// Syntax error: the input does not match the grammar at this point.
    pub const SYNTAX: Code = Code("E001");
    /// A statement is missing its terminating `;`.
    pub const MISSING_SEMICOLON: Code = Code("E002");
    /// An identifier stands where a section keyword is expected (e.g. `EQUATIONS`).
    pub const UNKNOWN_SECTION: Code = Code("E003");
    /// A word at the top level that does not start `USE`, `TYPE`, `PORT_TYPE`, `MODEL` or `PROCESS`.
    pub const UNKNOWN_ITEM: Code = Code("E004");
    /// A reserved keyword is used as a name.
    pub const RESERVED_KEYWORD: Code = Code("E005");
    /// A `{ … }` comment is not closed before the end of the file.
    pub const UNTERMINATED_COMMENT: Code = Code("E006");
    /// A string literal is not closed on its line.
    pub const UNTERMINATED_STRING: Code = Code("E007");
    /// A character that cannot start any token.
    pub const INVALID_CHARACTER: Code = Code("E008");
    /// A number literal that does not fit a 64-bit float.
    pub const NUMBER_OUT_OF_RANGE: Code = Code("E009");
    /// A block (`MODEL`, `FOR`, `SEQUENCE`, …) is not closed by `END` before the end of the file.
    pub const MISSING_END: Code = Code("E010");
    /// Parentheses or blocks nested too deeply to process safely.
    pub const NESTING_TOO_DEEP: Code = Code("E011");
    /// The file is not valid UTF-8.
    pub const INVALID_UTF8: Code = Code("E012");
    /// The file is empty or holds only comments (a warning).
    pub const EMPTY_FILE: Code = Code("E013");
    /// The file is larger than the front end accepts (4 GiB; spans are 32-bit).
    pub const FILE_TOO_LARGE: Code = Code("E014");
    /// A keyword that belongs to a later version of the language.
    pub const DEFERRED_KEYWORD: Code = Code("E015");
    /// More diagnostics than a file reports (a note after the first 200).
    pub const TOO_MANY_ERRORS: Code = Code("E016");

    /// Every parse code with a one-line description, for documentation and tidy tests.
    pub const ALL: &[(Code, &str)] = &[
        (SYNTAX, "syntax error: unexpected input"),
        (MISSING_SEMICOLON, "missing ';' at the end of a statement"),
        (
            UNKNOWN_SECTION,
            "unknown section keyword (with a did-you-mean hint)",
        ),
        (
            UNKNOWN_ITEM,
            "unknown top-level item (with a did-you-mean hint)",
        ),
        (RESERVED_KEYWORD, "a reserved keyword used as a name"),
        (UNTERMINATED_COMMENT, "'{' comment not closed"),
        (UNTERMINATED_STRING, "string literal not closed on its line"),
        (INVALID_CHARACTER, "character that cannot start a token"),
        (
            NUMBER_OUT_OF_RANGE,
            "number literal too large for a 64-bit float",
        ),
        (
            MISSING_END,
            "block not closed by END before the end of the file",
        ),
        (NESTING_TOO_DEEP, "parentheses or blocks nested too deeply"),
        (INVALID_UTF8, "file is not valid UTF-8"),
        (EMPTY_FILE, "file holds no items (warning)"),
        (FILE_TOO_LARGE, "file larger than 4 GiB"),
        (
            DEFERRED_KEYWORD,
            "keyword reserved for a later language version",
        ),
        (
            TOO_MANY_ERRORS,
            "more than 200 diagnostics in one file; the rest are not shown (note)",
        ),
    ];
}
