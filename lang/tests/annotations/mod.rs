//! Inline expected diagnostics, shared by the lang and compiler corpus harnesses (the compiler
//! includes this file by `#[path]`): `# error: CODE text` (or `# warning: …`) on the line above
//! the line a diagnostic points at, `text` being a substring of its message or hint. A file
//! passes when every annotation is matched by one diagnostic and every diagnostic by one
//! annotation.

use gmpc_lang::{Diagnostic, LineIndex};

/// One expected diagnostic.
#[derive(Debug)]
pub struct Expected {
    line: u32,
    severity: &'static str,
    code: String,
    text: String,
}

fn is_annotation(line: &str) -> bool {
    let t = line.trim_start();
    t.starts_with("# error:") || t.starts_with("# warning:")
}

/// The annotations of `text`, each aimed at the next line that is not itself an annotation.
pub fn expectations(text: &str) -> Vec<Expected> {
    let lines: Vec<&str> = text.split('\n').collect();
    let mut out = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let trimmed = line.trim_start();
        for severity in ["error", "warning"] {
            if let Some(rest) = trimmed.strip_prefix(&format!("# {severity}:")) {
                let rest = rest.trim();
                let (code, text) = rest.split_once(' ').unwrap_or((rest, ""));
                let mut target = i + 1;
                while lines.get(target).is_some_and(|l| is_annotation(l)) {
                    target += 1;
                }
                out.push(Expected {
                    line: u32::try_from(target + 1).expect("small file"),
                    severity,
                    code: code.to_owned(),
                    text: text.trim().to_owned(),
                });
            }
        }
    }
    out
}

/// Matches `diagnostics` of `text` against its annotations both ways; `Err` lists what is
/// missing and what is unexpected. A file without annotations is an error too.
pub fn check(text: &str, diagnostics: &[Diagnostic]) -> Result<(), String> {
    let index = LineIndex::new(text);
    let mut expected = expectations(text);
    if expected.is_empty() {
        return Err("no annotations".to_owned());
    }
    let mut unexpected = Vec::new();
    for d in diagnostics {
        let (line, _) = index.line_col(text, d.primary.span.start);
        let severity = if d.is_error() { "error" } else { "warning" };
        let full = format!("{} {}", d.message, d.hint.as_deref().unwrap_or(""));
        let found = expected.iter().position(|e| {
            e.line == line
                && e.code == d.code.as_str()
                && e.severity == severity
                && full.contains(&e.text)
        });
        match found {
            Some(i) => {
                expected.remove(i);
            }
            None => unexpected.push(format!("line {line}: {} {}", d.code, full)),
        }
    }
    if expected.is_empty() && unexpected.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "missing: {expected:?}\n  unexpected: {unexpected:?}"
        ))
    }
}
