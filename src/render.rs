//! The one place diagnostics are rendered: for people with ariadne (source excerpt, marker,
//! hint), and for editors as JSON carrying the same data (code, severity, message, file,
//! line, column, byte range, labels, hint). Line and column are computed here, from the
//! [`SourceMap`], and only here.

use gmpc_lang::{Diagnostic, SourceMap, Span};
use serde::Serialize;
use std::io::{self, Write};
use std::ops::Range;

/// `n` and the noun for it: `1 file`, `0 files`, `3 errors` (`many` is the plural).
pub fn plural(n: usize, one: &str, many: &str) -> String {
    if n == 1 {
        format!("1 {one}")
    } else {
        format!("{n} {many}")
    }
}

/// Output format of diagnostics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// Annotated source excerpts on stderr.
    #[default]
    Human,
    /// One JSON array on stdout.
    Json,
}

/// The byte range ariadne should underline: empty spans are widened to one character so the
/// marker is visible (at the end of the file, the last character).
fn display_range(span: Span, text: &str) -> Range<usize> {
    let len = text.len();
    let mut start = (span.start as usize).min(len);
    let mut end = (span.end as usize).min(len);
    // Spans of an undecodable file point into its lossy text; keep them on characters.
    while !text.is_char_boundary(start) {
        start -= 1;
    }
    while !text.is_char_boundary(end) {
        end += 1;
    }
    if start < end {
        return start..end;
    }
    if start < len {
        let mut e = start + 1;
        while !text.is_char_boundary(e) {
            e += 1;
        }
        start..e
    } else {
        let mut s = len.saturating_sub(1);
        while !text.is_char_boundary(s) {
            s -= 1;
        }
        s..len
    }
}

/// The labels of `d` (primary first) with the order ariadne should draw them in: grouped by
/// file, the primary's file first, and by position within a file. Ariadne starts a new source
/// section whenever a label lies above the one drawn before it, and heads every section of the
/// primary's file with the primary's line:col, so a secondary label above the primary, drawn
/// after it, got a section headed with the primary's position over its own line.
fn label_order(d: &Diagnostic) -> Vec<(usize, (Span, &str))> {
    let labels = std::iter::once(&d.primary).chain(&d.secondary);
    let mut labels: Vec<(Span, &str)> = labels.map(|l| (l.span, l.message.as_str())).collect();
    let first_file = d.primary.span.file;
    labels.sort_by_key(|(span, _)| (span.file != first_file, span.file, span.start, span.end));
    labels.into_iter().enumerate().collect()
}

/// Writes `diagnostics` for people. `color` enables ANSI colours.
pub fn human(
    map: &SourceMap,
    diagnostics: &[Diagnostic],
    color: bool,
    out: &mut impl Write,
) -> io::Result<()> {
    use ariadne::{Config, IndexType, Label, Report, ReportKind};
    if diagnostics.is_empty() {
        return Ok(());
    }
    let mut cache = ariadne::sources(map.files().iter().map(|f| (f.name.clone(), f.text.clone())));
    for d in diagnostics {
        let file = map.get(d.primary.span.file);
        let kind = match d.severity {
            gmpc_lang::Severity::Error => ReportKind::Error,
            gmpc_lang::Severity::Warning => ReportKind::Warning,
            gmpc_lang::Severity::Note => ReportKind::Advice,
        };
        let primary = (file.name.clone(), display_range(d.primary.span, &file.text));
        let mut report = Report::build(kind, primary.clone())
            .with_config(
                Config::default()
                    .with_index_type(IndexType::Byte)
                    .with_color(color),
            )
            .with_code(d.code)
            .with_message(&d.message);
        for (order, (span, message)) in label_order(d) {
            let f = map.get(span.file);
            let mut label = Label::new((f.name.clone(), display_range(span, &f.text)))
                .with_order(i32::try_from(order).unwrap_or(i32::MAX));
            // An empty message would be drawn as an arrow pointing at nothing.
            if !message.is_empty() {
                label = label.with_message(message);
            }
            report = report.with_label(label);
        }
        if let Some(hint) = &d.hint {
            report = report.with_help(hint);
        }
        report.finish().write(&mut cache, &mut *out)?;
    }
    Ok(())
}

/// A position for JSON output.
#[derive(Serialize)]
struct JsonLocation<'a> {
    file: &'a str,
    /// 1-based line.
    line: u32,
    /// 1-based column, in characters.
    column: u32,
    end_line: u32,
    end_column: u32,
    /// Byte range `[start, end)`.
    start: u32,
    end: u32,
}

#[derive(Serialize)]
struct JsonLabel<'a> {
    #[serde(flatten)]
    location: JsonLocation<'a>,
    message: &'a str,
}

#[derive(Serialize)]
struct JsonDiagnostic<'a> {
    code: &'a str,
    severity: gmpc_lang::Severity,
    message: &'a str,
    #[serde(flatten)]
    location: JsonLocation<'a>,
    label: &'a str,
    secondary: Vec<JsonLabel<'a>>,
    hint: Option<&'a str>,
}

fn location(map: &SourceMap, span: Span) -> JsonLocation<'_> {
    let f = map.get(span.file);
    let (line, column) = f.line_index.line_col(&f.text, span.start);
    let (end_line, end_column) = f.line_index.line_col(&f.text, span.end);
    JsonLocation {
        file: &f.name,
        line,
        column,
        end_line,
        end_column,
        start: span.start,
        end: span.end,
    }
}

/// The diagnostics as a JSON array (see `docs/language.md` for the fields).
pub fn json(map: &SourceMap, diagnostics: &[Diagnostic]) -> serde_json::Value {
    let items: Vec<JsonDiagnostic<'_>> = diagnostics
        .iter()
        .map(|d| JsonDiagnostic {
            code: d.code.as_str(),
            severity: d.severity,
            message: &d.message,
            location: location(map, d.primary.span),
            label: &d.primary.message,
            secondary: d
                .secondary
                .iter()
                .map(|s| JsonLabel {
                    location: location(map, s.span),
                    message: &s.message,
                })
                .collect(),
            hint: d.hint.as_deref(),
        })
        .collect();
    serde_json::to_value(items).expect("invariant: diagnostics serialise to JSON")
}

/// Renders in `format`: human to stderr, JSON to stdout.
pub fn emit(map: &SourceMap, diagnostics: &[Diagnostic], format: Format) -> io::Result<()> {
    match format {
        Format::Human => {
            use std::io::IsTerminal;
            let stderr = io::stderr();
            let color = stderr.is_terminal();
            human(map, diagnostics, color, &mut stderr.lock())
        }
        Format::Json => {
            let mut out = io::stdout().lock();
            serde_json::to_writer_pretty(&mut out, &json(map, diagnostics))?;
            writeln!(out)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::human;
    use gmpc_lang::{Code, Diagnostic, SourceMap, Span};

    const SRC: &str =
        "MODEL M\n  PORT In AS INLET P\n  X\n  Y\nEND\nPROCESS Run\n  T(1).In -> S.Out ;\nEND\n";

    /// The human rendering of `d` on `SRC` (file `m.gpm`), without colours.
    fn render(d: impl FnOnce(gmpc_lang::FileId) -> Diagnostic) -> String {
        let mut map = SourceMap::new();
        let file = map.add("m.gpm", SRC);
        let mut out = Vec::new();
        human(&map, &[d(file)], false, &mut out).unwrap();
        String::from_utf8(out).unwrap()
    }

    fn at(file: gmpc_lang::FileId, text: &str) -> Span {
        let start = SRC.find(text).unwrap();
        Span::new(file, start, start + text.len())
    }

    #[test]
    fn a_secondary_label_above_the_primary_shares_its_section_without_a_wrong_header() {
        let out = render(|f| {
            Diagnostic::error(Code("E117"), at(f, "T(1).In"), "against its direction")
                .with_label("from an OUTLET to an INLET")
                .with_secondary(at(f, "In AS"), "port declared here")
        });
        // One section, headed with the primary's position (line 7, column 3); the port's line
        // 2 is drawn above it (before: a second section headed `m.gpm:7:3` over line 2).
        assert_eq!(out.matches("m.gpm:").count(), 1, "{out}");
        assert!(out.contains("╭─[ m.gpm:7:3 ]"), "{out}");
        assert!(!out.contains("├─["), "{out}");
        let (port, conn) = (out.find("port declared here"), out.find("from an OUTLET"));
        assert!(port.unwrap() < conn.unwrap(), "{out}");
    }

    #[test]
    fn labels_in_order_of_position_keep_one_section() {
        let out = render(|f| {
            Diagnostic::error(Code("E117"), at(f, "In AS"), "m")
                .with_label("first")
                .with_secondary(at(f, "T(1).In"), "second")
        });
        assert!(
            out.contains("╭─[ m.gpm:2:8 ]") && !out.contains("├─["),
            "{out}"
        );
    }

    #[test]
    fn an_empty_label_draws_no_bare_arrow() {
        let out = render(|f| Diagnostic::error(Code("E401"), at(f, "Run"), "init failed"));
        assert!(
            out.contains("╭─[ m.gpm:6:9 ]") && out.contains("PROCESS Run"),
            "{out}"
        );
        // An arrow ends in `╰──` followed by its message; with none there is no arrow.
        assert!(!out.contains('╰'), "{out}");
        assert!(!out.contains('┬'), "{out}");
    }
}
